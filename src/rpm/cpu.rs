//! The per-job stages on the CPU: the reference (oracle) that GPU kernels of the same names
//! mirror. Each stage is a loop over one job's events in the layout of [`super::jobs`]; the
//! integer outputs (`F`, `τ`, `H`) are exactly docs/method.md §2.

use super::jobs::{JobEvent, StageParams};

/// Step 1: `map[p]` = events (both polarities) at local pixel `p` with `t ∈ W`.
/// `map` must have the job's `width × height` cells; it is overwritten.
pub fn freq_map(events: &[JobEvent], params: &StageParams, map: &mut [u32]) {
    map.fill(0);
    for e in events {
        if e.t > params.window_start {
            map[e.index()] += 1;
        }
    }
}

/// Step 2 result.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Threshold {
    /// `|A|`: pixels with at least one event in the window.
    pub active: u32,
    /// `τ = v[⌈pct · |A| / 100⌉]` (1-based nearest rank over the ascending counts); 0 when `A` is empty.
    pub tau: u32,
    /// `|P|`: active pixels with `F ≥ τ`.
    pub propeller: u32,
}

impl Threshold {
    /// Whether a pixel with count `f` is a propeller pixel.
    #[inline]
    pub fn is_propeller(&self, f: u32) -> bool {
        f > 0 && f >= self.tau
    }
}

/// Step 2: nearest-rank percentile over the active pixels' counts. The rank is computed in
/// integers, `⌈pct·|A|/100⌉`, so it has no floating-point edge cases. `scratch` is reused.
pub fn threshold(map: &[u32], percentile: u32, scratch: &mut Vec<u32>) -> Threshold {
    scratch.clear();
    scratch.extend(map.iter().copied().filter(|&f| f > 0));
    let active = scratch.len() as u32;
    if active == 0 {
        return Threshold::default();
    }
    let rank = (percentile as u64 * active as u64).div_ceil(100).max(1) as usize;
    let (_, tau, _) = scratch.select_nth_unstable(rank - 1);
    let tau = *tau;
    let propeller = map.iter().filter(|&&f| f > 0 && f >= tau).count() as u32;
    Threshold { active, tau, propeller }
}

/// Per-pixel state of the period walk; reused across jobs.
#[derive(Default)]
pub struct WalkState {
    /// Per pixel: job-relative time of the last ON and the last OFF event, 0 for none (job
    /// times are ≥ 1). Interleaved so one cache line serves both.
    last: Vec<[u32; 2]>,
    /// The packed per-pixel state and the propeller pixels' events (for [`period_hist`]).
    packed: Vec<u32>,
    members: Vec<JobEvent>,
}

/// Step 3's walk, shared by every histogram: over the pixels where `member(pixel)` is true,
/// in (time, file order), call `f(pixel, t_on, Δ)` for every ON event at `t_on ∈ W` whose
/// `last_on` and `last_off` exist with `last_off > last_on` and `0 < Δ = t_on − last_on < range`.
pub fn for_each_period(
    events: &[JobEvent],
    params: &StageParams,
    pixels: usize,
    state: &mut WalkState,
    member: impl Fn(usize) -> bool,
    mut f: impl FnMut(usize, u32, u32),
) {
    // Non-members are marked in the state itself (`last_on = NOT_MEMBER`), so the walk reads
    // one array per event.
    state.last.clear();
    state.last.extend((0..pixels).map(|i| if member(i) { [0, 0] } else { [NOT_MEMBER, 0] }));
    let range = params.range_us();
    let last = &mut state.last[..pixels];
    for &e in events {
        let i = e.index();
        let s = &mut last[i];
        if s[0] == NOT_MEMBER {
            continue;
        }
        if !e.is_on() {
            s[1] = e.t;
            continue;
        }
        let [on, off] = *s;
        if on != 0 && off > on && e.t > params.window_start {
            let delta = e.t - on;
            if delta > 0 && delta < range {
                f(i, e.t, delta);
            }
        }
        s[0] = e.t;
    }
}

/// `last_on` of a pixel outside the walk (job times never reach it: they are < 2³¹).
const NOT_MEMBER: u32 = u32::MAX;

/// `⌊d / b⌋` by a multiply: with `m = ⌈2³²/b⌉`, exact for every `d < 2³² / b`.
#[derive(Clone, Copy, Debug)]
pub struct BinDivider {
    b: u32,
    m: u64,
    exact_below: u64,
}

impl BinDivider {
    pub fn new(b: u32) -> Self {
        let b = b.max(1);
        BinDivider { b, m: (1u64 << 32).div_ceil(b as u64), exact_below: (1u64 << 32) / b as u64 }
    }

    #[inline]
    pub fn div(&self, d: u32) -> u32 {
        if (d as u64) < self.exact_below {
            ((d as u64 * self.m) >> 32) as u32
        } else {
            d / self.b
        }
    }
}

/// Step 3: the ON-to-ON-across-OFF period histogram over the propeller pixels.
/// `hist` must have `params.bins` cells; it is overwritten. `events` are in job order (sorted
/// by time, as [`super::jobs::JobBuilder`] lays them out).
///
/// Same walk as [`for_each_period`], in two passes. Each pixel's walk is independent of the
/// others', so the events of non-propeller pixels are dropped first (one pass, no branch: every
/// event is written and the cursor advances for a member), and the walk then runs over the
/// members alone (about half of a job's events) with no membership test. The walk updates each
/// pixel's state by selects (polarities of interleaved pixels defeat branch prediction); only
/// the counted intervals (≈ 1 in 10 events) take a branch.
///
/// The state is one `u32` per pixel, `(last_on << 1) | off_since`, half the size of
/// `[last_on, last_off]` so that a large box's state stays in L1: because times do not
/// decrease, `last_off > last_on` holds exactly when an OFF later than `last_on` came after it.
pub fn period_hist(
    events: &[JobEvent],
    params: &StageParams,
    map: &[u32],
    thr: &Threshold,
    state: &mut WalkState,
    hist: &mut [u32],
) {
    let bins = params.bins as usize;
    hist[..bins].fill(0);
    if bins == 0 {
        return;
    }
    let n = events.len();
    // The buffer only grows: slots past the members hold stale events that are never read.
    if state.members.len() < n {
        state.members.resize(n, JobEvent::default());
    }
    let out = &mut state.members[..n];
    let mut fill = 0;
    for &e in events {
        out[fill] = e;
        fill += thr.is_propeller(map[e.index()]) as usize;
    }
    let members = &state.members[..fill];
    state.packed.clear();
    state.packed.resize(map.len(), 0);
    let last = &mut state.packed[..];
    let bin = BinDivider::new(params.bin_us);
    let range = params.range_us();
    let w0 = params.window_start;
    for &e in members {
        let i = e.index();
        let s = last[i];
        let (on, off_since) = (s >> 1, s & 1 == 1);
        let is_on = e.is_on();
        let delta = e.t.wrapping_sub(on);
        let counted = is_on
            & (on != 0)
            & off_since
            & (e.t > w0)
            & (delta.wrapping_sub(1) < range.wrapping_sub(1));
        if counted {
            // delta < range = bins · bin_us, so the bin is < bins.
            hist[(bin.div(delta) as usize).min(bins - 1)] += 1;
        }
        // ON: last_on = t, no OFF since; OFF: note it when later than last_on.
        last[i] = if is_on { e.t << 1 } else { s | (e.t > on) as u32 };
    }
}

/// The ordering step (mirror of `shaders/pixel_sort.wgsl`): a stable counting sort of one
/// job's events by cell. `start[p]..end[p]` index `sorted` for cell `p`; a sorted entry is
/// `[t, (index in job << 1) | polarity]`, so each cell's events keep (time, file order).
/// The CPU stages walk the job in time order directly and do not need it; the GPU does, and
/// this mirror is what its output is tested against.
pub fn pixel_sort(
    events: &[JobEvent],
    pixels: usize,
    start: &mut Vec<u32>,
    end: &mut Vec<u32>,
    sorted: &mut Vec<[u32; 2]>,
) {
    start.clear();
    start.resize(pixels, 0);
    for e in events {
        start[e.index()] += 1;
    }
    let mut sum = 0u32;
    for s in start.iter_mut() {
        (*s, sum) = (sum, sum + *s);
    }
    end.clear();
    end.extend_from_slice(start);
    sorted.clear();
    sorted.resize(events.len(), [0, 0]);
    for (i, e) in events.iter().enumerate() {
        let cursor = &mut end[e.index()];
        sorted[*cursor as usize] = [e.t, ((i as u32) << 1) | (e.pixel & 1)];
        *cursor += 1;
    }
}

/// Per-rotor histograms (mirror of `shaders/period_hist.wgsl`'s `rotor_hist`): the walk of
/// [`for_each_period`] over the cells with a rotor label, one histogram of `params.bins` cells
/// per rotor, rotor `r` at `hists[r·bins..]`. `hists` is overwritten (`n_rotors · bins` cells).
pub fn rotor_hist(
    events: &[JobEvent],
    params: &StageParams,
    labels: &[u8],
    n_rotors: usize,
    state: &mut WalkState,
    hists: &mut Vec<u32>,
) {
    let bins = params.bins as usize;
    hists.clear();
    hists.resize(n_rotors * bins, 0);
    for_each_period(
        events,
        params,
        labels.len(),
        state,
        |i| labels[i] != super::rotors::NONE,
        |i, _, delta| {
            hists[labels[i] as usize * bins + (delta / params.bin_us) as usize] += 1;
        },
    );
}
