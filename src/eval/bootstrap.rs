//! Paired bootstrap over sequences of the difference between two methods.
//!
//! Windows within a sequence are strongly correlated (overlapping horizons of one flight), so
//! the resampling unit is the sequence: each resample draws sequences with replacement and
//! recomputes (a) the window-weighted mean difference `Σ(e_m − e_ref)/Σn` (the difference of
//! the primary figures) and (b) the mean of per-sequence mean differences. The interval is the
//! 2.5–97.5 % percentile interval. The generator is SplitMix64 with a fixed seed, so a run is
//! reproducible.

/// One sequence's totals for the pair: error sums of the method and of the reference, windows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paired {
    pub sum: f64,
    pub sum_ref: f64,
    pub windows: usize,
}

/// An estimate with its 2.5–97.5 % percentile interval. The bounds are `None` (table `n/a`,
/// JSON `null`) when the interval would be degenerate rather than a measured uncertainty:
/// fewer than two resampling units (one sequence resampled is always itself) or no resamples
/// (`--bootstrap 0`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Interval {
    pub estimate: f64,
    pub lo: Option<f64>,
    pub hi: Option<f64>,
}

impl Interval {
    /// From the resampled values `sorted` (ascending) over `units` resampling units.
    pub fn from_draws(estimate: f64, sorted: &[f64], units: usize) -> Interval {
        let q = |p| crate::track::rpm_norm::percentile(sorted, p);
        if units < 2 || sorted.is_empty() {
            return Interval { estimate, lo: None, hi: None };
        }
        Interval { estimate, lo: q(2.5), hi: q(97.5) }
    }

    /// `[lo, hi]` with each bound formatted by `fmt`, or `[n/a]`.
    pub fn bounds(&self, fmt: impl Fn(f64) -> String) -> String {
        match (self.lo, self.hi) {
            (Some(lo), Some(hi)) => format!("[{}, {}]", fmt(lo), fmt(hi)),
            _ => "[n/a]".into(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PairedDiff {
    pub sequences: usize,
    pub windows: usize,
    /// Difference of window-weighted means (method − reference).
    pub window_mean: Interval,
    /// Mean over sequences of the per-sequence mean difference.
    pub sequence_mean: Interval,
}

pub const DEFAULT_RESAMPLES: usize = 2000;
pub const DEFAULT_SEED: u64 = 0x5EED_2603_0199_7000;

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, fast, good enough for resampling indices.
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n` (n > 0), by Lemire's multiply-shift (bias < n/2⁶⁴).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }
}

fn stats(items: impl Iterator<Item = Paired> + Clone) -> (f64, f64) {
    let (mut d, mut n, mut seq, mut m) = (0.0, 0usize, 0.0, 0usize);
    for p in items {
        d += p.sum - p.sum_ref;
        n += p.windows;
        seq += (p.sum - p.sum_ref) / p.windows as f64;
        m += 1;
    }
    (d / n as f64, seq / m as f64)
}

/// `None` when no sequence has a window.
pub fn paired(per_seq: &[Paired], resamples: usize, seed: u64) -> Option<PairedDiff> {
    let items: Vec<Paired> = per_seq.iter().copied().filter(|p| p.windows > 0).collect();
    if items.is_empty() {
        return None;
    }
    let (w_est, s_est) = stats(items.iter().copied());
    let mut rng = SplitMix64::new(seed);
    let mut w = Vec::with_capacity(resamples);
    let mut s = Vec::with_capacity(resamples);
    let mut idx = vec![0usize; items.len()];
    for _ in 0..resamples {
        for i in idx.iter_mut() {
            *i = rng.below(items.len());
        }
        let (a, b) = stats(idx.iter().map(|&i| items[i]));
        w.push(a);
        s.push(b);
    }
    let interval = |est: f64, mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        Interval::from_draws(est, &v, items.len())
    };
    Some(PairedDiff {
        sequences: items.len(),
        windows: items.iter().map(|p| p.windows).sum(),
        window_mean: interval(w_est, w),
        sequence_mean: interval(s_est, s),
    })
}
