//! Innovation-adaptive process noise, relative to the filter's own innovation statistics: the
//! velocity block of Q is scaled by `α_v = clamp(f / b, min, max)`, where `f` is a fast
//! exponential moving average (factor `ema`) of the NIS and `b` a slow one (factor
//! `baseline_ema`), both seeded with the segment's first NIS.
//!
//! Why relative: the absolute rule `EMA(NIS)/4` assumes R and Q are calibrated (NIS ~ χ²₄). The
//! shipped R deliberately over-states the velocity noise (the filter then learns velocity from
//! positions), so NIS averages 0.05–0.2 and the absolute rule never left `α_v = 1`. The ratio
//! to the filter's own long-run NIS is invariant to that scale: a manoeuvre still makes recent
//! innovations large compared with the usual ones, whatever R is.
use super::{cv::motion, measurement};
use crate::track::config::AdaptiveConfig;
use crate::track::kalman::{CvKalman, Noise};
use crate::track::motion::Motion;
use crate::track::DT_S;

pub fn run_adaptive(
    c: &[[f64; 2]],
    noise: &Noise,
    baseline: usize,
    cfg: &AdaptiveConfig,
) -> Vec<Option<Motion>> {
    let mut out = vec![None; c.len()];
    if c.len() < 2 {
        return out;
    }
    let mut kf = CvKalman::start(measurement(c, 1, baseline), *noise, DT_S);
    out[1] = Some(motion(&kf.state()));
    let mut stats: Option<(f64, f64)> = None; // (fast, slow) NIS averages
    for (i, slot) in out.iter_mut().enumerate().skip(2) {
        let alpha = match stats {
            Some((f, b)) if b > 0.0 => (f / b).clamp(cfg.min, cfg.max),
            _ => 1.0_f64.clamp(cfg.min, cfg.max),
        };
        if let Some(inn) = kf.step(&measurement(c, i, baseline), alpha) {
            stats = Some(match stats {
                None => (inn.nis, inn.nis),
                Some((f, b)) => (f + cfg.ema * (inn.nis - f), b + cfg.baseline_ema * (inn.nis - b)),
            });
        }
        *slot = Some(motion(&kf.state()));
    }
    out
}
