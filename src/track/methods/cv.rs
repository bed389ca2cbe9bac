//! The constant-velocity Kalman filter over a segment with a per-frame velocity-noise scale
//! `α_v`: `kalman` (α_v = 1), `kalman-rpm`, `kalman-rpm-rotor`, `oracle-rpm`, and
//! `kalman-damped` (kalman with a damped forecast, [`crate::track::config::DampedConfig`]).
use super::measurement;
use crate::track::kalman::{CvKalman, Noise};
use crate::track::motion::Motion;
use crate::track::DT_S;
use nalgebra::Vector4;

/// `alpha(i)` is the scale of Q for the prediction into segment frame `i`; `baseline` the
/// velocity measurement's baseline in frames ([`measurement`]).
pub fn run_cv(
    c: &[[f64; 2]],
    noise: &Noise,
    baseline: usize,
    mut alpha: impl FnMut(usize) -> f64,
) -> Vec<Option<Motion>> {
    let mut out = vec![None; c.len()];
    if c.len() < 2 {
        return out;
    }
    let mut kf = CvKalman::start(measurement(c, 1, baseline), *noise, DT_S);
    out[1] = Some(motion(&kf.state()));
    for (i, slot) in out.iter_mut().enumerate().skip(2) {
        kf.step(&measurement(c, i, baseline), alpha(i));
        *slot = Some(motion(&kf.state()));
    }
    out
}

pub(super) fn motion(x: &Vector4<f64>) -> Motion {
    Motion { p: [x[0], x[1]], v: [x[2], x[3]], a: [0.0; 2], decay: 0.0 }
}
