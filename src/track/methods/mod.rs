//! The forecasting methods and how they are run over a track's segments.
//!
//! Every method sees one segment at a time (a gap re-initialises it, docs/method.md §3) and returns
//! one `Option<Motion>` per frame of the segment: the forecast made at that frame, or `None` where
//! it has too little history (frame 0 for the filters, frames 0–3 for `linear`). Window
//! selection ([`crate::eval::windows`]) only asks for frames with 4 frames of history, where every
//! method has a forecast.

mod adaptive;
mod cv;
mod imm;
mod linear;

pub use adaptive::run_adaptive;
pub use cv::run_cv;
pub use imm::{run_imm, run_imm_ct};
pub use linear::run_linear;

use crate::fred::annotations::{Frame, Track};
use crate::track::config::TrackConfig;
use crate::track::motion::Motion;
use crate::track::rpm_norm::{alpha_rpm, NormRpm};
use crate::track::DT_S;
use nalgebra::Vector4;
use std::collections::BTreeMap;

/// RPM per (track id, frame k); frames without an estimate are absent.
pub type RpmSeries = BTreeMap<(u32, i64), f64>;
/// RPM of each rotor per (track id, frame k).
pub type RotorRpmSeries = BTreeMap<(u32, i64), Vec<f64>>;

/// The RPM a sequence has. `None` means the sequence has no such data (no event file, no
/// ground truth), which makes the methods that need it unavailable there, never zero.
#[derive(Clone, Copy, Debug, Default)]
pub struct RpmInputs<'a> {
    /// Estimated RPM (the paper's estimator, docs/method.md §2).
    pub rpm: Option<&'a RpmSeries>,
    /// Estimated RPM per rotor.
    pub rotor_rpm: Option<&'a RotorRpmSeries>,
    /// True RPM (synthetic data only; the mean over the drone's rotors).
    pub true_rpm: Option<&'a RpmSeries>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Method {
    Linear,
    Kalman,
    KalmanRpm,
    Imm,
    Adaptive,
    KalmanRpmRotor,
    OracleRpm,
    KalmanDamped,
    ImmCt,
    ImmRpm,
}

/// Why a method cannot run on a sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Unavailable {
    #[error("no RPM estimates for this sequence (no readable event file, no rpm.csv)")]
    NoRpm,
    #[error("no per-rotor RPM estimates")]
    NoRotorRpm,
    #[error("no ground-truth RPM (not a synthetic sequence)")]
    NoTrueRpm,
    /// RPM estimated from a damaged (e.g. truncated) event file is not scored; the sequence's
    /// `damage` says where.
    #[error("the event file is damaged: RPM from it not used (see the sequence's damage)")]
    DamagedEvents,
}

impl Method {
    pub const ALL: [Method; 10] = [
        Method::Linear,
        Method::Kalman,
        Method::KalmanRpm,
        Method::Imm,
        Method::Adaptive,
        Method::KalmanRpmRotor,
        Method::OracleRpm,
        Method::KalmanDamped,
        Method::ImmCt,
        Method::ImmRpm,
    ];
    /// The paper's three methods, `eval`'s default.
    pub const PAPER: [Method; 3] = [Method::Linear, Method::Kalman, Method::KalmanRpm];

    pub fn name(self) -> &'static str {
        match self {
            Method::Linear => "linear",
            Method::Kalman => "kalman",
            Method::KalmanRpm => "kalman-rpm",
            Method::Imm => "imm",
            Method::Adaptive => "adaptive",
            Method::KalmanRpmRotor => "kalman-rpm-rotor",
            Method::OracleRpm => "oracle-rpm",
            Method::KalmanDamped => "kalman-damped",
            Method::ImmCt => "imm-ct",
            Method::ImmRpm => "imm-rpm",
        }
    }

    pub fn parse(name: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Parse a comma-separated list (`all` and `paper` are accepted as shorthands).
    pub fn parse_list(list: &str) -> Result<Vec<Method>, String> {
        let mut out = Vec::new();
        for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let add: Vec<Method> = match name {
                "all" => Method::ALL.to_vec(),
                "paper" => Method::PAPER.to_vec(),
                _ => vec![Method::parse(name).ok_or_else(|| {
                    let known: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
                    format!("unknown method {name:?} (known: {}, all, paper)", known.join(", "))
                })?],
            };
            for m in add {
                if !out.contains(&m) {
                    out.push(m);
                }
            }
        }
        if out.is_empty() {
            return Err("no methods given".into());
        }
        Ok(out)
    }

    /// Whether the method uses estimated RPM (so `eval` should estimate it from events).
    pub fn needs_rpm(self) -> bool {
        matches!(self, Method::KalmanRpm | Method::KalmanRpmRotor | Method::ImmRpm)
    }

    /// The RPM-free method an RPM-informed one is compared with (same filter, no RPM).
    pub fn rpm_free_counterpart(self) -> Option<Method> {
        match self {
            Method::KalmanRpm | Method::KalmanRpmRotor | Method::OracleRpm => Some(Method::Kalman),
            Method::ImmRpm => Some(Method::ImmCt),
            _ => None,
        }
    }

    /// Whether the method can run with these inputs.
    pub fn check(self, inputs: &RpmInputs) -> Result<(), Unavailable> {
        match self {
            Method::KalmanRpm | Method::ImmRpm if inputs.rpm.is_none() => Err(Unavailable::NoRpm),
            Method::KalmanRpmRotor if inputs.rotor_rpm.is_none() => Err(Unavailable::NoRotorRpm),
            Method::OracleRpm if inputs.true_rpm.is_none() => Err(Unavailable::NoTrueRpm),
            _ => Ok(()),
        }
    }
}

/// Box centres of a segment.
pub fn centres(frames: &[Frame]) -> Vec<[f64; 2]> {
    frames
        .iter()
        .map(|f| {
            let (x, y) = f.bbox.center();
            [x, y]
        })
        .collect()
}

/// The measurement at segment frame `i ≥ 1`: the centre and the finite-difference velocity over
/// `b = min(baseline, i)` frames, `(c_i − c_{i−b})/(bΔt)`. `baseline = 1` is docs/method.md §3's
/// one-frame difference; on hand-drawn whole-pixel boxes its noise is `√2·σ/Δt` (σ the centre
/// noise), which a longer baseline divides by `b` (see [`crate::track::config::MeasureConfig`]).
pub fn measurement(c: &[[f64; 2]], i: usize, baseline: usize) -> Vector4<f64> {
    let b = baseline.clamp(1, i);
    let dt = b as f64 * DT_S;
    Vector4::new(c[i][0], c[i][1], (c[i][0] - c[i - b][0]) / dt, (c[i][1] - c[i - b][1]) / dt)
}

/// Forecasts of `method` for every frame of every segment of `track` (segments in the order of
/// [`Track::segments`]).
pub fn forecast_track(
    method: Method,
    cfg: &TrackConfig,
    track: &Track,
    inputs: &RpmInputs,
) -> Result<Vec<Vec<Option<Motion>>>, Unavailable> {
    method.check(inputs)?;
    // Per-frame α_v (or imm-rpm's tilt) over the whole track (normalisation spans segments; see
    // rpm_norm).
    let alphas: Option<Vec<f64>> = match method {
        Method::KalmanRpm | Method::OracleRpm => {
            let series = if method == Method::KalmanRpm { inputs.rpm } else { inputs.true_rpm };
            let series = series.ok_or(Unavailable::NoRpm)?;
            let norm =
                cfg.rpm_norm.normalise(&track.frames, |k| series.get(&(track.id, k)).copied());
            Some(norm.into_iter().map(alpha_rpm).collect())
        }
        Method::ImmRpm => {
            let series = inputs.rpm.ok_or(Unavailable::NoRpm)?;
            let norm =
                cfg.rpm_norm.normalise(&track.frames, |k| series.get(&(track.id, k)).copied());
            let g = cfg.imm_rpm;
            Some(
                norm.into_iter()
                    .map(|n| n.map_or(0.0, |n| g.r_gain * n.r + g.rdot_gain * n.rdot.max(0.0)))
                    .collect(),
            )
        }
        Method::KalmanRpmRotor => {
            let series = inputs.rotor_rpm.ok_or(Unavailable::NoRotorRpm)?;
            let mean_at = |k: i64| {
                let r = series.get(&(track.id, k))?;
                let valid: Vec<f64> =
                    r.iter().copied().filter(|v| v.is_finite() && *v > 0.0).collect();
                (!valid.is_empty()).then(|| valid.iter().sum::<f64>() / valid.len() as f64)
            };
            let norm = cfg.rpm_norm.normalise(&track.frames, mean_at);
            Some(
                track
                    .frames
                    .iter()
                    .zip(norm)
                    .map(|(f, n)| {
                        rotor_alpha(n, series.get(&(track.id, f.k)), cfg.rotor.spread_gain)
                    })
                    .collect(),
            )
        }
        _ => None,
    };
    let mut out = Vec::new();
    let mut offset = 0;
    for seg in track.segments() {
        let c = centres(seg);
        // The paper's filters measure velocity as the paper does; the further ones as tuned.
        let b = match method {
            Method::Kalman | Method::KalmanRpm | Method::KalmanRpmRotor | Method::OracleRpm => {
                cfg.measure.velocity_baseline
            }
            _ => cfg.measure.extended_velocity_baseline,
        } as usize;
        let a = alphas.as_deref().unwrap_or(&[]);
        let motions = match method {
            Method::Linear => run_linear(&c),
            Method::Kalman => run_cv(&c, &cfg.noise, b, |_| 1.0),
            Method::KalmanDamped => {
                let mut m = run_cv(&c, &cfg.noise, b, |_| 1.0);
                m.iter_mut().flatten().for_each(|m| *m = m.damped(cfg.damped.decay_per_s));
                m
            }
            Method::Imm => run_imm(&c, &cfg.imm.noise.unwrap_or(cfg.noise), b, &cfg.imm),
            Method::ImmCt => {
                run_imm_ct(&c, &cfg.imm_ct.noise.unwrap_or(cfg.noise), b, &cfg.imm_ct, |_| 0.0)
            }
            // `a` holds the per-frame tilt for imm-rpm (0 where no RPM).
            Method::ImmRpm => {
                run_imm_ct(&c, &cfg.imm_ct.noise.unwrap_or(cfg.noise), b, &cfg.imm_ct, |i| {
                    a.get(offset + i).copied().unwrap_or(0.0)
                })
            }
            Method::Adaptive => run_adaptive(&c, &cfg.noise, b, &cfg.adaptive),
            Method::KalmanRpm | Method::OracleRpm | Method::KalmanRpmRotor => {
                run_cv(&c, &cfg.noise, b, |i| a.get(offset + i).copied().unwrap_or(1.0))
            }
        };
        offset += seg.len();
        out.push(motions);
    }
    Ok(out)
}

/// `α_v` with the rotor-spread term; frames without rotor RPM fall back to the paper's term.
pub fn rotor_alpha(n: Option<NormRpm>, rotors: Option<&Vec<f64>>, gain: f64) -> f64 {
    let base = alpha_rpm(n);
    let spread = rotors.and_then(|r| {
        let valid: Vec<f64> = r.iter().copied().filter(|v| v.is_finite() && *v > 0.0).collect();
        if valid.len() < 2 {
            return None;
        }
        let mean = valid.iter().sum::<f64>() / valid.len() as f64;
        let (lo, hi) = valid
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        Some(((hi - lo) / mean).clamp(0.0, 1.0))
    });
    base + gain * spread.unwrap_or(0.0)
}
