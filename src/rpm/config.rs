//! Parameters of RPM estimation, with the paper's defaults (docs/method.md §2): [`RpmConfig`], the
//! per-batch [`StageParams`] derived from it and the refined estimator's [`RefinedParams`].
//! They live here, importing nothing else of `rpm`, so that the stage modules depend on this one
//! and not on each other.

use crate::error::{Error, Result};
use bytemuck::{Pod, Zeroable};

/// All parameters of the RPM stage. `Default` gives the paper's values.
#[derive(Clone, Debug, PartialEq)]
pub struct RpmConfig {
    /// Percentile of the active pixels' counts that makes the propeller threshold τ (1..=100).
    pub percentile: u32,
    /// Window length: events in `(t_k − window_us, t_k]` count.
    pub window_us: i64,
    /// Extra time before the window whose events only serve as `last_on`/`last_off` history.
    /// Must be at least the histogram range (`bins × bin_us`) for the histogram to be exact.
    pub lookback_us: i64,
    /// Number of histogram bins.
    pub bins: u32,
    /// Bin width in µs.
    pub bin_us: u32,
    /// A job with fewer histogram samples has no RPM.
    pub min_samples: u32,
    /// Blades per propeller when the drone class is unknown or not listed.
    pub blades: u32,
    /// Blades per propeller by drone class name (exact match), overriding `blades`.
    pub blades_by_class: Vec<(String, u32)>,
    /// Also estimate one RPM per rotor (propeller pixels split into `rotors` clusters).
    pub per_rotor: bool,
    /// Rotors per drone for the per-rotor split.
    pub rotors: u32,
    /// Keep each job's histogram and maps in its estimate (for plots).
    pub keep_plots: bool,
    /// How far (µs) the stream may step back in time; a job is finished only once the stream
    /// is this far past `t_k`. Events later than this behind the newest seen are counted as late.
    pub reorder_slack_us: i64,
    /// Events per job batch before it is processed (bounds memory), and jobs per batch.
    pub batch_events: usize,
    pub batch_jobs: usize,
    /// Tuning of the refined estimator.
    pub refined: RefinedParams,
}

impl Default for RpmConfig {
    fn default() -> Self {
        RpmConfig {
            percentile: 70,
            window_us: 100_000,
            lookback_us: 25_600,
            bins: 256,
            bin_us: 100,
            min_samples: 16,
            blades: 2,
            blades_by_class: Vec::new(),
            per_rotor: false,
            rotors: 4,
            keep_plots: false,
            reorder_slack_us: 2_000,
            batch_events: 1 << 20,
            batch_jobs: 512,
            refined: RefinedParams::default(),
        }
    }
}

impl RpmConfig {
    /// Histogram range in µs: intervals `0 < Δ < range` are counted.
    pub fn range_us(&self) -> i64 {
        self.bins as i64 * self.bin_us as i64
    }

    /// Blades per propeller for a drone class.
    pub fn blades_for(&self, class: Option<&str>) -> u32 {
        class
            .and_then(|c| self.blades_by_class.iter().find(|(name, _)| name == c))
            .map(|(_, b)| *b)
            .unwrap_or(self.blades)
    }

    /// Reject parameter sets that would make the definition inexact or overflow `u32` times.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Usage(m));
        if !(1..=100).contains(&self.percentile) {
            return bad(format!("percentile {} is not in 1..=100", self.percentile));
        }
        if !(1..=100).contains(&self.refined.percentile) {
            return bad(format!(
                "refined percentile {} is not in 1..=100",
                self.refined.percentile
            ));
        }
        if self.window_us <= 0 || self.bins == 0 || self.bin_us == 0 {
            return bad("window, bins and bin width must be positive".into());
        }
        if self.lookback_us < self.range_us() {
            return bad(format!(
                "look-back {} µs is shorter than the histogram range {} µs",
                self.lookback_us,
                self.range_us()
            ));
        }
        if self.window_us + self.lookback_us > u32::MAX as i64 / 2 {
            return bad("window plus look-back does not fit job-relative u32 times".into());
        }
        if self.blades == 0 || self.blades_by_class.iter().any(|(_, b)| *b == 0) {
            return bad("blades per propeller must be at least 1".into());
        }
        if self.per_rotor && self.rotors == 0 {
            return bad("rotors per drone must be at least 1".into());
        }
        if !(1..=1 << 30).contains(&self.batch_events) {
            return bad(format!("batch size {} is not in 1..=2^30 events", self.batch_events));
        }
        if self.reorder_slack_us < 0 {
            return bad("reorder slack must not be negative".into());
        }
        Ok(())
    }
}

/// The per-batch constants every stage reads (a GPU uniform).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct StageParams {
    /// Job-relative time of the window start: an event is in `W` when `t > window_start`.
    pub window_start: u32,
    /// Job-relative time of `t_k` (the last time in the job).
    pub span: u32,
    pub bins: u32,
    pub bin_us: u32,
    pub percentile: u32,
    pub min_samples: u32,
    pub _pad: [u32; 2],
}

impl StageParams {
    pub fn new(cfg: &RpmConfig) -> Self {
        StageParams {
            window_start: cfg.lookback_us as u32,
            span: (cfg.lookback_us + cfg.window_us) as u32,
            bins: cfg.bins,
            bin_us: cfg.bin_us,
            percentile: cfg.percentile,
            min_samples: cfg.min_samples,
            _pad: [0; 2],
        }
    }

    /// Histogram range in µs.
    pub fn range_us(&self) -> u32 {
        self.bins * self.bin_us
    }
}

/// Tuning of the refined estimator (defaults chosen on synthetic scenes, seeds 101–104,
/// independent of the test seeds).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefinedParams {
    /// Half-width of the band around the mode, relative.
    pub band: f64,
    /// Residual band of the trimming pass around the fitted line, relative.
    pub trim: f64,
    /// The half period wins when its band holds this share of the mode band's count.
    pub half_ratio: f64,
    /// Only intervals ending in the last `fit_window_us` before `t_k` are used (when there are
    /// at least `min_intervals` of them; else the whole window).
    pub fit_window_us: f64,
    /// Fewest intervals for an estimate (per rotor, or for the whole box).
    pub min_intervals: usize,
    /// Fit a line Δ(t) and read it at `t_k` (else: the band median).
    pub fit_line: bool,
    /// Percentile of the active pixels' counts that selects this method's propeller pixels:
    /// lower than the paper's 70, because slower rotors fire less and would drop out.
    pub percentile: u32,
}

impl Default for RefinedParams {
    fn default() -> Self {
        RefinedParams {
            band: 0.08,
            trim: 0.03,
            half_ratio: 0.5,
            fit_window_us: 25_000.0,
            min_intervals: 16,
            fit_line: true,
            percentile: 20,
        }
    }
}
