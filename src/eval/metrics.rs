//! Displacement errors of one forecast, and order statistics of per-sequence means.

use crate::track::{Motion, DT_S};

/// Per-step errors `‖ĉ_{k+h} − c_{k+h}‖₂`, h = 1…truth.len(), written into `out`; returns
/// `(ADE, FDE)`: their mean and the last one. `truth[h−1]` is the centre at frame `k + h`.
/// An empty `truth` gives `(NaN, NaN)`; callers only pass whole horizons.
pub fn displacement_errors(forecast: &Motion, truth: &[[f64; 2]], out: &mut [f64]) -> (f64, f64) {
    let mut sum = 0.0;
    let mut last = f64::NAN;
    for (h, (c, o)) in truth.iter().zip(out.iter_mut()).enumerate() {
        let p = forecast.at((h + 1) as f64 * DT_S);
        let e = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt();
        *o = e;
        sum += e;
        last = e;
    }
    (sum / truth.len() as f64, last)
}

/// Median and quartiles (linear interpolation between order statistics, as numpy's default).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Quartiles {
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub min: f64,
    pub max: f64,
}

impl Quartiles {
    pub fn of(values: &[f64]) -> Option<Quartiles> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| crate::track::rpm_norm::percentile(&v, p);
        Some(Quartiles {
            q1: q(25.0)?,
            median: q(50.0)?,
            q3: q(75.0)?,
            min: *v.first()?,
            max: *v.last()?,
        })
    }
}
