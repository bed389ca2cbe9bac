//! Interacting multiple models (Blom & Bar-Shalom) over three models sharing a 6-state
//! `(cx, cy, vx, vy, ax, ay)`: a quiet constant-velocity model (`q_v · quiet_scale`), a
//! manoeuvring one (`q_v · manoeuvre_scale`) and a constant-acceleration model (`q_a` on the
//! acceleration). The CV models zero the acceleration in their transition, so mixing them with
//! the CA model is exact. Measurement and R as for `kalman`. The forecast is the probability-
//! weighted mixture of the three models' rollouts (the CA model's acceleration scaled by
//! `ca_forecast_gain`), i.e. the mixture mean ignoring switches within the horizon.

use super::measurement;
use crate::track::config::ImmConfig;
use crate::track::kalman::{LinearKalman, Noise};
use crate::track::motion::Motion;
use crate::track::DT_S;
use nalgebra::{SMatrix, SVector};

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;
const MODELS: usize = 3;

struct Model {
    f: M6,
    q: M6,
}

fn models(noise: &Noise, cfg: &ImmConfig, dt: f64) -> [Model; MODELS] {
    let mut f_cv = M6::zeros();
    let mut f_ca = M6::identity();
    for d in 0..2 {
        f_cv[(d, d)] = 1.0;
        f_cv[(d, d + 2)] = dt;
        f_cv[(d + 2, d + 2)] = 1.0;
        f_ca[(d, d + 2)] = dt;
        f_ca[(d, d + 4)] = 0.5 * dt * dt;
        f_ca[(d + 2, d + 4)] = dt;
    }
    let q = |v_scale: f64, q_a: f64| {
        M6::from_diagonal(&V6::from([
            noise.q_p,
            noise.q_p,
            v_scale * noise.q_v,
            v_scale * noise.q_v,
            q_a,
            q_a,
        ]))
    };
    [
        Model { f: f_cv, q: q(cfg.quiet_scale, 0.0) },
        Model { f: f_cv, q: q(cfg.manoeuvre_scale, 0.0) },
        Model { f: f_ca, q: q(cfg.quiet_scale, cfg.q_a) },
    ]
}

pub fn run_imm(c: &[[f64; 2]], noise: &Noise, cfg: &ImmConfig) -> Vec<Option<Motion>> {
    let mut out = vec![None; c.len()];
    if c.len() < 2 {
        return out;
    }
    let ms = models(noise, cfg, DT_S);
    let r = noise.r();
    let mut h = SMatrix::<f64, 4, 6>::zeros();
    for d in 0..4 {
        h[(d, d)] = 1.0;
    }
    let p_switch = (1.0 - cfg.p_stay) / (MODELS - 1) as f64;
    let pi = |i: usize, j: usize| if i == j { cfg.p_stay } else { p_switch };

    let z = measurement(c, 1);
    let x0 = V6::from([z[0], z[1], z[2], z[3], 0.0, 0.0]);
    let mut p0 = M6::zeros();
    p0.fixed_view_mut::<4, 4>(0, 0).copy_from(&r);
    let mut p_ca = p0;
    p_ca[(4, 4)] = cfg.a_var0;
    p_ca[(5, 5)] = cfg.a_var0;
    let mut filters = [
        LinearKalman::new(x0, p0),
        LinearKalman::new(x0, p0),
        LinearKalman::new(x0, p_ca),
    ];
    let mut mu = [1.0 / MODELS as f64; MODELS];
    out[1] = Some(mixture(&filters, &mu, cfg.ca_forecast_gain));

    for i in 2..c.len() {
        // Mixing.
        let mut cbar = [0.0; MODELS];
        for (j, cb) in cbar.iter_mut().enumerate() {
            *cb = (0..MODELS).map(|i| pi(i, j) * mu[i]).sum();
        }
        let mut mixed = filters;
        for j in 0..MODELS {
            let w: Vec<f64> = (0..MODELS).map(|i| pi(i, j) * mu[i] / cbar[j]).collect();
            let x: V6 = (0..MODELS).map(|i| filters[i].x * w[i]).sum();
            let mut p = M6::zeros();
            for i in 0..MODELS {
                let d = filters[i].x - x;
                p += (filters[i].p + d * d.transpose()) * w[i];
            }
            mixed[j] = LinearKalman::new(x, p);
        }
        // Model-matched filtering.
        let z = measurement(c, i);
        let mut log_l = [f64::NEG_INFINITY; MODELS];
        for j in 0..MODELS {
            mixed[j].predict(&ms[j].f, &ms[j].q);
            if let Some(inn) = mixed[j].update(&z, &h, &r) {
                log_l[j] = inn.log_likelihood;
            }
        }
        filters = mixed;
        // Model probabilities (log-sum-exp for range safety).
        let max = log_l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if max.is_finite() {
            let mut total = 0.0;
            for j in 0..MODELS {
                mu[j] = cbar[j] * (log_l[j] - max).exp();
                total += mu[j];
            }
            for m in &mut mu {
                *m /= total;
            }
        }
        out[i] = Some(mixture(&filters, &mu, cfg.ca_forecast_gain));
    }
    out
}

fn mixture(filters: &[LinearKalman<6>; MODELS], mu: &[f64; MODELS], ca_gain: f64) -> Motion {
    Motion::weighted_sum(filters.iter().zip(mu).enumerate().map(|(j, (f, &w))| {
        let g = if j == 2 { ca_gain } else { 0.0 };
        (
            w,
            Motion {
                p: [f.x[0], f.x[1]],
                v: [f.x[2], f.x[3]],
                a: [g * f.x[4], g * f.x[5]],
            },
        )
    }))
}

