//! RPM normalisation for the RPM-modulated filter: from a track's RPM series to `r ∈ [0,1]`
//! and `ṙ ∈ [−1,1]` per frame (docs/method.md §3 leaves this to us; docs/evaluation.md states it).
//!
//! Per track, in frame order:
//! 1. **Smoothing.** An exponential moving average `s ← s + β (rpm − s)` over the frames that
//!    have an estimate (`β = 1`: none). It restarts when more than `hold_frames` frames passed
//!    since the last estimate.
//! 2. **Range.** `causal` (the default): running min/max of the smoothed RPM so far, so a
//!    forecast at frame k uses no RPM after k. `track`: the `lo_pct`/`hi_pct` percentiles of the
//!    track's smoothed RPM over the whole sequence — look-ahead, an explicitly **offline**
//!    option (reports say so). `fixed`: a `[lo, hi]` in RPM (e.g. per drone class).
//!    `r = clamp((s − lo)/(hi − lo), 0, 1)`; a range narrower than `min_span_rpm` gives `r = 0`
//!    (no evidence of throttle change, so the filter behaves as plain `kalman`).
//! 3. **Rate.** `ṙ = clamp(τ (r_k − r_j)/((k − j) Δt), −1, 1)` with `j` the previous frame with an
//!    estimate (within `hold_frames`) and `τ = rdot_scale_s`; `0` at the first estimate.
//! 4. **Frames without an estimate.** `missing = hold`: the last `r` is kept with `ṙ = 0` for up
//!    to `hold_frames` frames; after that, and always with `missing = unit`, the frame has no
//!    value and the filter uses `α_v = 1`.

use crate::fred::annotations::Frame;
use crate::track::DT_S;

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "mode", rename_all = "lowercase", deny_unknown_fields)]
pub enum RangeMode {
    Track { lo_pct: f64, hi_pct: f64 },
    Causal,
    Fixed { lo: f64, hi: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Missing {
    Hold,
    Unit,
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RpmNorm {
    pub range: RangeMode,
    /// EMA factor β ∈ (0, 1]; 1 means no smoothing.
    pub smoothing: f64,
    /// τ in seconds: `ṙ` is the change of `r` over τ.
    pub rdot_scale_s: f64,
    pub missing: Missing,
    pub hold_frames: u32,
    pub min_span_rpm: f64,
}

impl Default for RpmNorm {
    /// Tuned on a synthetic training set (`rotorcast synth --seed 1000 --sequences 8
    /// --duration 30`) with the default noise fixed (BENCHMARKS.md).
    fn default() -> Self {
        Self {
            // Causal: a forecast at frame k sees only RPM up to k. `track` stays an
            // explicit, offline option.
            range: RangeMode::Causal,
            smoothing: 0.2,
            rdot_scale_s: 10.0,
            missing: Missing::Hold,
            hold_frames: 15,
            min_span_rpm: 100.0,
        }
    }
}

/// Normalised RPM at one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormRpm {
    pub r: f64,
    pub rdot: f64,
}

/// The paper's modulation: `α_v = max(0.5, 1 + 2r + max(0, ṙ))`; `None` (no RPM) gives 1.
pub fn alpha_rpm(n: Option<NormRpm>) -> f64 {
    match n {
        Some(NormRpm { r, rdot }) => (1.0 + 2.0 * r + rdot.max(0.0)).max(0.5),
        None => 1.0,
    }
}

impl RpmNorm {
    /// Check the parameters; the message names the bad one.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.smoothing > 0.0 && self.smoothing <= 1.0) {
            return Err(format!("rpm_norm.smoothing must be in (0, 1], got {}", self.smoothing));
        }
        if !(self.rdot_scale_s.is_finite() && self.rdot_scale_s >= 0.0) {
            return Err(format!("rpm_norm.rdot_scale_s must be ≥ 0, got {}", self.rdot_scale_s));
        }
        if !(self.min_span_rpm.is_finite() && self.min_span_rpm >= 0.0) {
            return Err(format!("rpm_norm.min_span_rpm must be ≥ 0, got {}", self.min_span_rpm));
        }
        match self.range {
            RangeMode::Track { lo_pct, hi_pct } if !(0.0..=100.0).contains(&lo_pct) || !(lo_pct..=100.0).contains(&hi_pct) => {
                Err(format!("rpm_norm.range percentiles must satisfy 0 ≤ lo_pct ≤ hi_pct ≤ 100, got {lo_pct}, {hi_pct}"))
            }
            RangeMode::Fixed { lo, hi } if !(lo.is_finite() && hi.is_finite() && lo <= hi) => {
                Err(format!("rpm_norm.range fixed needs finite lo ≤ hi, got {lo}, {hi}"))
            }
            _ => Ok(()),
        }
    }

    /// Normalised RPM for each frame of a track (same order as `frames`). `rpm_at(k)` gives the
    /// estimate at frame k, if any; non-finite or non-positive values count as no estimate.
    pub fn normalise(
        &self,
        frames: &[Frame],
        rpm_at: impl Fn(i64) -> Option<f64>,
    ) -> Vec<Option<NormRpm>> {
        let hold = self.hold_frames as i64;
        // 1. smoothed RPM per frame (None where no estimate).
        let mut smoothed: Vec<Option<f64>> = Vec::with_capacity(frames.len());
        let mut ema: Option<(i64, f64)> = None;
        for f in frames {
            let v = rpm_at(f.k).filter(|v| v.is_finite() && *v > 0.0);
            smoothed.push(v.map(|v| {
                let s = match ema {
                    Some((k0, s)) if f.k - k0 <= hold.max(1) => s + self.smoothing * (v - s),
                    _ => v,
                };
                ema = Some((f.k, s));
                s
            }));
        }
        // 2. range.
        let offline = match self.range {
            RangeMode::Track { lo_pct, hi_pct } => {
                let mut vals: Vec<f64> = smoothed.iter().flatten().copied().collect();
                vals.sort_by(f64::total_cmp);
                Some((percentile(&vals, lo_pct), percentile(&vals, hi_pct)))
            }
            RangeMode::Fixed { lo, hi } => Some((Some(lo), Some(hi))),
            RangeMode::Causal => None,
        };
        let mut run_min = f64::INFINITY;
        let mut run_max = f64::NEG_INFINITY;
        let mut out = Vec::with_capacity(frames.len());
        let mut last: Option<(i64, f64)> = None; // (frame, r) of the last estimate
        for (f, s) in frames.iter().zip(&smoothed) {
            let Some(s) = *s else {
                out.push(match (self.missing, last) {
                    (Missing::Hold, Some((k0, r))) if f.k - k0 <= hold => {
                        Some(NormRpm { r, rdot: 0.0 })
                    }
                    _ => None,
                });
                continue;
            };
            let (lo, hi) = match offline {
                Some((lo, hi)) => (lo.unwrap_or(s), hi.unwrap_or(s)),
                None => {
                    run_min = run_min.min(s);
                    run_max = run_max.max(s);
                    (run_min, run_max)
                }
            };
            let r = if hi - lo < self.min_span_rpm.max(f64::MIN_POSITIVE) {
                0.0
            } else {
                ((s - lo) / (hi - lo)).clamp(0.0, 1.0)
            };
            let rdot = match last {
                Some((k0, r0)) if f.k - k0 <= hold.max(1) => {
                    (self.rdot_scale_s * (r - r0) / ((f.k - k0) as f64 * DT_S)).clamp(-1.0, 1.0)
                }
                _ => 0.0,
            };
            last = Some((f.k, r));
            out.push(Some(NormRpm { r, rdot }));
        }
        out
    }
}

/// Percentile `pct ∈ [0, 100]` with linear interpolation between order statistics (`sorted`
/// ascending; numpy's default). The crate's one quantile rule: `bench::accuracy::quantile`,
/// `eval::metrics::Quartiles` and the bootstrap intervals all call it.
pub fn percentile(sorted: &[f64], pct: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let pos = (pct / 100.0).clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64))
}
