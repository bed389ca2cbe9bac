//! Coordinate search of the forecasting parameters on a training set.
//!
//! Objective ([`Objective`]): by default each training sequence's four primary figures (ADE and
//! FDE at 0.4 s and 0.8 s) divided by `linear`'s, averaged over figures and sequences; or the
//! four figures as window means pooled over the sequences. Stages run in order, each tuning the parameters of one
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Objective {
    /// [`objective`]: the four figures as window means over all training sequences. A sequence
    /// with large errors (fast, near drones) dominates.
    #[value(name = "windows")]
    Windows,
    /// [`relative_objective`]: each figure of each training sequence divided by `linear`'s,
    /// averaged over figures and sequences; every sequence weighs the same whatever its scale.
    /// The default: it generalises to held-out sequences where [`Objective::Windows`] does not
    /// (docs/method.md, tuning).
    #[default]
    #[value(name = "relative")]
    RelativeToLinear,
    /// The worst training sequence's [`relative_objective`] term: the largest, over sequences,
    /// of the four figures divided by `linear`'s, averaged over the figures. Asks that no
    /// training sequence be worse than it must; suits a handful of diverse sequences, not a
    /// large split, where one outlier would decide.
    #[value(name = "worst")]
    WorstSequence,
}

/// Per-sequence `[ADE 0.4, ADE 0.8, FDE 0.4, FDE 0.8]` means of `method`; `None` where it has no
/// window or cannot run.
fn per_sequence(
    inputs: &[SequenceInput],
    method: Method,
    cfg: &TrackConfig,
) -> Vec<Option<[f64; 4]>> {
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

/// Per sequence (where both run), the mean over the four figures of `method / linear`.
fn relative_per_sequence(
    inputs: &[SequenceInput],
    method: Method,
    cfg: &TrackConfig,
    linear: &[Option<[f64; 4]>],
) -> Vec<f64> {
    let m = per_sequence(inputs, method, cfg);
    m.iter()
        .zip(linear)
        .filter_map(|(m, l)| Some((*m)?.iter().zip(&(*l)?).map(|(a, b)| a / b).sum::<f64>() / 4.0))
        .filter(|r| r.is_finite())
        .collect()
}

/// Mean over sequences (where both run) and the four figures of `method / linear`.
pub fn relative_objective(
    inputs: &[SequenceInput],
    method: Method,
    cfg: &TrackConfig,
    linear: &[Option<[f64; 4]>],
) -> Option<f64> {
    let ratios = relative_per_sequence(inputs, method, cfg, linear);
    (!ratios.is_empty()).then(|| ratios.iter().sum::<f64>() / ratios.len() as f64)
}

/// An objective ready to evaluate: `linear`'s per-sequence figures (it has no parameters) are
/// computed once.
struct Scorer {
    goal: Objective,
    linear: Vec<Option<[f64; 4]>>,
}

impl Scorer {
    fn new(inputs: &[SequenceInput], goal: Objective, cfg: &TrackConfig) -> Self {
        let linear = if goal == Objective::Windows {
            Vec::new()
        } else {
            per_sequence(inputs, Method::Linear, cfg)
        };
        Scorer { goal, linear }
    }

    fn score(&self, inputs: &[SequenceInput], method: Method, cfg: &TrackConfig) -> Option<f64> {
        match self.goal {
            Objective::Windows => objective(inputs, method, cfg),
            Objective::RelativeToLinear => relative_objective(inputs, method, cfg, &self.linear),
            Objective::WorstSequence => relative_per_sequence(inputs, method, cfg, &self.linear)
                .into_iter()
                .reduce(f64::max),
        }
    }
}

/// `method`'s objective of `cfg` as `goal` defines it.
pub fn objective_of(
    inputs: &[SequenceInput],
    method: Method,
    cfg: &TrackConfig,
    goal: Objective,
) -> Option<f64> {
    Scorer::new(inputs, goal, cfg).score(inputs, method, cfg)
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
    /// Ends of the search range that are ends of the parameter's domain (a gain of 0 turns a
    /// feature off, a percentile cannot pass 0 or 100): ending there is no search limit.
    domain: Ends,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Ends {
    Neither,
    Lo,
    Hi,
    Both,
}

/// Search ranges of the noise (Q, R) entries, shared by every filter's own copy. Wide: on FRED's
/// annotations the paper's `kalman` prefers almost no position noise and a velocity measurement
/// it nearly ignores.
const Q_P: Scale = Scale::Log(1e-8, 1e4);
const Q_V: Scale = Scale::Log(1e-2, 1e9);
const R_P: Scale = Scale::Log(1e-4, 1e4);
const R_V: Scale = Scale::Log(1e-2, 1e12);

fn stage_params(method: Method, rpm_noise: bool) -> Vec<Param> {
    macro_rules! p {
        ($name:expr, $($f:ident).+, $scale:expr) => {
            p!($name, $($f).+, $scale, Ends::Neither)
        };
        ($name:expr, $($f:ident).+, $scale:expr, $domain:expr) => {
            Param { name: $name, get: |c| c.$($f).+ as f64, set: |c, v| c.$($f).+ = v as _, scale: $scale, domain: $domain }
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
                domain: Ends::Neither,
            }
        };
    }
    let noise = || {
        vec![
            p!("noise.q_p", noise.q_p, Q_P),
            p!("noise.q_v", noise.q_v, Q_V),
            p!("noise.r_p", noise.r_p, R_P),
            p!("noise.r_v", noise.r_v, R_V),
        ]
    };
    match method {
        Method::Kalman => noise(),
        Method::KalmanRpm if rpm_noise => {
            let mut v = stage_params(Method::KalmanRpm, false);
            v.extend(noise());
            v
        }
        Method::KalmanRpm => vec![
            p!("rpm_norm.smoothing", rpm_norm.smoothing, Scale::Linear(0.01, 1.0, 0.15), Ends::Hi),
            p!("rpm_norm.rdot_scale_s", rpm_norm.rdot_scale_s, Scale::Log(1e-3, 1e3)),
            p!(
                "rpm_norm.hold_frames",
                rpm_norm.hold_frames,
                Scale::Linear(0.0, 90.0, 10.0),
                Ends::Lo
            ),
            Param {
                name: "rpm_norm.range.lo_pct",
                get: |c| match c.rpm_norm.range {
                    RangeMode::Track { lo_pct, .. } => lo_pct,
                    _ => 0.0,
                },
                set: |c, v| {
                    if let RangeMode::Track { lo_pct, .. } = &mut c.rpm_norm.range {
                        *lo_pct = v
                    }
                },
                scale: Scale::Linear(0.0, 45.0, 5.0),
                domain: Ends::Lo,
            },
            Param {
                name: "rpm_norm.range.hi_pct",
                get: |c| match c.rpm_norm.range {
                    RangeMode::Track { hi_pct, .. } => hi_pct,
                    _ => 100.0,
                },
                set: |c, v| {
                    if let RangeMode::Track { hi_pct, .. } = &mut c.rpm_norm.range {
                        *hi_pct = v
                    }
                },
                scale: Scale::Linear(55.0, 100.0, 5.0),
                domain: Ends::Hi,
            },
        ],
        Method::Imm => vec![
            p!("imm.quiet_scale", imm.quiet_scale, Scale::Log(1e-3, 1.0), Ends::Hi),
            p!("imm.manoeuvre_scale", imm.manoeuvre_scale, Scale::Log(1.0, 1e3), Ends::Lo),
            p!("imm.q_a", imm.q_a, Scale::Log(1.0, 1e8)),
            p!("imm.p_stay", imm.p_stay, Scale::Linear(0.5, 0.999, 0.05)),
            p!(
                "imm.ca_forecast_gain",
                imm.ca_forecast_gain,
                Scale::Linear(0.0, 1.0, 0.25),
                Ends::Both
            ),
            own_noise!("imm.noise.q_p", imm, q_p, Q_P),
            own_noise!("imm.noise.q_v", imm, q_v, Q_V),
            own_noise!("imm.noise.r_p", imm, r_p, R_P),
            own_noise!("imm.noise.r_v", imm, r_v, R_V),
        ],
        Method::Adaptive => vec![
            p!("adaptive.ema", adaptive.ema, Scale::Log(0.005, 1.0)),
            p!("adaptive.min", adaptive.min, Scale::Log(0.01, 1.0), Ends::Hi),
            p!("adaptive.max", adaptive.max, Scale::Log(1.0, 1e3), Ends::Lo),
        ],
        Method::KalmanRpmRotor => vec![p!(
            "rotor.spread_gain",
            rotor.spread_gain,
            Scale::Linear(0.0, 64.0, 2.0),
            Ends::Lo
        )],
        Method::KalmanDamped => vec![p!(
            "damped.decay_per_s",
            damped.decay_per_s,
            Scale::Linear(0.0, 6.0, 0.5),
            Ends::Lo
        )],
        Method::ImmCt => vec![
            p!("imm_ct.quiet_scale", imm_ct.quiet_scale, Scale::Log(1e-4, 1.0), Ends::Hi),
            p!("imm_ct.q_a", imm_ct.q_a, Scale::Log(1.0, 1e8)),
            p!("imm_ct.turn_rate", imm_ct.turn_rate, Scale::Linear(0.0, 6.0, 0.5), Ends::Lo),
            p!("imm_ct.ct_scale", imm_ct.ct_scale, Scale::Log(1e-4, 10.0)),
            p!("imm_ct.p_stay", imm_ct.p_stay, Scale::Linear(0.5, 0.999, 0.05)),
            p!(
                "imm_ct.ca_forecast_gain",
                imm_ct.ca_forecast_gain,
                Scale::Linear(0.0, 1.0, 0.25),
                Ends::Both
            ),
            p!("imm_ct.decay_per_s", imm_ct.decay_per_s, Scale::Linear(0.0, 6.0, 0.5), Ends::Lo),
            own_noise!("imm_ct.noise.q_p", imm_ct, q_p, Q_P),
            own_noise!("imm_ct.noise.q_v", imm_ct, q_v, Q_V),
            own_noise!("imm_ct.noise.r_p", imm_ct, r_p, R_P),
            own_noise!("imm_ct.noise.r_v", imm_ct, r_v, R_V),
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
    StageStart {
        method: Method,
        objective: f64,
    },
    StageSkipped {
        method: Method,
    },
    Accepted {
        method: Method,
        param: &'static str,
        value: f64,
        objective: f64,
    },
    StageDone {
        method: Method,
        objective: f64,
        evaluations: usize,
    },
    /// A stage ended with `param` on a bound of its search range: the best value may lie beyond.
    OnBound(BoundHit),
}

/// A parameter that ended a stage on a bound of its search range.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundHit {
    pub method: Method,
    pub param: &'static str,
    pub value: f64,
    /// The search range `[lo, hi]`.
    pub range: (f64, f64),
}

impl std::fmt::Display for BoundHit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let side = if self.value <= self.range.0 { "lower" } else { "upper" };
        write!(f, "{} ({}) ended on the {side} bound of its search range [{}, {}]: {}; the best value may lie beyond", self.param, self.method.name(), self.range.0, self.range.1, self.value)
    }
}

impl BoundHit {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({"method": self.method.name(), "param": self.param, "value": self.value, "range": [self.range.0, self.range.1]})
    }
}

/// Rounds of coordinate search per stage unless told otherwise.
pub const DEFAULT_ROUNDS: usize = 6;

/// How `tune` searches: the one definition `tune` and `crossval` share, so that `crossval`'s
/// held-out figures are those of the configuration `tune` would write.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Stages to run (run in [`STAGES`] order; others keep the starting values).
    pub stages: Vec<Method>,
    /// Rounds of coordinate search per stage (a stage also stops after three rounds without
    /// improvement at shrinking steps).
    pub rounds: usize,
    /// The `kalman-rpm` stage also searches Q and R (then shared by `kalman`): asks whether RPM
    /// modulation helps over its own best noise, not only over `kalman`'s.
    pub rpm_noise: bool,
    pub objective: Objective,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            stages: STAGES.to_vec(),
            rounds: DEFAULT_ROUNDS,
            rpm_noise: false,
            objective: Objective::default(),
        }
    }
}

/// What tuning produced.
#[derive(Clone, Debug)]
pub struct Tuned {
    pub config: TrackConfig,
    /// Parameters that ended on a search bound (also sent to the log as [`TuneEvent::OnBound`]).
    pub on_bound: Vec<BoundHit>,
}

/// Tune `start` on `inputs` with the default [`Settings`] except `rounds`; `log` receives
/// progress.
pub fn tune(
    inputs: &[SequenceInput],
    start: TrackConfig,
    rounds: usize,
    log: impl FnMut(&TuneEvent),
) -> TrackConfig {
    run(inputs, start, &Settings { rounds, ..Settings::default() }, log).config
}

/// Coordinate search of `start` on `inputs` as `settings` say.
pub fn run(
    inputs: &[SequenceInput],
    start: TrackConfig,
    settings: &Settings,
    mut log: impl FnMut(&TuneEvent),
) -> Tuned {
    let Settings { ref stages, rounds, rpm_noise, objective: goal } = *settings;
    let scorer = Scorer::new(inputs, goal, &start);
    let objective = |inputs: &[SequenceInput], method: Method, cfg: &TrackConfig| {
        scorer.score(inputs, method, cfg)
    };
    let mut on_bound = Vec::new();
    let mut cfg = start;
    // The IMMs keep their own copy of Q and R: pinned to the starting noise here, the `kalman`
    // stage's changes to the shared noise cannot raise their objectives (imm's once rose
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
                        let f: &[f64] = if shrink == 0 {
                            &[0.25, 0.5, 2.0, 4.0]
                        } else {
                            &[std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::SQRT_2]
                        };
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
                            log(&TuneEvent::Accepted {
                                method,
                                param: p.name,
                                value: (p.get)(&cfg),
                                objective: o,
                            });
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
        for p in &params {
            let (lo, hi) = match p.scale {
                Scale::Log(lo, hi) | Scale::Linear(lo, hi, _) => (lo, hi),
            };
            let value = (p.get)(&cfg);
            let at_lo = value <= lo && !matches!(p.domain, Ends::Lo | Ends::Both);
            let at_hi = value >= hi && !matches!(p.domain, Ends::Hi | Ends::Both);
            if at_lo || at_hi {
                let hit = BoundHit { method, param: p.name, value, range: (lo, hi) };
                log(&TuneEvent::OnBound(hit.clone()));
                on_bound.push(hit);
            }
        }
    }
    Tuned { config: cfg, on_bound }
}
