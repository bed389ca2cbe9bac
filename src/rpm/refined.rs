//! A refined estimator (`--rpm-method refined`), beyond the paper.
//!
//! The paper's estimate has two error sources: 100 µs bins (±3 % at a 1.7 ms blade-passage
//! period) and a 100 ms window that lags RPM changes. This estimator keeps every interval at µs
//! resolution with its ON time, and
//! 1. finds the mode on the paper's histogram, smoothed over three bins so that a peak split
//!    across a bin edge is not lost, then checks the half period (a missed blade doubles Δ):
//!    if the band around `T/2` holds at least `HALF_RATIO` of the mode's band, it takes `T/2`;
//! 2. narrows to the intervals within ±`BAND` of the mode and takes their median (µs precision);
//! 3. adapts the window to the period: only intervals ending in the last `ADAPT_PERIODS · T`
//!    (at least `MIN_WINDOW_US`, at most the job window) count, when they are at least
//!    `min_samples`; this cuts the lag behind RPM bursts;
//! 4. reports a confidence: the share of all window intervals inside the final band.
//!
//! It reads the same job events and the same propeller pixels as the paper's estimator.

use super::jobs::StageParams;
use super::peak::rpm_from_period_us;

/// One ON-to-ON-across-OFF interval: ON time (job-relative µs) and length Δ (µs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Period {
    pub t: u32,
    pub delta: u32,
}

/// Half-width of the band around the mode, relative.
pub const BAND: f64 = 0.06;
/// The half period wins when its band holds this share of the mode band's count.
pub const HALF_RATIO: f64 = 0.5;
/// Adaptive window length in blade-passage periods.
pub const ADAPT_PERIODS: f64 = 12.0;
/// Shortest adaptive window.
pub const MIN_WINDOW_US: f64 = 20_000.0;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefinedEstimate {
    pub period_us: Option<f64>,
    pub rpm: Option<f64>,
    /// Intervals the final median used.
    pub used: u32,
    /// Share of the window's intervals within ±BAND of the final period (0..=1).
    pub confidence: Option<f64>,
}

/// Estimate from the intervals of one job (or one rotor) and that job's paper histogram.
/// `periods` is reordered. No estimate when `ΣH < min_samples` (same rule as the paper).
pub fn refined_estimate(
    periods: &[Period],
    hist: &[u32],
    params: &StageParams,
    blades: u32,
) -> RefinedEstimate {
    let total = periods.len() as u32;
    if total < params.min_samples.max(1) {
        return RefinedEstimate::default();
    }
    let bin = params.bin_us as f64;
    // 1. Smoothed mode (lowest on ties), then the half-period check.
    let smooth = |b: usize| {
        let l = if b > 0 { hist[b - 1] } else { 0 };
        let r = hist.get(b + 1).copied().unwrap_or(0);
        2 * hist[b] + l + r
    };
    let mut best = 0usize;
    for b in 1..hist.len() {
        if smooth(b) > smooth(best) {
            best = b;
        }
    }
    let deltas: Vec<u32> = periods.iter().map(|p| p.delta).collect();
    let mut mode = band_median(&deltas, (best as f64 + 0.5) * bin, 2.0 * BAND)
        .unwrap_or((best as f64 + 0.5) * bin);
    let in_band = |d: &[u32], c: f64| d.iter().filter(|&&x| (x as f64 - c).abs() <= BAND * c).count();
    let half = mode / 2.0;
    if half >= bin && in_band(&deltas, half) as f64 >= HALF_RATIO * in_band(&deltas, mode) as f64 {
        mode = half;
    }
    // 2.–3. Median within the band, over the adaptive window.
    let window = (ADAPT_PERIODS * mode).clamp(MIN_WINDOW_US, (params.span - params.window_start) as f64);
    let t_from = params.span as f64 - window;
    let mut recent: Vec<u32> = periods
        .iter()
        .filter(|p| p.t as f64 > t_from && (p.delta as f64 - mode).abs() <= BAND * mode)
        .map(|p| p.delta)
        .collect();
    if (recent.len() as u32) < params.min_samples.max(1) {
        recent = deltas.iter().copied().filter(|&d| (d as f64 - mode).abs() <= BAND * mode).collect();
    }
    let Some(period) = band_median(&recent, mode, BAND) else {
        return RefinedEstimate::default();
    };
    let used = recent.len() as u32;
    let confidence = in_band(&deltas, period) as f64 / total as f64;
    RefinedEstimate {
        period_us: Some(period),
        rpm: Some(rpm_from_period_us(period, blades)),
        used,
        confidence: Some(confidence),
    }
}

/// Median (lower middle, then mean of the two middles) of the values within ±`rel` of `centre`.
fn band_median(values: &[u32], centre: f64, rel: f64) -> Option<f64> {
    let mut v: Vec<u32> = values
        .iter()
        .copied()
        .filter(|&d| (d as f64 - centre).abs() <= rel * centre)
        .collect();
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let n = v.len();
    let m = if n % 2 == 1 {
        v[n / 2] as f64
    } else {
        (v[n / 2 - 1] as f64 + v[n / 2] as f64) / 2.0
    };
    Some(m)
}
