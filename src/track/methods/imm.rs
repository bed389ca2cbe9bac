//! Interacting multiple models (Blom & Bar-Shalom) over models sharing a 6-state
//! `(cx, cy, vx, vy, ax, ay)`. CV-type models zero the acceleration in their transition, so
//! mixing them with the CA model is exact. Measurement and R as for `kalman`.
//!
//! - `imm`: a quiet constant-velocity model (`q_v · quiet_scale`), a manoeuvring one
//!   (`q_v · manoeuvre_scale`) and a constant-acceleration model (`q_a` on the acceleration).
//! - `imm-ct` ([`crate::track::config::ImmCtConfig`]): quiet CV, CA, and two coordinated-turn
//!   models with fixed turn rates `±turn_rate` (velocity rotated by `ωΔt` per frame,
//!   `q_v · ct_scale`); forecast damped by `decay_per_s`.
//! - `imm-rpm`: `imm-ct` whose predicted mode probabilities are tilted towards the manoeuvring
//!   models (CA, CT±) by `exp(s)` with `s = r_gain·r + rdot_gain·max(0, ṙ)` from the (causally)
//!   normalised RPM at that frame, then renormalised: the paper's "more throttle → expect a
//!   manoeuvre" applied to mode switching instead of to Q. `s = 0` is exactly `imm-ct`.
//!
//! The forecast is the probability-weighted mixture of the models' motions (the CA model's
//! acceleration scaled by `ca_forecast_gain`; a CT model's arc by its second-order expansion,
//! acceleration `ω × v`), i.e. the mixture mean ignoring switches within the horizon.
use super::measurement;
use crate::track::config::{ImmConfig, ImmCtConfig};
use crate::track::kalman::{LinearKalman, Noise};
use crate::track::motion::Motion;
use crate::track::DT_S;
use nalgebra::{SMatrix, SVector};

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;

/// One model of the bank.
pub(super) struct Model {
    f: M6,
    q: M6,
    /// Prior variance of the acceleration when the model starts (0: CV-type).
    a_var0: f64,
    /// What the model's forecast motion takes from its state.
    forecast: Forecast,
    /// Whether `imm-rpm`'s RPM tilt raises this model's prior probability.
    manoeuvre: bool,
}

#[derive(Clone, Copy)]
enum Forecast {
    Cv,
    /// CA with this gain on the acceleration.
    Ca(f64),
    /// Coordinated turn at this rate (rad/s).
    Turn(f64),
}

fn cv_f(dt: f64) -> M6 {
    let mut f = M6::zeros();
    for d in 0..2 {
        f[(d, d)] = 1.0;
        f[(d, d + 2)] = dt;
        f[(d + 2, d + 2)] = 1.0;
    }
    f
}

fn ca_f(dt: f64) -> M6 {
    let mut f = M6::identity();
    for d in 0..2 {
        f[(d, d + 2)] = dt;
        f[(d, d + 4)] = 0.5 * dt * dt;
        f[(d + 2, d + 4)] = dt;
    }
    f
}

/// Coordinated turn at a fixed rate ω (exact on `(p, v)`, acceleration zeroed).
fn ct_f(omega: f64, dt: f64) -> M6 {
    let (s, c) = (omega * dt).sin_cos();
    let (a, b) = if omega.abs() < 1e-9 { (dt, 0.0) } else { (s / omega, (1.0 - c) / omega) };
    let mut f = M6::zeros();
    f[(0, 0)] = 1.0;
    f[(1, 1)] = 1.0;
    f[(0, 2)] = a;
    f[(0, 3)] = -b;
    f[(1, 2)] = b;
    f[(1, 3)] = a;
    f[(2, 2)] = c;
    f[(2, 3)] = -s;
    f[(3, 2)] = s;
    f[(3, 3)] = c;
    f
}

fn q6(noise: &Noise, v_scale: f64, q_a: f64) -> M6 {
    M6::from_diagonal(&V6::from([
        noise.q_p,
        noise.q_p,
        v_scale * noise.q_v,
        v_scale * noise.q_v,
        q_a,
        q_a,
    ]))
}

/// The bank of `imm`.
pub(super) fn imm_models(noise: &Noise, cfg: &ImmConfig) -> Vec<Model> {
    vec![
        Model {
            f: cv_f(DT_S),
            q: q6(noise, cfg.quiet_scale, 0.0),
            a_var0: 0.0,
            forecast: Forecast::Cv,
            manoeuvre: false,
        },
        Model {
            f: cv_f(DT_S),
            q: q6(noise, cfg.manoeuvre_scale, 0.0),
            a_var0: 0.0,
            forecast: Forecast::Cv,
            manoeuvre: true,
        },
        Model {
            f: ca_f(DT_S),
            q: q6(noise, cfg.quiet_scale, cfg.q_a),
            a_var0: cfg.a_var0,
            forecast: Forecast::Ca(cfg.ca_forecast_gain),
            manoeuvre: true,
        },
    ]
}

/// The bank of `imm-ct` and `imm-rpm`.
pub(super) fn ct_models(noise: &Noise, cfg: &ImmCtConfig) -> Vec<Model> {
    let mut v = vec![
        Model {
            f: cv_f(DT_S),
            q: q6(noise, cfg.quiet_scale, 0.0),
            a_var0: 0.0,
            forecast: Forecast::Cv,
            manoeuvre: false,
        },
        Model {
            f: ca_f(DT_S),
            q: q6(noise, cfg.quiet_scale, cfg.q_a),
            a_var0: cfg.a_var0,
            forecast: Forecast::Ca(cfg.ca_forecast_gain),
            manoeuvre: true,
        },
    ];
    for w in [cfg.turn_rate, -cfg.turn_rate] {
        v.push(Model {
            f: ct_f(w, DT_S),
            q: q6(noise, cfg.ct_scale, 0.0),
            a_var0: 0.0,
            forecast: Forecast::Turn(w),
            manoeuvre: true,
        });
    }
    v
}

/// Run a bank over a segment. `p_stay`: probability of keeping the mode from one frame to the
/// next (the rest spread evenly). `tilt(i)`: log-factor on the manoeuvring models' predicted
/// probabilities at segment frame `i` (0 for plain IMM). `decay`: the forecast's damping.
pub(super) fn run_bank(
    c: &[[f64; 2]],
    noise: &Noise,
    baseline: usize,
    ms: &[Model],
    p_stay: f64,
    decay: f64,
    mut tilt: impl FnMut(usize) -> f64,
) -> Vec<Option<Motion>> {
    let n = ms.len();
    let mut out = vec![None; c.len()];
    if c.len() < 2 {
        return out;
    }
    let r = noise.r();
    let mut h = SMatrix::<f64, 4, 6>::zeros();
    for d in 0..4 {
        h[(d, d)] = 1.0;
    }
    let p_switch = (1.0 - p_stay) / (n - 1) as f64;
    let pi = |i: usize, j: usize| if i == j { p_stay } else { p_switch };
    let z = measurement(c, 1, baseline);
    let x0 = V6::from([z[0], z[1], z[2], z[3], 0.0, 0.0]);
    let mut filters: Vec<LinearKalman<6>> = ms
        .iter()
        .map(|m| {
            let mut p0 = M6::zeros();
            p0.fixed_view_mut::<4, 4>(0, 0).copy_from(&r);
            p0[(4, 4)] = m.a_var0;
            p0[(5, 5)] = m.a_var0;
            LinearKalman::new(x0, p0)
        })
        .collect();
    let mut mu = vec![1.0 / n as f64; n];
    out[1] = Some(mixture(&filters, ms, &mu, decay));
    let mut mixed = filters.clone();
    let mut log_l = vec![0.0; n];
    for (i, slot) in out.iter_mut().enumerate().skip(2) {
        // Mixing.
        let cbar: Vec<f64> = (0..n).map(|j| (0..n).map(|i| pi(i, j) * mu[i]).sum()).collect();
        for j in 0..n {
            let x: V6 = (0..n).map(|i| filters[i].x * (pi(i, j) * mu[i] / cbar[j])).sum();
            let mut p = M6::zeros();
            for i in 0..n {
                let d = filters[i].x - x;
                p += (filters[i].p + d * d.transpose()) * (pi(i, j) * mu[i] / cbar[j]);
            }
            mixed[j] = LinearKalman::new(x, p);
        }
        // Model-matched filtering.
        let z = measurement(c, i, baseline);
        for j in 0..n {
            mixed[j].predict(&ms[j].f, &ms[j].q);
            log_l[j] =
                mixed[j].update(&z, &h, &r).map_or(f64::NEG_INFINITY, |inn| inn.log_likelihood);
        }
        std::mem::swap(&mut filters, &mut mixed);
        // Model probabilities (log-sum-exp for range safety), the prior tilted by `tilt`.
        let s = tilt(i);
        let prior: Vec<f64> =
            (0..n).map(|j| if ms[j].manoeuvre { cbar[j] * s.exp() } else { cbar[j] }).collect();
        let max = log_l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if max.is_finite() {
            let mut total = 0.0;
            for j in 0..n {
                mu[j] = prior[j] * (log_l[j] - max).exp();
                total += mu[j];
            }
            if total > 0.0 && total.is_finite() {
                for m in &mut mu {
                    *m /= total;
                }
            }
        }
        *slot = Some(mixture(&filters, ms, &mu, decay));
    }
    out
}

fn mixture(filters: &[LinearKalman<6>], ms: &[Model], mu: &[f64], decay: f64) -> Motion {
    Motion::weighted_sum(filters.iter().zip(ms).zip(mu).map(|((f, m), &w)| {
        let v = [f.x[2], f.x[3]];
        let a = match m.forecast {
            Forecast::Cv => [0.0; 2],
            Forecast::Ca(g) => [g * f.x[4], g * f.x[5]],
            Forecast::Turn(w) => [-w * v[1], w * v[0]],
        };
        (w, Motion { p: [f.x[0], f.x[1]], v, a, decay })
    }))
}

pub fn run_imm(
    c: &[[f64; 2]],
    noise: &Noise,
    baseline: usize,
    cfg: &ImmConfig,
) -> Vec<Option<Motion>> {
    run_bank(c, noise, baseline, &imm_models(noise, cfg), cfg.p_stay, 0.0, |_| 0.0)
}

/// `imm-ct`, or `imm-rpm` with a non-zero `tilt`.
pub fn run_imm_ct(
    c: &[[f64; 2]],
    noise: &Noise,
    baseline: usize,
    cfg: &ImmCtConfig,
    tilt: impl FnMut(usize) -> f64,
) -> Vec<Option<Motion>> {
    run_bank(c, noise, baseline, &ct_models(noise, cfg), cfg.p_stay, cfg.decay_per_s, tilt)
}
