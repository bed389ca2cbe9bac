//! Coordinate search of the forecasting parameters on a training set.
//!
//! Objective: the mean of a method's four primary figures (ADE and FDE at 0.4 s and 0.8 s,
//! each the mean over all windows). Stages run in order, each tuning the parameters of one
//! method with the earlier stages' results fixed: the shared noise (Q, R) on `kalman`, then the
//! RPM normalisation on `kalman-rpm`, the IMM on `imm`, the NIS adaptation on `adaptive`, the
//! rotor-spread gain on `kalman-rpm-rotor`, the forecast damping on `kalman-damped`, the
//! `imm-ct` bank (with its own Q, R), then `imm-rpm`'s RPM gains with `imm-ct` fixed. Methods
//! that share `noise` with `kalman` (kalman-rpm, adaptive, kalman-damped, …) are tuned after it;
//! the IMMs own their noise (pinned at the start), so no stage can raise another IMM's
//! objective and no method's objective rises from start to end of its own stage. A stage whose method cannot run on any sequence is
//! skipped. Each round tries every parameter at a few multiples (log-scaled parameters) or
//! offsets (linear ones), keeping a change only when the objective improves; the step shrinks
//! after a round without improvement.

use crate::eval::score::{score_sequence, SequenceInput};
use crate::track::rpm_norm::RangeMode;
use crate::track::{Method, TrackConfig};
use rayon::prelude::*;

/// Mean of the four primary figures of `method` over `inputs`; `None` when it has no window.
pub fn objective(inputs: &[SequenceInput], method: Method, cfg: &TrackConfig) -> Option<f64> {
    let sums = inputs
        .par_iter()
        .filter_map(|s| score_sequence(s, &[method], cfg).ok())
        .map(|r| {
            let mut acc = [0.0f64; 6]; // ade4, fde4, n4, ade8, fde8, n8
            for hi in 0..2 {
                if let Some(h) = r.scores(method, hi) {
                    acc[hi * 3] += h.ade_sum();
                    acc[hi * 3 + 1] += h.fde_sum();
                    acc[hi * 3 + 2] += h.windows.len() as f64;
                }
            }
            acc
        })
        .reduce(|| [0.0; 6], |a, b| std::array::from_fn(|i| a[i] + b[i]));
    if sums[2] == 0.0 || sums[5] == 0.0 {
        return None;
    }
    Some((sums[0] / sums[2] + sums[1] / sums[2] + sums[3] / sums[5] + sums[4] / sums[5]) / 4.0)
}

/// What a stage minimises.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Objective {
    /// [`objective`]: the four figures as window means over all training sequences. A sequence
    /// with large errors (fast, near drones) dominates.
    #[default]
    Windows,
    /// [`relative_objective`]: each figure of each training sequence divided by `linear`'s,
    /// averaged over figures and sequences; every sequence weighs the same whatever its scale.
    RelativeToLinear,
}

/// Per-sequence `[ADE 0.4, ADE 0.8, FDE 0.4, FDE 0.8]` means of `method`; `None` where it has no
/// window or cannot run.
fn per_sequence(inputs: &[SequenceInput], method: Method, cfg: &TrackConfig) -> Vec<Option<[f64; 4]>> {
    inputs
        .par_iter()
        .map(|s| {
            let r = score_sequence(s, &[method], cfg).ok()?;
            let (a4, f4) = r.scores(method, 0)?.mean()?;
            let (a8, f8) = r.scores(method, 1)?.mean()?;
            Some([a4, a8, f4, f8])
        })
        .collect()
}

/// Mean over sequences (where both run) and the four figures of `method / linear`.
pub fn relative_objective(inputs: &[SequenceInput], method: Method, cfg: &TrackConfig, linear: &[Option<[f64; 4]>]) -> Option<f64> {
    let m = per_sequence(inputs, method, cfg);
    let ratios: Vec<f64> = m
        .iter()
        .zip(linear)
        .filter_map(|(m, l)| Some((*m)?.iter().zip(&(*l)?).map(|(a, b)| a / b).sum::<f64>() / 4.0))
        .filter(|r| r.is_finite())
        .collect();
    (!ratios.is_empty()).then(|| ratios.iter().sum::<f64>() / ratios.len() as f64)
}

#[derive(Clone, Copy)]
enum Scale {
    /// Multiply by factors; bounds.
    Log(f64, f64),
    /// Add offsets of `step`; bounds.
    Linear(f64, f64, f64),
}

struct Param {
    name: &'static str,
    get: fn(&TrackConfig) -> f64,
    set: fn(&mut TrackConfig, f64),
    scale: Scale,
}

fn stage_params(method: Method, rpm_noise: bool) -> Vec<Param> {
    macro_rules! p {
        ($name:expr, $($f:ident).+, $scale:expr) => {
            Param { name: $name, get: |c| c.$($f).+ as f64, set: |c, v| c.$($f).+ = v as _, scale: $scale }
        };
    }
    // An IMM's own copy of Q and R (the shared noise until the first change).
    macro_rules! own_noise {
        ($name:expr, $m:ident, $f:ident, $scale:expr) => {
            Param {
                name: $name,
                get: |c| c.$m.noise.unwrap_or(c.noise).$f,
                set: |c, v| {
                    let mut n = c.$m.noise.unwrap_or(c.noise);
                    n.$f = v;
                    c.$m.noise = Some(n);
                },
                scale: $scale,
            }
        };
    }
    let noise = || vec![
        p!("noise.q_p", noise.q_p, Scale::Log(1e-4, 1e4)),
        p!("noise.q_v", noise.q_v, Scale::Log(1e-2, 1e7)),
        p!("noise.r_p", noise.r_p, Scale::Log(1e-4, 1e4)),
        p!("noise.r_v", noise.r_v, Scale::Log(1e-2, 1e7)),
    ];
    match method {
        Method::Kalman => noise(),
        Method::KalmanRpm if rpm_noise => {
            let mut v = stage_params(Method::KalmanRpm, false);
            v.extend(noise());
            v
        }
        Method::KalmanRpm => vec![
            p!("rpm_norm.smoothing", rpm_norm.smoothing, Scale::Linear(0.05, 1.0, 0.15)),
            p!("rpm_norm.rdot_scale_s", rpm_norm.rdot_scale_s, Scale::Log(1e-3, 10.0)),
            p!("rpm_norm.hold_frames", rpm_norm.hold_frames, Scale::Linear(0.0, 90.0, 10.0)),
            Param {
                name: "rpm_norm.range.lo_pct",
                get: |c| match c.rpm_norm.range { RangeMode::Track { lo_pct, .. } => lo_pct, _ => 0.0 },
                set: |c, v| if let RangeMode::Track { lo_pct, .. } = &mut c.rpm_norm.range { *lo_pct = v },
                scale: Scale::Linear(0.0, 45.0, 5.0),
            },
            Param {
                name: "rpm_norm.range.hi_pct",
                get: |c| match c.rpm_norm.range { RangeMode::Track { hi_pct, .. } => hi_pct, _ => 100.0 },
                set: |c, v| if let RangeMode::Track { hi_pct, .. } = &mut c.rpm_norm.range { *hi_pct = v },
                scale: Scale::Linear(55.0, 100.0, 5.0),
            },
        ],
        Method::Imm => vec![
            p!("imm.quiet_scale", imm.quiet_scale, Scale::Log(1e-3, 1.0)),
            p!("imm.manoeuvre_scale", imm.manoeuvre_scale, Scale::Log(1.0, 1e3)),
            p!("imm.q_a", imm.q_a, Scale::Log(1.0, 1e8)),
            p!("imm.p_stay", imm.p_stay, Scale::Linear(0.5, 0.99, 0.05)),
            p!("imm.ca_forecast_gain", imm.ca_forecast_gain, Scale::Linear(0.0, 1.0, 0.25)),
            own_noise!("imm.noise.q_p", imm, q_p, Scale::Log(1e-4, 1e4)),
            own_noise!("imm.noise.q_v", imm, q_v, Scale::Log(1e-2, 1e7)),
            own_noise!("imm.noise.r_p", imm, r_p, Scale::Log(1e-4, 1e4)),
            own_noise!("imm.noise.r_v", imm, r_v, Scale::Log(1e-2, 1e7)),
        ],
        Method::Adaptive => vec![
            p!("adaptive.ema", adaptive.ema, Scale::Log(0.005, 1.0)),
            p!("adaptive.min", adaptive.min, Scale::Log(0.01, 1.0)),
            p!("adaptive.max", adaptive.max, Scale::Log(1.0, 1e3)),
        ],
        Method::KalmanRpmRotor => vec![p!("rotor.spread_gain", rotor.spread_gain, Scale::Linear(0.0, 8.0, 0.5))],
        Method::KalmanDamped => vec![p!("damped.decay_per_s", damped.decay_per_s, Scale::Linear(0.0, 6.0, 0.5))],
        Method::ImmCt => vec![
            p!("imm_ct.quiet_scale", imm_ct.quiet_scale, Scale::Log(1e-4, 1.0)),
            p!("imm_ct.q_a", imm_ct.q_a, Scale::Log(1.0, 1e8)),
            p!("imm_ct.turn_rate", imm_ct.turn_rate, Scale::Linear(0.0, 6.0, 0.5)),
            p!("imm_ct.ct_scale", imm_ct.ct_scale, Scale::Log(1e-4, 10.0)),
            p!("imm_ct.p_stay", imm_ct.p_stay, Scale::Linear(0.5, 0.995, 0.05)),
            p!("imm_ct.ca_forecast_gain", imm_ct.ca_forecast_gain, Scale::Linear(0.0, 1.0, 0.25)),
            p!("imm_ct.decay_per_s", imm_ct.decay_per_s, Scale::Linear(0.0, 6.0, 0.5)),
            own_noise!("imm_ct.noise.q_p", imm_ct, q_p, Scale::Log(1e-4, 1e4)),
            own_noise!("imm_ct.noise.q_v", imm_ct, q_v, Scale::Log(1e-2, 1e7)),
            own_noise!("imm_ct.noise.r_p", imm_ct, r_p, Scale::Log(1e-4, 1e4)),
            own_noise!("imm_ct.noise.r_v", imm_ct, r_v, Scale::Log(1e-2, 1e7)),
        ],
        Method::ImmRpm => vec![
            p!("imm_rpm.r_gain", imm_rpm.r_gain, Scale::Linear(-4.0, 8.0, 1.0)),
            p!("imm_rpm.rdot_gain", imm_rpm.rdot_gain, Scale::Linear(-4.0, 8.0, 1.0)),
        ],
        Method::Linear | Method::OracleRpm => vec![],
    }
}

/// The methods whose parameters are tuned, in stage order.
pub const STAGES: [Method; 8] = [
    Method::Kalman,
    Method::KalmanRpm,
    Method::Imm,
    Method::Adaptive,
    Method::KalmanRpmRotor,
    Method::KalmanDamped,
    Method::ImmCt,
    Method::ImmRpm,
];

/// One accepted change or a stage result, for the log.
#[derive(Clone, Debug, PartialEq)]
pub enum TuneEvent {
    StageStart { method: Method, objective: f64 },
    StageSkipped { method: Method },
    Accepted { method: Method, param: &'static str, value: f64, objective: f64 },
    StageDone { method: Method, objective: f64, evaluations: usize },
}

/// Tune `start` on `inputs`; `log` receives progress. `rounds` bounds the rounds per stage.
pub fn tune(inputs: &[SequenceInput], start: TrackConfig, rounds: usize, log: impl FnMut(&TuneEvent)) -> TrackConfig {
    tune_stages(inputs, start, &STAGES, rounds, false, log)
}

/// [`tune`] restricted to some stages (in [`STAGES`] order; others keep `start`'s values).
/// With `rpm_noise`, the `kalman-rpm` stage also searches Q and R (then shared by `kalman`):
/// this asks whether RPM modulation helps over its own best noise, not only over `kalman`'s.
pub fn tune_stages(
    inputs: &[SequenceInput],
    start: TrackConfig,
    stages: &[Method],
    rounds: usize,
    rpm_noise: bool,
    log: impl FnMut(&TuneEvent),
) -> TrackConfig {
    tune_stages_with(inputs, start, stages, rounds, rpm_noise, Objective::Windows, log)
}

/// [`tune_stages`] with a choice of [`Objective`].
pub fn tune_stages_with(
    inputs: &[SequenceInput],
    start: TrackConfig,
    stages: &[Method],
    rounds: usize,
    rpm_noise: bool,
    goal: Objective,
    mut log: impl FnMut(&TuneEvent),
) -> TrackConfig {
    // linear has no parameters: its per-sequence figures are computed once.
    let linear = match goal {
        Objective::RelativeToLinear => per_sequence(inputs, Method::Linear, &start),
        Objective::Windows => Vec::new(),
    };
    let objective = |inputs: &[SequenceInput], method: Method, cfg: &TrackConfig| match goal {
        Objective::Windows => objective(inputs, method, cfg),
        Objective::RelativeToLinear => relative_objective(inputs, method, cfg, &linear),
    };
    let mut cfg = start;
    // The IMMs keep their own copy of Q and R: pinned to the starting noise here, the `kalman`
    // stage's changes to the shared noise cannot raise their objectives (issue 13: imm's rose
    // 39.2721 → 39.2806 when it shared them), and their own stages tune the copy.
    if stages.contains(&Method::Imm) {
        cfg.imm.noise.get_or_insert(start.noise);
    }
    if stages.contains(&Method::ImmCt) {
        cfg.imm_ct.noise.get_or_insert(start.noise);
    }
    for method in STAGES.into_iter().filter(|m| stages.contains(m)) {
        let Some(mut best) = objective(inputs, method, &cfg) else {
            log(&TuneEvent::StageSkipped { method });
            continue;
        };
        log(&TuneEvent::StageStart { method, objective: best });
        let params = stage_params(method, rpm_noise);
        let mut evaluations = 1;
        let mut shrink = 0;
        for _ in 0..rounds {
            let mut improved = false;
            for p in &params {
                let cur = (p.get)(&cfg);
                let candidates: Vec<f64> = match p.scale {
                    Scale::Log(lo, hi) => {
                        let f: &[f64] = if shrink == 0 { &[0.25, 0.5, 2.0, 4.0] } else { &[std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::SQRT_2] };
                        f.iter().map(|m| (cur * m).clamp(lo, hi)).collect()
                    }
                    Scale::Linear(lo, hi, step) => {
                        let s = step / (1 << shrink) as f64;
                        [-2.0, -1.0, 1.0, 2.0].iter().map(|m| (cur + m * s).clamp(lo, hi)).collect()
                    }
                };
                for v in candidates {
                    if v == (p.get)(&cfg) {
                        continue;
                    }
                    let mut trial = cfg;
                    (p.set)(&mut trial, v);
                    if trial.validate().is_err() {
                        continue;
                    }
                    evaluations += 1;
                    if let Some(o) = objective(inputs, method, &trial) {
                        if o < best - 1e-9 * best.abs() {
                            best = o;
                            cfg = trial;
                            improved = true;
                            log(&TuneEvent::Accepted { method, param: p.name, value: (p.get)(&cfg), objective: o });
                        }
                    }
                }
            }
            if !improved {
                shrink += 1;
                if shrink > 2 {
                    break;
                }
            }
        }
        log(&TuneEvent::StageDone { method, objective: best, evaluations });
    }
    cfg
}
