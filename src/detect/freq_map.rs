//! Stage 1, the full-sensor frequency map: per pixel, the blade-passage periods of a sliding
//! window of frames, with a steadiness count, from events streamed once.
//!
//! # Per-event arithmetic (the contract a GPU kernel mirrors bit for bit)
//!
//! All quantities are `u32`. An event's time is `t = (t_us as i64) as u32` (the time modulo
//! 2³²; differences are taken with wrapping subtraction). Per pixel, [`PixelState`] holds `on`
//! (start of the last ON burst), `hit` (the burst start that ended the last counted period) and
//! `prev_flags = (prev << 2) | flags` with `prev` the last counted period (0: none) and flags
//! bit 0 `HAVE_ON`, bit 1 `OFF_SINCE`. Per pixel and window slot, [`Slot`] holds
//! `counts = (periods << 16) | steady` and `sum` (Σ period, µs). With `f = prev_flags & 3`:
//!
//! - **OFF event:** if `f & HAVE_ON != 0`, set `OFF_SINCE`. Nothing else.
//! - **ON event with `f == HAVE_ON`** (an ON that continues a burst: no OFF since the burst
//!   began): nothing. Periods run from burst start to burst start, so the 1–3 events of one
//!   blade edge count once and their spread does not blur the period.
//! - **Any other ON event** (a burst start): `new_prev = 0`; if `f == HAVE_ON | OFF_SINCE`:
//!   `d = t − on` (wrapping); if `min_period ≤ d ≤ max_period` (the band): `steady = prev ≠ 0
//!   && |d − prev| · 1000 ≤ tol_permille · prev`; `periods = min(periods + 1, 65535)`,
//!   `steady_count = min(steady_count + steady, 65535)`, `sum = min(sum + d, 2³² − 1)` (in the
//!   current slot); `hit = t`; `new_prev = d`. Then `on = t`, `prev_flags = (new_prev << 2) |
//!   HAVE_ON`.
//!
//! Products stay below 2³²: `d, prev ≤ max_period < 2¹⁶` and `tol_permille ≤ 1000`.
//! An out-of-band interval (a gap, or an extra burst inside a period) resets `prev`, so the
//! pair around a break is never called steady.
//!
//! # Edge behaviour
//!
//! - Times step back a few µs in real files: a burst start earlier than `on` gives a wrapped
//!   `d ≥ 2³¹`, out of band: no period, `prev` reset.
//! - A pixel silent for a multiple of 2³² µs (71.6 min) within `max_period` could count one
//!   wrapped period; one period never makes a candidate (`min_periods ≥ 1` of them must also
//!   be steady and recent), so this is harmless.
//! - Counts saturate at 65 535 per slot (a slot of 33 ms holds at most 67 in-band periods of
//!   valid data, so only corrupt time stamps reach it); `sum` saturates at 2³² − 1.
//!
//! # Window
//!
//! The window is a ring of `window_frames` slots, one per frame block `(t_{k−1}, t_k]`. At a
//! frame boundary the oldest slot is cleared and becomes the current one; the per-pixel state
//! (`on`, `hit`, `prev`) carries over, so a period that spans a boundary counts in the block
//! where it ends. Each slot keeps one flag per tile (`tile_px` a power of two) that a recorded
//! period sets (`flag |= counted`, stored for every event: no branch); clearing a slot and a
//! frame's evaluation visit only the flagged tiles, so their cost follows the active area.
//! Memory: 12 bytes per pixel of state, 8 per pixel per slot (1280×720, 3 slots: 33 MB).
//!
//! Cells are stored tile by tile ([`FrequencyMap::index`]): a drone's events, interleaved in
//! time over its whole box, then touch a few contiguous runs of memory instead of one run per
//! image row (fewer cache lines and pages per event), and a tile clears with one fill.

use super::config::DetectConfig;
use crate::events::Geometry;

pub const HAVE_ON: u32 = 1;
pub const OFF_SINCE: u32 = 2;

/// Per-pixel walk state (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct PixelState {
    pub on: u32,
    pub hit: u32,
    pub prev_flags: u32,
}

/// Per-pixel statistics of one frame block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct Slot {
    /// `(periods << 16) | steady`.
    pub counts: u32,
    /// Σ period, µs.
    pub sum: u32,
}

impl Slot {
    pub fn periods(&self) -> u32 {
        self.counts >> 16
    }
    pub fn steady(&self) -> u32 {
        self.counts & 0xFFFF
    }
}

/// The integer parameters of the per-event step, derived from a [`DetectConfig`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepParams {
    /// `⌈10⁶ / max_hz⌉` µs.
    pub min_period: u32,
    /// `⌊10⁶ / min_hz⌋` µs (< 2¹⁶ by the configuration's bounds).
    pub max_period: u32,
    /// `round(steady_tolerance · 1000)`.
    pub tol_permille: u32,
}

impl StepParams {
    pub fn new(cfg: &DetectConfig) -> Self {
        StepParams {
            min_period: (1e6 / cfg.max_hz).ceil() as u32,
            max_period: ((1e6 / cfg.min_hz).floor() as u32).min(0xFFFF),
            tol_permille: (cfg.steady_tolerance * 1000.0).round().clamp(0.0, 1000.0) as u32,
        }
    }
}

/// The per-event step (module doc). Returns true when a period was recorded in `slot`.
///
/// Written with selects instead of branches (the polarity of interleaved pixels' events defeats
/// branch prediction); the result is exactly the module doc's rule: every case leaves the state
/// and slot as described there.
#[inline(always)]
pub fn step(st: &mut PixelState, slot: &mut Slot, t: u32, on: bool, p: &StepParams) -> bool {
    let pf = st.prev_flags;
    let f = pf & 3;
    let prev = pf >> 2;
    let d = t.wrapping_sub(st.on);
    // A burst start: an ON that does not continue a burst.
    let start = on & (f != HAVE_ON);
    let counted = start & (f == HAVE_ON | OFF_SINCE) & (d >= p.min_period) & (d <= p.max_period);
    // `d ≤ max_period < 2¹⁶` when counted; otherwise the product is not used (wrapping).
    let steady = counted
        & (prev != 0)
        & (d.abs_diff(prev).wrapping_mul(1000) <= p.tol_permille.wrapping_mul(prev));
    let c = slot.counts;
    let n = ((c >> 16) + counted as u32).min(0xFFFF);
    let sc = ((c & 0xFFFF) + steady as u32).min(0xFFFF);
    slot.counts = (n << 16) | sc;
    slot.sum = slot.sum.saturating_add(if counted { d } else { 0 });
    st.hit = if counted { t } else { st.hit };
    st.on = if start { t } else { st.on };
    st.prev_flags = if start {
        (if counted { d << 2 } else { 0 }) | HAVE_ON
    } else if on {
        pf
    } else {
        // OFF: note it once an ON was seen.
        pf | ((f & HAVE_ON) << 1)
    };
    counted
}

/// Batches of at least this many events are split into bands over the worker threads.
const PARALLEL_MIN_EVENTS: usize = 1 << 15;
/// Most bands (each reads the whole batch, so more bands than cores only add reading).
const MAX_BANDS: usize = 8;

/// What one band's worker needs: the sensor's layout and the step's parameters.
#[derive(Clone, Copy)]
struct Band {
    geometry: Geometry,
    shift: u32,
    tiles_w: u32,
    params: StepParams,
}

impl Band {
    /// Update the pixels of tile rows `[ty0, ty1)` from every event of the batch that falls
    /// there; `state`, `slots`, `marked` are those rows' cells and tiles. Returns the periods
    /// recorded.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        t: &[i64],
        x: &[u16],
        y: &[u16],
        p: &[u8],
        ty0: u32,
        ty1: u32,
        state: &mut [PixelState],
        slots: &mut [Slot],
        marked: &mut [u8],
    ) -> u64 {
        let (w, h) = (self.geometry.width, self.geometry.height);
        let (shift, tiles_w) = (self.shift, self.tiles_w);
        let mask = (1u32 << shift) - 1;
        let (y0, y1) = ((ty0 << shift).min(h), (ty1 << shift).min(h));
        // Cells before this band (the slices start there).
        let first = ((ty0 * tiles_w) << (2 * shift)) as usize;
        let n = t.len();
        let cell = |i: usize| {
            let (xi, yi) = (x[i] as u32, y[i] as u32);
            let tile = (yi >> shift) * tiles_w + (xi >> shift);
            (((tile << (2 * shift)) | ((yi & mask) << shift) | (xi & mask)) as usize)
                .wrapping_sub(first)
        };
        let mut recorded = 0u64;
        for i in 0..n {
            // Noise lands anywhere on the sensor, so its cells miss the cache: ask for the cells
            // of an event a little ahead while this one is processed.
            if i + PREFETCH_AHEAD < n {
                let ahead = cell(i + PREFETCH_AHEAD);
                // Only cells of this band (another band's worker fetches its own).
                if ahead < state.len() {
                    prefetch(state.as_ptr().wrapping_add(ahead));
                    prefetch(slots.as_ptr().wrapping_add(ahead));
                }
            }
            let (xi, yi) = (x[i] as u32, y[i] as u32);
            if xi >= w || yi < y0 || yi >= y1 {
                continue;
            }
            let tile = (yi >> shift) * tiles_w + (xi >> shift);
            let idx = cell(i);
            let counted =
                step(&mut state[idx], &mut slots[idx], t[i] as u32, p[i] != 0, &self.params);
            recorded += counted as u64;
            marked[(tile - ty0 * tiles_w) as usize] |= counted as u8;
        }
        recorded
    }
}

/// Events between a prefetch and the event that uses it (a cache miss takes about as long as
/// this many events' updates).
const PREFETCH_AHEAD: usize = 32;

/// A hint to load `p`'s cache line; no effect on results (and none off x86-64).
#[inline(always)]
fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE (the intrinsic's feature) is in every x86-64 CPU, and a prefetch never faults,
    // whatever the address (it may be past the array: the pixel ahead can be outside the
    // sensor, then it is skipped when processed; callers form it with `wrapping_add`).
    unsafe {
        core::arch::x86_64::_mm_prefetch::<{ core::arch::x86_64::_MM_HINT_T0 }>(p as *const i8);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// The window's statistics of one pixel: the slots summed (each sum saturating as in a slot:
/// periods and steady at 65 535, `sum` at 2³² − 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WindowStats {
    pub periods: u32,
    pub steady: u32,
    pub sum: u32,
}

/// Per-pixel state, the ring of window slots and the activity tiles.
pub struct FrequencyMap {
    geometry: Geometry,
    params: StepParams,
    state: Vec<PixelState>,
    /// `window` slots of `pixels` cells each, slot-major.
    slots: Vec<Slot>,
    window: usize,
    cur: usize,
    tile_px: u32,
    tile_shift: u32,
    tiles_w: u32,
    tiles_h: u32,
    /// Per slot and tile: 1 when the slot recorded a period there.
    marked: Vec<u8>,
    /// Periods recorded over the whole stream.
    pub periods_recorded: u64,
}

impl FrequencyMap {
    pub fn new(geometry: Geometry, cfg: &DetectConfig) -> Self {
        let window = cfg.window_frames.max(1) as usize;
        // A power of two (the configuration checks it), so the tile of a pixel is two shifts.
        let tile_shift = cfg.tile_px.max(1).ilog2();
        let tile_px = 1 << tile_shift;
        let tiles_w = geometry.width.div_ceil(tile_px);
        let tiles_h = geometry.height.div_ceil(tile_px);
        let tiles = tiles_w as usize * tiles_h as usize;
        // Whole tiles: the sensor's last row and column of tiles may be partly outside it.
        let pixels = tiles << (2 * tile_shift);
        FrequencyMap {
            geometry,
            params: StepParams::new(cfg),
            state: vec![PixelState::default(); pixels],
            slots: vec![Slot::default(); pixels * window],
            window,
            cur: 0,
            tile_px,
            tile_shift,
            tiles_w,
            tiles_h,
            marked: vec![0; tiles * window],
            periods_recorded: 0,
        }
    }

    pub fn geometry(&self) -> Geometry {
        self.geometry
    }

    pub fn params(&self) -> &StepParams {
        &self.params
    }

    /// Every cell's walk state, in [`FrequencyMap::index`] order (what the GPU mirror compares).
    pub fn states(&self) -> &[PixelState] {
        &self.state
    }

    /// Every window slot's cells, slot-major.
    pub fn slots(&self) -> &[Slot] {
        &self.slots
    }

    /// Per slot and tile, 1 where the slot recorded a period; slot-major.
    pub fn tile_flags(&self) -> &[u8] {
        &self.marked
    }

    /// The slot the next events go into.
    pub fn current_slot(&self) -> usize {
        self.cur
    }

    /// Feed events (columns of an [`crate::events::EventBatch`], in file order) into the
    /// current slot. Events outside the sensor are skipped (decoders already drop them).
    ///
    /// Pixels are independent, so a large batch is split into horizontal bands of tile rows
    /// (contiguous in the tile-major layout), one per two worker threads: each worker reads every
    /// event and updates those of its band, in file order. The result does not depend on the
    /// number of bands.
    pub fn accumulate(&mut self, t: &[i64], x: &[u16], y: &[u16], p: &[u8]) {
        let n = t.len().min(x.len()).min(y.len()).min(p.len());
        let (t, x, y, p) = (&t[..n], &x[..n], &y[..n], &p[..n]);
        let pixels = self.state.len();
        let tiles = self.tiles_w as usize * self.tiles_h as usize;
        let base = self.cur * pixels;
        let band = Band {
            geometry: self.geometry,
            shift: self.tile_shift,
            tiles_w: self.tiles_w,
            params: self.params,
        };
        // Half the pool: the parallel decoder feeding this map runs on the same threads, and
        // every band reads the whole batch (on 2 cores one band is fastest, measured).
        let bands = if n >= PARALLEL_MIN_EVENTS {
            (rayon::current_num_threads() / 2).clamp(1, MAX_BANDS).min(self.tiles_h as usize)
        } else {
            1
        };
        let per_tile = 1usize << (2 * self.tile_shift);
        let mut state: &mut [PixelState] = &mut self.state;
        let mut slots: &mut [Slot] = &mut self.slots[base..base + pixels];
        let mut marked: &mut [u8] = &mut self.marked[self.cur * tiles..(self.cur + 1) * tiles];
        let mut work = Vec::with_capacity(bands);
        let mut ty0 = 0u32;
        for b in 0..bands {
            let ty1 = (self.tiles_h as usize * (b + 1) / bands) as u32;
            let rows_tiles = (ty1 - ty0) as usize * self.tiles_w as usize;
            let (s, rest_s) = std::mem::take(&mut state).split_at_mut(rows_tiles * per_tile);
            let (l, rest_l) = std::mem::take(&mut slots).split_at_mut(rows_tiles * per_tile);
            let (m, rest_m) = std::mem::take(&mut marked).split_at_mut(rows_tiles);
            (state, slots, marked) = (rest_s, rest_l, rest_m);
            work.push((ty0, ty1, s, l, m));
            ty0 = ty1;
        }
        let recorded: u64 = if bands == 1 {
            work.into_iter().map(|(a, b, s, l, m)| band.run(t, x, y, p, a, b, s, l, m)).sum()
        } else {
            use rayon::prelude::*;
            work.into_par_iter().map(|(a, b, s, l, m)| band.run(t, x, y, p, a, b, s, l, m)).sum()
        };
        self.periods_recorded += recorded;
    }

    /// Tiles where any slot of the window recorded a period, ascending.
    pub fn active_tiles(&self) -> Vec<u32> {
        let tiles = self.tiles_w as usize * self.tiles_h as usize;
        let mut any = self.marked[..tiles].to_vec();
        for s in 1..self.window {
            for (a, &m) in any.iter_mut().zip(&self.marked[s * tiles..(s + 1) * tiles]) {
                *a |= m;
            }
        }
        any.iter().enumerate().filter(|(_, &a)| a != 0).map(|(i, _)| i as u32).collect()
    }

    /// The pixel rectangle `[x0, x1) × [y0, y1)` of a tile.
    pub fn tile_rect(&self, tile: u32) -> (u32, u32, u32, u32) {
        let (tx, ty) = (tile % self.tiles_w, tile / self.tiles_w);
        let x0 = tx * self.tile_px;
        let y0 = ty * self.tile_px;
        (
            x0,
            y0,
            (x0 + self.tile_px).min(self.geometry.width),
            (y0 + self.tile_px).min(self.geometry.height),
        )
    }

    /// The cell of pixel (x, y) (inside the sensor): tile by tile, row-major inside a tile.
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        let s = self.tile_shift;
        let m = (1u32 << s) - 1;
        let tile = (y >> s) * self.tiles_w + (x >> s);
        ((tile << (2 * s)) | ((y & m) << s) | (x & m)) as usize
    }

    /// The window statistics of cell `idx` ([`FrequencyMap::index`]).
    #[inline]
    pub fn window_stats(&self, idx: usize) -> WindowStats {
        let pixels = self.state.len();
        let mut w = WindowStats::default();
        for s in 0..self.window {
            let c = self.slots[s * pixels + idx];
            w.periods = (w.periods + c.periods()).min(0xFFFF);
            w.steady = (w.steady + c.steady()).min(0xFFFF);
            w.sum = w.sum.saturating_add(c.sum);
        }
        w
    }

    #[inline]
    pub fn pixel(&self, idx: usize) -> &PixelState {
        &self.state[idx]
    }

    /// Close the current frame block: the oldest slot is cleared and becomes current.
    pub fn advance(&mut self) {
        self.cur = (self.cur + 1) % self.window;
        let pixels = self.state.len();
        let tiles = self.tiles_w as usize * self.tiles_h as usize;
        let flags = self.cur * tiles..(self.cur + 1) * tiles;
        let per_tile = 1usize << (2 * self.tile_shift);
        for tile in 0..tiles {
            if self.marked[flags.start + tile] != 0 {
                let at = self.cur * pixels + tile * per_tile;
                self.slots[at..at + per_tile].fill(Slot::default());
            }
        }
        self.marked[flags].fill(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> StepParams {
        StepParams::new(&DetectConfig::default())
    }

    /// Feed (t, on) pairs to one pixel; returns the slot and state.
    fn run(events: &[(u32, bool)]) -> (Slot, PixelState) {
        let (mut st, mut sl) = (PixelState::default(), Slot::default());
        for &(t, on) in events {
            step(&mut st, &mut sl, t, on, &params());
        }
        (sl, st)
    }

    #[test]
    fn band_limits_come_from_the_frequencies() {
        let p = params();
        assert_eq!((p.min_period, p.max_period, p.tol_permille), (500, 16666, 150));
    }

    #[test]
    fn periods_run_from_burst_start_to_burst_start_across_an_off() {
        // Bursts of ON at 1000 (+30, +60), OFF between, next burst at 3000, 5000, 7100.
        let ev = [
            (1000, true),
            (1030, true),
            (1060, true),
            (2000, false),
            (2010, false),
            (3000, true),
            (3050, true),
            (4000, false),
            (5000, true),
            (6000, false),
            (7100, true),
        ];
        let (sl, st) = run(&ev);
        // Periods 2000, 2000, 2100: three counted; the 2nd is steady (0 %), the 3rd too (5 %).
        assert_eq!((sl.periods(), sl.steady(), sl.sum), (3, 2, 6100));
        assert_eq!(
            (st.on, st.hit, st.prev_flags >> 2, st.prev_flags & 3),
            (7100, 7100, 2100, HAVE_ON)
        );
    }

    #[test]
    fn out_of_band_intervals_reset_the_steady_reference() {
        // 2000, then a 20 ms gap (out of band: > 16 666), then 2000 again: the last one has no
        // reference and is not steady; an ON burst without an OFF between never counts.
        let ev = [
            (0, true),
            (500, false),
            (2000, true),
            (2500, false),
            (22000, true),
            (22500, false),
            (24000, true),
            (24100, true),
        ];
        let (sl, st) = run(&ev);
        assert_eq!((sl.periods(), sl.steady(), sl.sum), (2, 0, 4000));
        assert_eq!(st.hit, 24000);
        // Too fast for the band (< 500 µs), and a step back in time (wraps to ≥ 2³¹).
        let (sl, _) =
            run(&[(1000, true), (1100, false), (1300, true), (1400, false), (1200, true)]);
        assert_eq!(sl.periods(), 0);
    }

    #[test]
    fn steadiness_uses_the_tolerance_of_the_earlier_period() {
        // 2000 then 2300 (15 %: steady), then 2700 (17.4 % of 2300: not steady).
        let ev = [
            (0, true),
            (1, false),
            (2000, true),
            (2001, false),
            (4300, true),
            (4301, false),
            (7000, true),
        ];
        let (sl, _) = run(&ev);
        assert_eq!((sl.periods(), sl.steady()), (3, 1));
    }

    #[test]
    fn time_wraps_modulo_2_pow_32() {
        let t0 = u32::MAX - 999;
        let ev = [(t0, true), (t0.wrapping_add(100), false), (t0.wrapping_add(2000), true)];
        let (sl, _) = run(&ev);
        assert_eq!((sl.periods(), sl.sum), (1, 2000));
    }

    #[test]
    fn bands_over_threads_give_the_state_of_one_sequential_pass() {
        // A batch large enough to be split into bands, events spread over the whole sensor
        // (a 9×7 sensor of 4-px tiles has partial tiles at its edges).
        let g = Geometry { width: 9 * 4 + 3, height: 7 * 4 + 1 };
        let cfg = DetectConfig { tile_px: 4, ..DetectConfig::default() };
        let n = 3 * PARALLEL_MIN_EVENTS;
        let mut r = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            r ^= r << 13;
            r ^= r >> 7;
            r ^= r << 17;
            r
        };
        let (mut t, mut x, mut y, mut p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut now = 0i64;
        for _ in 0..n {
            now += (next() % 4) as i64;
            t.push(now);
            // A few events outside the sensor too (skipped).
            x.push((next() % (g.width as u64 + 2)) as u16);
            y.push((next() % (g.height as u64 + 2)) as u16);
            p.push((next() % 2) as u8);
        }
        // Six threads: three bands.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(6).build().unwrap();
        let mut banded = FrequencyMap::new(g, &cfg);
        pool.install(|| banded.accumulate(&t, &x, &y, &p));
        let mut single = FrequencyMap::new(g, &cfg);
        for c in (0..n).step_by(1000) {
            let e = (c + 1000).min(n);
            single.accumulate(&t[c..e], &x[c..e], &y[c..e], &p[c..e]);
        }
        assert!(single.periods_recorded > 1000);
        assert_eq!(banded.periods_recorded, single.periods_recorded);
        assert!(
            banded.state == single.state
                && banded.slots == single.slots
                && banded.marked == single.marked
        );
    }

    #[test]
    fn the_window_slides_by_frames_and_clears_only_old_slots() {
        let g = Geometry { width: 40, height: 20 };
        let cfg = DetectConfig { window_frames: 2, ..DetectConfig::default() };
        let mut m = FrequencyMap::new(g, &cfg);
        let feed = |m: &mut FrequencyMap, ts: &[i64], ps: &[u8]| {
            let n = ts.len();
            m.accumulate(ts, &vec![33; n], &vec![17; n], ps);
        };
        let idx = m.index(33, 17);
        feed(&mut m, &[0, 10, 2000, 2010, 4000], &[1, 0, 1, 0, 1]);
        assert_eq!(m.window_stats(idx), WindowStats { periods: 2, steady: 1, sum: 4000 });
        assert_eq!(m.active_tiles(), vec![2 * 5 + 4]);
        m.advance();
        feed(&mut m, &[4010, 6000], &[0, 1]);
        assert_eq!(m.window_stats(idx), WindowStats { periods: 3, steady: 2, sum: 6000 });
        m.advance();
        // The first block's slot is cleared; the second's remains.
        assert_eq!(m.window_stats(idx), WindowStats { periods: 1, steady: 1, sum: 2000 });
        m.advance();
        assert_eq!(m.window_stats(idx), WindowStats::default());
        assert!(m.active_tiles().is_empty());
        assert_eq!(m.periods_recorded, 3);
    }
}
