//! Innovation-adaptive process noise: the velocity block of Q is scaled by
//! `α_v = clamp(e, min, max)`, where `e` is an exponential moving average (factor `ema`) of
//! `NIS/4`. With a well-matched model NIS averages 4 (χ², 4 dof), so `α_v ≈ 1` and the method is
//! plain `kalman`; persistent large innovations (a manoeuvre) raise Q until the filter follows.

use super::{cv::motion, measurement};
use crate::track::config::AdaptiveConfig;
use crate::track::kalman::{CvKalman, Noise, M};
use crate::track::motion::Motion;
use crate::track::DT_S;

pub fn run_adaptive(c: &[[f64; 2]], noise: &Noise, cfg: &AdaptiveConfig) -> Vec<Option<Motion>> {
    let mut out = vec![None; c.len()];
    if c.len() < 2 {
        return out;
    }
    let mut kf = CvKalman::start(measurement(c, 1), *noise, DT_S);
    out[1] = Some(motion(&kf.state()));
    let mut e: f64 = 1.0;
    for i in 2..c.len() {
        let alpha = e.clamp(cfg.min, cfg.max);
        if let Some(inn) = kf.step(&measurement(c, i), alpha) {
            e += cfg.ema * (inn.nis / M as f64 - e);
        }
        out[i] = Some(motion(&kf.state()));
    }
    out
}
