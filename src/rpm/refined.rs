//! A refined estimator (`--rpm-method refined`), beyond the paper.
//!
//! The paper's interval runs from the *last* ON of one blade's ON burst to the *first* ON of the
//! next, so it is short by the burst's spread: a pixel's events spread over the time the blade
//! edge takes to cross it, which is a large share of the period on the small rotors FRED shows
//! (≈ 5 px radius). Its 100 µs bins are coarse, and its 100 ms window lags RPM bursts. Here:
//! 1. **Burst centres.** Per propeller pixel, consecutive ON events not separated by an OFF form
//!    a burst; its centre is the midpoint of its first and last ON. An interval is the time
//!    between the centres of consecutive bursts (the OFF between them is the next blade's leading
//!    edge), kept at µs resolution with its time. The spread cancels.
//! 2. **Per rotor.** The propeller pixels are split into rotors ([`super::rotors`]); each rotor's
//!    period is estimated alone and the job's RPM is the mean of its rotors' RPMs (the quantity
//!    the truth reports); the whole box is the fallback when no rotor has enough intervals.
//! 3. **Mode, then a local line.** A rotor's mode is the peak of its 3-bin smoothed histogram,
//!    checked against the half period (a missed blade doubles Δ). Intervals within ±`BAND` of
//!    the mode are fitted by a straight line `Δ(t)` (least squares, one trimming pass at
//!    ±`TRIM`) over the last `FIT_WINDOW_US`, and the line is read at `t_k`, which removes the
//!    lag of a window average when the RPM ramps.
//! 4. **Confidence**: the share of the job's intervals within ±`BAND` of its period.
//!
//! No estimate when the paper's rule gives none (`ΣH < min_samples`), so both methods cover the
//! same jobs.

use super::config::StageParams;
use super::cpu::WalkState;
use super::jobs::JobEvent;
// Parameters live in config.rs (no import circle); re-exported here for existing paths.
pub use super::config::RefinedParams;
use super::peak::rpm_from_period_us;

/// One interval between burst centres: centre time of the later burst (job-relative µs), Δ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub t: f64,
    pub delta: f64,
    pub pixel: u32,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefinedEstimate {
    pub period_us: Option<f64>,
    pub rpm: Option<f64>,
    /// Share of the intervals within ±BAND of the period (0..=1).
    pub confidence: Option<f64>,
}

/// Burst-centre intervals of the pixels where `member(pixel)` holds, in walk order
/// (time, file order). An interval counts when its later centre lies in `W` and `0 < Δ < range`.
pub fn burst_intervals(
    events: &[JobEvent],
    params: &StageParams,
    pixels: usize,
    state: &mut BurstState,
    member: impl Fn(usize) -> bool,
    out: &mut Vec<Interval>,
) {
    out.clear();
    // Non-members are marked in the state itself, so the walk reads one array per event.
    state.px.clear();
    state.px.extend(
        (0..pixels)
            .map(|i| Burst { first: if member(i) { 0 } else { NOT_MEMBER }, ..Burst::default() }),
    );
    let range = params.range_us() as f64;
    let w0 = params.window_start as f64;
    let px = &mut state.px[..pixels];
    for &e in events {
        let i = e.index();
        let b = &mut px[i];
        if b.first == NOT_MEMBER {
            continue;
        }
        if e.is_on() {
            if b.first == 0 {
                b.first = e.t;
            }
            b.last = e.t;
        } else if b.first != 0 {
            // The OFF closes the ON burst.
            let centre = 0.5 * (b.first as f64 + b.last as f64);
            if b.prev > 0.0 && centre > w0 {
                let delta = centre - b.prev;
                if delta > 0.0 && delta < range {
                    out.push(Interval { t: centre, delta, pixel: i as u32 });
                }
            }
            b.prev = centre;
            b.first = 0;
        }
    }
}

/// `Burst::first` of a pixel outside the walk (job times never reach it: they are < 2³¹).
const NOT_MEMBER: u32 = u32::MAX;

#[derive(Clone, Copy, Debug, Default)]
pub struct Burst {
    /// First and last ON of the open burst (0: none open).
    first: u32,
    last: u32,
    /// Centre of the previous closed burst (0: none).
    prev: f64,
}

/// Per-pixel burst state, reused across jobs.
#[derive(Default)]
pub struct BurstState {
    px: Vec<Burst>,
}

/// Scratch of the refined estimator.
#[derive(Default)]
pub struct RefinedScratch {
    pub bursts: BurstState,
    pub intervals: Vec<Interval>,
    pub walk: WalkState,
}

/// The period (µs) at `t_k` of one set of intervals, or `None` with too few.
pub fn period_at_tk(
    intervals: &[Interval],
    params: &StageParams,
    rp: &RefinedParams,
) -> Option<f64> {
    let t_end = params.span as f64;
    let recent: Vec<Interval> =
        intervals.iter().copied().filter(|iv| iv.t > t_end - rp.fit_window_us).collect();
    let use_iv: &[Interval] = if recent.len() >= rp.min_intervals { &recent } else { intervals };
    if use_iv.len() < rp.min_intervals {
        return None;
    }
    let bin = params.bin_us as f64;
    let bins = params.bins as usize;
    let mut hist = vec![0u32; bins];
    for iv in use_iv {
        hist[((iv.delta / bin) as usize).min(bins - 1)] += 1;
    }
    let smooth = |b: usize| {
        let l = if b > 0 { hist[b - 1] } else { 0 };
        2 * hist[b] + l + hist.get(b + 1).copied().unwrap_or(0)
    };
    let best = (0..bins).fold(0, |best, b| if smooth(b) > smooth(best) { b } else { best });
    let in_band = |c: f64| use_iv.iter().filter(|iv| (iv.delta - c).abs() <= rp.band * c).count();
    let mut mode = median_in_band(use_iv, (best as f64 + 0.5) * bin, rp.band)?;
    if let Some(h) = median_in_band(use_iv, mode / 2.0, rp.band) {
        if in_band(h) as f64 >= rp.half_ratio * in_band(mode) as f64 {
            mode = h;
        }
    }
    mode = median_in_band(use_iv, mode, rp.band)?;
    if !rp.fit_line {
        return Some(mode);
    }
    let near: Vec<(f64, f64)> = use_iv
        .iter()
        .filter(|iv| (iv.delta - mode).abs() <= rp.band * mode)
        .map(|iv| (iv.t - t_end, iv.delta))
        .collect();
    if near.len() < rp.min_intervals {
        return Some(mode);
    }
    let (a, b) = fit_line(&near)?;
    let trimmed: Vec<(f64, f64)> =
        near.iter().copied().filter(|&(t, d)| (d - (a + b * t)).abs() <= rp.trim * mode).collect();
    let (a, _) = if trimmed.len() >= rp.min_intervals { fit_line(&trimmed)? } else { (a, b) };
    // A line read at its end is only trusted near the mode.
    Some(if (a - mode).abs() <= rp.band * mode { a } else { mode })
}

/// Least squares `d = a + b·t`; `None` when degenerate.
fn fit_line(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = pts.len() as f64;
    let (st, sd) = pts.iter().fold((0.0, 0.0), |(st, sd), &(t, d)| (st + t, sd + d));
    let (mt, md) = (st / n, sd / n);
    let (mut stt, mut std_) = (0.0, 0.0);
    for &(t, d) in pts {
        stt += (t - mt) * (t - mt);
        std_ += (t - mt) * (d - md);
    }
    if stt <= 0.0 {
        return Some((md, 0.0));
    }
    let b = std_ / stt;
    Some((md - b * mt, b))
}

/// Median of the intervals within ±`rel` of `centre`.
fn median_in_band(intervals: &[Interval], centre: f64, rel: f64) -> Option<f64> {
    let mut v: Vec<f64> = intervals
        .iter()
        .map(|iv| iv.delta)
        .filter(|d| (d - centre).abs() <= rel * centre)
        .collect();
    if v.is_empty() {
        return None;
    }
    // Selection, not a sort: the middle values are the same.
    let n = v.len();
    let (lower, &mut mid, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    Some(if n % 2 == 1 {
        mid
    } else {
        let below = lower.iter().copied().max_by(f64::total_cmp).unwrap_or(mid);
        0.5 * (below + mid)
    })
}

/// The refined estimate of one job from its propeller pixels' burst intervals and (optionally)
/// its rotor labels. `paper_samples` is the paper's ΣH, which decides coverage.
pub fn refined_estimate(
    intervals: &[Interval],
    labels: Option<&[u8]>,
    rotors: usize,
    params: &StageParams,
    rp: &RefinedParams,
    blades: u32,
    paper_samples: u32,
) -> RefinedEstimate {
    if paper_samples < params.min_samples.max(1) || intervals.is_empty() {
        return RefinedEstimate::default();
    }
    let mut rotor_rpms = Vec::new();
    if let Some(labels) = labels {
        // Each rotor's intervals, in walk order, bucketed in one pass.
        let mut by_rotor: Vec<Vec<Interval>> = vec![Vec::new(); rotors];
        for iv in intervals {
            if let Some(mine) = by_rotor.get_mut(labels[iv.pixel as usize] as usize) {
                mine.push(*iv);
            }
        }
        for mine in &by_rotor {
            if let Some(p) = period_at_tk(mine, params, rp) {
                rotor_rpms.push(rpm_from_period_us(p, blades));
            }
        }
    }
    let rpm = if rotor_rpms.is_empty() {
        period_at_tk(intervals, params, rp).map(|p| rpm_from_period_us(p, blades))
    } else {
        Some(rotor_rpms.iter().sum::<f64>() / rotor_rpms.len() as f64)
    };
    let Some(rpm) = rpm else {
        return RefinedEstimate::default();
    };
    let period = 60.0e6 / (rpm * blades as f64);
    let near = intervals.iter().filter(|iv| (iv.delta - period).abs() <= rp.band * period).count();
    RefinedEstimate {
        period_us: Some(period),
        rpm: Some(rpm),
        confidence: Some(near as f64 / intervals.len() as f64),
    }
}
