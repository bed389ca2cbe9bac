//! Step 4, the paper's estimator: histogram peak → period → RPM (docs/method.md §2).

use super::config::StageParams;

/// The histogram's peak bin (lowest bin on ties) and the total count `ΣH`.
/// `None` for the bin when the histogram is all zero.
pub fn peak(hist: &[u32]) -> (Option<u32>, u32) {
    let mut best: Option<(u32, u32)> = None;
    let mut samples = 0u32;
    for (b, &c) in hist.iter().enumerate() {
        samples += c;
        if c > 0 && best.is_none_or(|(_, bc)| c > bc) {
            best = Some((b as u32, c));
        }
    }
    (best.map(|(b, _)| b), samples)
}

/// RPM of a blade-passage period `T` µs with `blades` blades: `60 / (T · N_b)`.
pub fn rpm_from_period_us(period_us: f64, blades: u32) -> f64 {
    60.0e6 / (period_us * blades as f64)
}

/// The paper's estimate of one histogram.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PaperEstimate {
    pub peak_bin: Option<u32>,
    pub samples: u32,
    /// `T = (b* + 0.5) · bin` µs, when `samples ≥ min_samples`.
    pub period_us: Option<f64>,
    pub rpm: Option<f64>,
}

/// `b* = argmax H`, `samples = ΣH`; no RPM below `min_samples`; else `T = (b*+0.5)·bin`,
/// `RPM = 60/(T·N_b)`.
pub fn paper_estimate(hist: &[u32], params: &StageParams, blades: u32) -> PaperEstimate {
    let (peak_bin, samples) = peak(hist);
    let period_us = match peak_bin {
        Some(b) if samples >= params.min_samples.max(1) => {
            Some((b as f64 + 0.5) * params.bin_us as f64)
        }
        _ => None,
    };
    PaperEstimate {
        peak_bin,
        samples,
        period_us,
        rpm: period_us.map(|t| rpm_from_period_us(t, blades)),
    }
}
