//! Jobs and job batches: one job per (track, annotated frame k), with its box and time span,
//! built by streaming the events once in time order (docs/method.md §2).
//!
//! A [`JobBatch`] is laid out for upload as-is to a GPU: a job table of [`JobDesc`] rows and one
//! array of [`JobEvent`]s, each job owning the slice `event_offset..+event_count`, all plain
//! `u32` fields (`#[repr(C)]`, `bytemuck::Pod`). Slices are disjoint and in job order; the slots
//! between them (a job's candidates that failed its box or span test) belong to no job and
//! hold stale values, so a stage reads a job's events through its slice only. Times inside a job are µs after the
//! job's look-back start, so they fit `u32`; pixels are indices into the job's box.
//!
//! Building: per track, the events inside the union box of its live jobs are kept once, in file
//! order; a finishing job takes its own (box and span test) from that buffer, and the prefix no
//! live job needs is dropped.
//!
//! Ordering: a job's events are stably sorted by time, so within a job events run in
//! (time, file order). An event that arrives out of order (real EVT3 streams step back a few
//! µs) still lands in every live job whose box and span contain it, and takes its place by time.
//! A job is finished once the stream's newest time is more than `reorder_slack_us` past `t_k`;
//! an event arriving later than that cannot reach the finished job and is counted in
//! [`BuildStats::late_events`] (events more than the slack behind the newest time).

use super::compact;
use super::config::RpmConfig;
// Parameters live in config.rs (no import circle); re-exported here for existing paths.
pub use super::config::StageParams;
use crate::events::{EventBatch, Geometry};
use crate::fred::annotations::{frame_time_us, Annotations, BBox};
use bytemuck::{Pod, Zeroable};

/// One row of the job table.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct JobDesc {
    /// Box origin on the sensor (pixels).
    pub x0: u32,
    pub y0: u32,
    /// Box size after rounding outward and clipping; 0 when the box is empty.
    pub width: u32,
    pub height: u32,
    /// This job's events are `events[event_offset .. event_offset + event_count]`.
    pub event_offset: u32,
    pub event_count: u32,
    /// This job's maps (width × height cells) start here in a batch-wide map buffer.
    pub map_offset: u32,
    pub _pad: u32,
}

impl JobDesc {
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// One event inside a job.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct JobEvent {
    /// µs after the job's look-back start `t_k − window − look-back` (so ≥ 1).
    pub t: u32,
    /// `(local pixel index << 1) | polarity`, local index `(y − y0) · width + (x − x0)`, ON = 1.
    pub pixel: u32,
}

impl JobEvent {
    #[inline]
    pub fn index(self) -> usize {
        (self.pixel >> 1) as usize
    }
    #[inline]
    pub fn is_on(self) -> bool {
        self.pixel & 1 == 1
    }
}

/// What a job is, besides its GPU row.
#[derive(Clone, Debug, PartialEq)]
pub struct JobMeta {
    pub track_id: u32,
    pub k: i64,
    /// Frame time `33333·k` µs.
    pub t_k: i64,
    /// Blades per propeller for this track's class.
    pub blades: u32,
    /// The box as annotated.
    pub bbox: BBox,
}

/// A planned job: where and when it collects events.
#[derive(Clone, Debug, PartialEq)]
pub struct JobSpec {
    pub meta: JobMeta,
    /// Pixel box `[x0, x1) × [y0, y1)`, rounded outward and clipped (may be empty).
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// Round a box outward to whole pixels and clip it to the sensor: `[⌊x1⌋, ⌈x2⌉) × [⌊y1⌋, ⌈y2⌉)`
/// intersected with `[0, width) × [0, height)`. Returns `(x0, y0, x1, y1)`, end-exclusive;
/// `x0 == x1` or `y0 == y1` means empty.
pub fn pixel_box(b: &BBox, g: Geometry) -> (u32, u32, u32, u32) {
    let clip = |v: f64, hi: u32| v.clamp(0.0, hi as f64) as u32;
    let x0 = clip(b.x1.floor(), g.width);
    let y0 = clip(b.y1.floor(), g.height);
    let x1 = clip(b.x2.ceil(), g.width).max(x0);
    let y1 = clip(b.y2.ceil(), g.height).max(y0);
    (x0, y0, x1, y1)
}

/// One job per (track, annotated frame), ordered by (t_k, track id).
pub fn plan_jobs(annotations: &Annotations, g: Geometry, cfg: &RpmConfig) -> Vec<JobSpec> {
    let mut jobs = Vec::with_capacity(annotations.frame_count());
    for track in &annotations.tracks {
        let blades = cfg.blades_for(track.class.as_deref());
        for f in &track.frames {
            let (x0, y0, x1, y1) = pixel_box(&f.bbox, g);
            jobs.push(JobSpec {
                meta: JobMeta {
                    track_id: track.id,
                    k: f.k,
                    t_k: frame_time_us(f.k),
                    blades,
                    bbox: f.bbox,
                },
                x0,
                y0,
                x1,
                y1,
            });
        }
    }
    jobs.sort_by_key(|j| (j.meta.t_k, j.meta.track_id));
    jobs
}

/// A batch of finished jobs, ready for the per-job stages.
#[derive(Clone, Debug, Default)]
pub struct JobBatch {
    pub params: StageParams,
    pub jobs: Vec<JobDesc>,
    pub meta: Vec<JobMeta>,
    pub events: Vec<JobEvent>,
    /// Cells of the batch-wide map buffer (Σ width·height).
    pub map_len: usize,
}

impl JobBatch {
    pub fn len(&self) -> usize {
        self.jobs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.jobs.is_empty()
    }
    pub fn job_events(&self, i: usize) -> &[JobEvent] {
        let j = &self.jobs[i];
        &self.events[j.event_offset as usize..(j.event_offset + j.event_count) as usize]
    }
}

/// Counters of a job build.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BuildStats {
    /// Events read from the source.
    pub events_seen: u64,
    /// Event copies made into jobs (an event in three jobs counts three times).
    pub events_assigned: u64,
    /// Events that arrived more than the reorder slack behind the newest time seen.
    pub late_events: u64,
    /// Jobs built.
    pub jobs: u64,
    /// Most jobs collecting events at once.
    pub max_live_jobs: usize,
    /// Most events kept by the track buffers at once (all tracks): `K` of the README's bound.
    pub max_track_kept: usize,
    /// Most event slots allocated by the track buffers at once (whole chunks, all tracks): the
    /// builder's memory besides the batches is [`TRACK_SLOT_BYTES`] per slot, and slots stay
    /// within `9/8 × max_track_kept + 2 × CHUNK_SLOTS × max_live_tracks` (each track: its kept
    /// events in chunks of CHUNK + KEEP_STEP slots and a partly filled last chunk; the emptied
    /// chunks waiting for reuse are counted too, and never take the total past the most chunks
    /// in use at once).
    pub max_track_slots: usize,
    /// Most tracks holding track-buffer memory at once (with live jobs or kept events).
    pub max_live_tracks: usize,
    /// Most event slots allocated by one job batch (its `events` capacity).
    pub max_batch_slots: usize,
    /// Most candidate events one job tested (its track's kept events over its span, ≥ the
    /// events it took): `J` of the README's bound.
    pub max_job_candidates: usize,
    /// Jobs whose box has more than [`MAX_JOB_PIXELS`] pixels, built as empty (see
    /// [`check_plan`], which rejects such plans up front).
    pub oversized_jobs: u64,
}

/// A track-buffer chunk: the time words (`t << 1 | on`, [`compact::kept_time`]) and pixel words
/// (`x | y << 16`) of [`CHUNK_SLOTS`] kept events, 12 bytes per event (the track buffers are the
/// builder's largest memory), in two arrays so that the packing loops move whole vectors. A
/// kept time is clamped to ±2⁶¹ µs; every job span lies far inside that (annotation times are at
/// most 10¹² µs), so a clamped time is outside every span exactly as the true one was.
struct Chunk {
    t_on: Box<[i64]>,
    xy: Box<[u32]>,
}

impl Chunk {
    fn new() -> Chunk {
        Chunk { t_on: vec![0; CHUNK_SLOTS].into_boxed_slice(), xy: vec![0; CHUNK_SLOTS].into_boxed_slice() }
    }
}

/// Emptied track-buffer chunks, shared by a builder's tracks: a chunk is allocated only when
/// the pool is empty, so chunks in use and in the pool together never exceed the most that were
/// in use at once (the README's bound on the builder's memory holds with the pool counted).
#[derive(Clone, Default)]
struct ChunkPool(std::sync::Arc<std::sync::Mutex<Vec<Chunk>>>);

impl ChunkPool {
    fn chunks(&self) -> std::sync::MutexGuard<'_, Vec<Chunk>> {
        // A panic elsewhere cannot leave the list itself broken: take it as it is.
        self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
    fn take(&self) -> Chunk {
        let reused = self.chunks().pop();
        reused.unwrap_or_else(Chunk::new)
    }
    fn give(&self, c: Chunk) {
        self.chunks().push(c);
    }
    /// Slots waiting in the pool.
    fn slots(&self) -> usize {
        self.chunks().len() * CHUNK_SLOTS
    }
}

/// Events inside the union box of one track's live jobs, in file order. Jobs of the track take
/// their events from it when they finish, so each event is stored once per track however many
/// of the track's (overlapping) windows contain it.
///
/// Storage is a queue of fixed-size chunks of [`CHUNK`] kept events (each with
/// [`KEEP_STEP`] slots of candidate room behind it): kept events are never reallocated, and
/// only the < [`KEEP_STEP`] candidates that run past a filling chunk are copied (into the next);
/// the prefix no job needs goes a whole chunk at a time, so a track holds its live events plus
/// at most two partly used chunks, whatever the stream. Emptied chunks go to a [`ChunkPool`]
/// shared by the builder's tracks for reuse, rather than being freed and allocated (and zeroed)
/// again.
struct TrackBuf {
    /// Union box of this track's live jobs as (x0, y0, width, height); width 0 when none.
    rect: (u32, u32, u32, u32),
    /// Chunk `c` holds stream positions `base + c·CHUNK ..`; the last one is being filled.
    chunks: std::collections::VecDeque<Chunk>,
    /// Where emptied chunks go and new ones come from (a track drops and starts several
    /// chunks every frame).
    pool: ChunkPool,
    /// Events kept: positions `base .. base + fill`.
    fill: usize,
    /// Stream position of the first slot of `chunks[0]` (positions count kept events).
    base: usize,
}

/// Kept events per track-buffer chunk.
pub const CHUNK: usize = 1 << 13;

/// Slots of one chunk: [`CHUNK`] events and the candidate room behind them.
pub const CHUNK_SLOTS: usize = CHUNK + KEEP_STEP;

impl TrackBuf {
    fn new(pool: ChunkPool) -> TrackBuf {
        TrackBuf { rect: (0, 0, 0, 0), chunks: Default::default(), pool, fill: 0, base: 0 }
    }

    /// Slots allocated (the pool's are counted by the builder).
    fn slots(&self) -> usize {
        self.chunks.len() * CHUNK_SLOTS
    }

    /// Keep the events inside `rect` (events in file order), [`KEEP_STEP`] candidates at a
    /// time, so the room for candidates stays `KEEP_STEP` slots whatever the source's batch size.
    fn keep_inside(&mut self, t: &[i64], x: &[u16], y: &[u16], p: &[u8]) {
        for a in (0..t.len()).step_by(KEEP_STEP) {
            let b = (a + KEEP_STEP).min(t.len());
            self.keep_step(&t[a..b], &x[a..b], &y[a..b], &p[a..b]);
        }
    }

    /// [`Self::keep_inside`] in `parts` contiguous parts on all threads, for a track with more
    /// threads than the other live tracks can use: the parts first count their events inside
    /// `rect`, which fixes where each part's events go in the buffer, then write them there in
    /// parallel. The kept events, their order and the chunks are exactly `keep_inside`'s.
    fn keep_inside_par(&mut self, t: &[i64], x: &[u16], y: &[u16], p: &[u8], parts: usize) {
        use rayon::prelude::*;
        let n = t.len();
        let step = n.div_ceil(parts.max(1)).max(1);
        let rect = self.rect;
        let inside = move |xi: u16, yi: u16| compact::in_rect(rect, xi, yi);
        let starts: Vec<usize> = (0..n).step_by(step).collect();
        let counts: Vec<usize> = starts
            .par_iter()
            .map(|&a| {
                let b = (a + step).min(n);
                x[a..b].iter().zip(&y[a..b]).map(|(&xi, &yi)| inside(xi, yi) as usize).sum()
            })
            .collect();
        // Part k's events go to positions bounds[k] .. bounds[k + 1] (relative to `base`).
        let mut bounds = Vec::with_capacity(counts.len() + 1);
        bounds.push(self.fill);
        for c in &counts {
            bounds.push(bounds[bounds.len() - 1] + c);
        }
        let end = bounds[bounds.len() - 1];
        // As the sequential keep leaves them: position `end` lies in the last chunk.
        while self.chunks.len() <= end / CHUNK {
            let c = self.pool.take();
            self.chunks.push_back(c);
        }
        // Each part's positions as slices of the chunks, in order.
        let mut regions: Vec<Vec<(&mut [i64], &mut [u32])>> = counts.iter().map(|_| Vec::new()).collect();
        let mut k = 0;
        for (c, chunk) in self.chunks.iter_mut().enumerate() {
            let (lo, hi) = (c * CHUNK, (c + 1) * CHUNK);
            if hi <= bounds[0] {
                continue;
            }
            let mut at = lo.max(bounds[0]);
            let mut rest = (&mut chunk.t_on[at - lo..CHUNK], &mut chunk.xy[at - lo..CHUNK]);
            while at < hi && k < regions.len() {
                let len = bounds[k + 1].min(hi) - at;
                let (mine_t, tail_t) = rest.0.split_at_mut(len);
                let (mine_xy, tail_xy) = rest.1.split_at_mut(len);
                at += len;
                if len > 0 {
                    regions[k].push((mine_t, mine_xy));
                }
                rest = (tail_t, tail_xy);
                if at == bounds[k + 1] {
                    k += 1;
                }
            }
        }
        regions.into_par_iter().zip(starts).for_each(|(regions, a)| {
            let mut regions = regions.into_iter();
            let Some(mut out) = regions.next() else { return };
            let mut fill = 0;
            // Branch-free as keep_step, but a part never writes past its own positions (the
            // next part's lie there): once its region is full, its remaining events are outside.
            for j in a..(a + step).min(n) {
                if fill == out.0.len() {
                    match regions.next() {
                        Some(r) => (out, fill) = (r, 0),
                        None => break,
                    }
                }
                out.0[fill] = compact::kept_time(t[j], p[j] != 0);
                out.1[fill] = compact::kept_xy(x[j], y[j]);
                fill += inside(x[j], y[j]) as usize;
            }
        });
        self.fill = end;
    }

    fn keep_step(&mut self, t: &[i64], x: &[u16], y: &[u16], p: &[u8]) {
        let n = t.len();
        let rect = self.rect;
        // The tail chunk always has room below CHUNK: the candidates fit in its slots.
        let (tail, at) = self.tail();
        let fill = compact::keep(rect, t, x, y, p, &mut tail.t_on[at..at + n], &mut tail.xy[at..at + n]);
        self.fill += fill;
        let end = at + fill;
        if end >= CHUNK {
            // The chunk is full: what ran past it starts the next one.
            let mut next = self.pool.take();
            let (full, _) = self.tail();
            next.t_on[..end - CHUNK].copy_from_slice(&full.t_on[CHUNK..end]);
            next.xy[..end - CHUNK].copy_from_slice(&full.xy[CHUNK..end]);
            self.chunks.push_back(next);
        }
    }

    /// The chunk being filled (started when there is none) and the slot of the next event in
    /// it: position `fill` lies in chunk `fill / CHUNK`, always the last one.
    #[inline]
    fn tail(&mut self) -> (&mut Chunk, usize) {
        if self.chunks.is_empty() {
            let c = self.pool.take();
            self.chunks.push_back(c);
        }
        let last = self.chunks.len() - 1;
        (&mut self.chunks[last], self.fill - last * CHUNK)
    }

    /// Keep one event, as its time and pixel words (the caller tested the box).
    #[inline]
    fn keep_one(&mut self, t_on: i64, xy: u32) {
        let (tail, at) = self.tail();
        tail.t_on[at] = t_on;
        tail.xy[at] = xy;
        self.fill += 1;
        if at + 1 == CHUNK {
            let c = self.pool.take();
            self.chunks.push_back(c);
        }
    }

    /// The kept events at positions `from..to` (relative to `base`), chunk by chunk.
    fn pieces(&self, from: usize, to: usize) -> impl Iterator<Item = (&[i64], &[u32])> + '_ {
        let (first, last) = (from / CHUNK, to.div_ceil(CHUNK));
        (first..last.min(self.chunks.len())).map(move |c| {
            let lo = from.max(c * CHUNK) - c * CHUNK;
            let hi = to.min((c + 1) * CHUNK) - c * CHUNK;
            (&self.chunks[c].t_on[lo..hi], &self.chunks[c].xy[lo..hi])
        })
    }

    /// The time word kept at position `pos` (relative to `base`, below `fill`).
    fn time_word(&self, pos: usize) -> i64 {
        self.chunks[pos / CHUNK].t_on[pos % CHUNK]
    }

    /// Forget kept events before stream position `oldest`: whole chunks go to the pool, nothing
    /// is copied.
    fn drop_before(&mut self, oldest: usize) {
        while self.chunks.len() > 1 && self.base + CHUNK <= oldest {
            let Some(c) = self.chunks.pop_front() else { break };
            self.pool.give(c);
            self.base += CHUNK;
            self.fill -= CHUNK;
        }
        if self.rect.2 == 0 && oldest >= self.base + self.fill {
            // No live job and nothing needed: the track gives all its chunks to the pool and
            // holds none until it is back.
            for c in self.chunks.drain(..) {
                self.pool.give(c);
            }
            self.base += self.fill;
            self.fill = 0;
        }
    }
}

/// Keep a segment's events (file order) in each of `tracks` whose box contains them, through
/// a row index of the boxes: each event is tested against the boxes covering its row only, so
/// the cost grows with the events and the boxes' rows, not with events × tracks.
fn keep_by_rows(tracks: &mut [&mut TrackBuf], t: &[i64], x: &[u16], y: &[u16], p: &[u8]) {
    let y_lo = tracks.iter().map(|tb| tb.rect.1).min().unwrap_or(0);
    let y_hi = tracks.iter().map(|tb| tb.rect.1 + tb.rect.3).max().unwrap_or(0);
    let rows = (y_hi - y_lo) as usize;
    // Compressed rows: `index[start[r] .. start[r + 1]]` are the tracks covering row y_lo + r.
    let mut start = vec![0u32; rows + 1];
    for tb in tracks.iter() {
        let r0 = (tb.rect.1 - y_lo) as usize;
        for c in &mut start[r0 + 1..r0 + 1 + tb.rect.3 as usize] {
            *c += 1;
        }
    }
    for r in 0..rows {
        start[r + 1] += start[r];
    }
    let mut cursor = start.clone();
    let mut index = vec![0u32; start[rows] as usize];
    for (k, tb) in tracks.iter().enumerate() {
        let r0 = (tb.rect.1 - y_lo) as usize;
        for c in &mut cursor[r0..r0 + tb.rect.3 as usize] {
            index[*c as usize] = k as u32;
            *c += 1;
        }
    }
    for j in 0..t.len() {
        let r = (y[j] as u32).wrapping_sub(y_lo) as usize;
        if r >= rows {
            continue;
        }
        for &k in &index[start[r] as usize..start[r + 1] as usize] {
            let tb = &mut *tracks[k as usize];
            if (x[j] as u32).wrapping_sub(tb.rect.0) < tb.rect.2 {
                tb.keep_one(compact::kept_time(t[j], p[j] != 0), compact::kept_xy(x[j], y[j]));
            }
        }
    }
}

/// Events per block of [`scan_segment`]'s fast path.
const SCAN_BLOCK: usize = 64;

/// How many of `t` (file order) come before the first at or past `next_change`, the newest
/// time after them (from `max_t`, the newest before), and how many of them are late (more than
/// `slack` behind the newest time before them). With `slack ≥ 0`, a block of [`SCAN_BLOCK`]
/// events in time order whose first is not late and whose last is before `next_change` has no
/// late event and ends at its last time, so it is taken whole by one vectorisable order check;
/// other blocks (and every block when `slack < 0`) go event by event.
fn scan_segment(t: &[i64], next_change: i64, slack: i64, mut max_t: i64) -> (usize, i64, u64) {
    let n = t.len();
    let mut late = 0u64;
    let mut end = 0;
    while end < n {
        let block_end = (end + SCAN_BLOCK).min(n);
        let block = &t[end..block_end];
        if slack >= 0 && block.len() == SCAN_BLOCK {
            let (first, last) = (block[0], block[SCAN_BLOCK - 1]);
            let ascending = block[1..].iter().zip(&block[..SCAN_BLOCK - 1]).fold(true, |ok, (b, a)| ok & (a <= b));
            if ascending && last < next_change && first >= max_t.saturating_sub(slack) {
                max_t = max_t.max(last);
                end = block_end;
                continue;
            }
        }
        for &ti in block {
            if ti >= next_change {
                return (end, max_t, late);
            }
            late += (ti < max_t.saturating_sub(slack)) as u64;
            max_t = max_t.max(ti);
            end += 1;
        }
    }
    (end, max_t, late)
}

/// A planned job from the newest time passing its span's start until it retires into a batch.
struct LiveJob {
    spec: JobSpec,
    /// Exclusive start of the job's span (`t_k − window − look-back`).
    t_lo: i64,
    /// Index into the builder's track buffers.
    track: usize,
    /// Stream position in its track buffer when the job started: no earlier kept event can
    /// belong to it (each had `t ≤` the newest time then, which was `≤ t_lo`).
    start: usize,
    /// Stream position when the job finished (`usize::MAX` while live): it takes the events
    /// kept before this, however late it is retired.
    end: usize,
}

impl LiveJob {
    /// The job's candidates as positions relative to its track buffer's `base`.
    fn range_in(&self, tb: &TrackBuf) -> (usize, usize) {
        let to = self.end.saturating_sub(tb.base).min(tb.fill);
        (self.start.saturating_sub(tb.base).min(to), to)
    }

    /// How many candidates the job tests when it retires.
    fn candidates(&self, tb: &TrackBuf) -> usize {
        let (from, to) = self.range_in(tb);
        to - from
    }
}

/// A job on its way into a batch: the job, its box size (width, height) and its candidates.
type Retiring = (LiveJob, (u32, u32), usize);

/// Streams events once and hands out batches of finished jobs, in plan order.
///
/// Memory: per track, the events inside the union box of its live jobs since the oldest live
/// job started, plus the batch being built; events outside every live box are dropped at once.
pub struct JobBuilder {
    params: StageParams,
    window_us: i64,
    lookback_us: i64,
    slack: i64,
    batch_events: usize,
    batch_jobs: usize,
    plan: std::vec::IntoIter<JobSpec>,
    next_planned: Option<JobSpec>,
    live: Vec<LiveJob>,
    tracks: Vec<TrackBuf>,
    /// The tracks' emptied chunks.
    pool: ChunkPool,
    /// Track id → index into `tracks`.
    track_index: std::collections::HashMap<u32, usize>,
    /// Jobs past their end, in plan order, not yet retired: they retire when a batch is
    /// taken, a batch's worth at a time, so that jobs finishing together (one per drone) do
    /// not all hold copies of their events at once.
    finished: std::collections::VecDeque<LiveJob>,
    /// Finished jobs, appended as they retire.
    building: Option<JobBatch>,
    /// Slots of `building.events` in use; past them its buffer holds stale events of an
    /// earlier batch (the buffer is reused without clearing, see `append_group`).
    building_used: usize,
    /// Full batches (u32 offsets would overflow) waiting to be taken, before `building`.
    sealed: std::collections::VecDeque<JobBatch>,
    max_t: i64,
    next_change: i64,
    stats: BuildStats,
    spare_batch: Option<JobBatch>,
}

/// Jobs per batch at most, so that small-box batches still come out regularly.

/// Event × track tests in a segment above which tracks take their events in parallel.
const PAR_KEEP_WORK: usize = 1 << 15;

/// Fewest events of a segment in one part of a track's parallel keep
/// ([`TrackBuf::keep_inside_par`]).
const KEEP_PART: usize = 1 << 13;

/// Tracks with live boxes from which a segment's events are kept row by row
/// ([`keep_by_rows`]) instead of track by track.
const ROW_BIN_TRACKS: usize = 4;

/// Candidates of a group of finishing jobs above which they take their events in parallel.
const PAR_TAKE_WORK: usize = 1 << 14;

/// Fewest candidates in a parallel piece of one job's take ([`take_events`]).
const TAKE_PIECE: usize = 1 << 13;

/// Candidate events a track buffer takes at a time.
pub const KEEP_STEP: usize = 1024;

/// Bytes of one track-buffer slot.
pub const TRACK_SLOT_BYTES: usize = std::mem::size_of::<i64>() + std::mem::size_of::<u32>();

/// Largest |t_k| of a planned job, µs (2⁵⁰, ≈ 36 years): with window and look-back under 2³¹
/// µs (`RpmConfig::validate`) every span stays inside what a track buffer stores unclamped.
pub const MAX_PLAN_TIME_US: u64 = 1 << 50;

/// Most pixels a job box may have: its local index `<< 1 | polarity` must fit a `u32`.
pub const MAX_JOB_PIXELS: u64 = 1 << 31;

/// Reject a plan whose job boxes cannot be indexed in a [`JobEvent::pixel`] (a sensor of more
/// than 2³¹ pixels, e.g. `--geometry 65535x65535`, with a box over most of it).
pub fn check_plan(plan: &[JobSpec]) -> crate::error::Result<()> {
    for j in plan {
        // Job spans must lie far inside the ±2⁶¹ µs a kept event stores (the annotation parser
        // already stops at 10⁶ s; this guards annotations built in code).
        if j.meta.t_k.unsigned_abs() > MAX_PLAN_TIME_US {
            return Err(crate::error::Error::Usage(format!(
                "track {} frame {}: frame time {} µs is past the {MAX_PLAN_TIME_US} µs a job may have",
                j.meta.track_id, j.meta.k, j.meta.t_k
            )));
        }
        let pixels = (j.x1 - j.x0) as u64 * (j.y1 - j.y0) as u64;
        if pixels > MAX_JOB_PIXELS {
            return Err(crate::error::Error::Usage(format!(
                "track {} frame {}: box of {}x{} pixels is over the {} pixels a job can index",
                j.meta.track_id,
                j.meta.k,
                j.x1 - j.x0,
                j.y1 - j.y0,
                MAX_JOB_PIXELS
            )));
        }
    }
    Ok(())
}

impl JobBuilder {
    pub fn new(plan: Vec<JobSpec>, cfg: &RpmConfig) -> Self {
        let mut track_index = std::collections::HashMap::new();
        let mut tracks = Vec::new();
        let pool = ChunkPool::default();
        for j in &plan {
            track_index.entry(j.meta.track_id).or_insert_with(|| {
                tracks.push(TrackBuf::new(pool.clone()));
                tracks.len() - 1
            });
        }
        let mut plan = plan.into_iter();
        let next_planned = plan.next();
        let mut b = JobBuilder {
            params: StageParams::new(cfg),
            window_us: cfg.window_us,
            lookback_us: cfg.lookback_us,
            slack: cfg.reorder_slack_us,
            batch_events: cfg.batch_events.max(1),
            batch_jobs: cfg.batch_jobs.max(1),
            plan,
            next_planned,
            live: Vec::new(),
            tracks,
            pool,
            track_index,
            building: None,
            building_used: 0,
            finished: Default::default(),
            sealed: Default::default(),
            max_t: i64::MIN,
            next_change: i64::MIN,
            stats: BuildStats::default(),
            spare_batch: None,
        };
        b.next_change = b.compute_next_change();
        b
    }

    pub fn stats(&self) -> BuildStats {
        self.stats
    }

    /// Assign a batch of events (in file order) to the live jobs that contain them.
    pub fn push(&mut self, ev: &EventBatch) {
        self.stats.events_seen += ev.len() as u64;
        let n = ev.len();
        let (t, x, y, p) = (&ev.t[..n], &ev.x[..n], &ev.y[..n], &ev.p[..n]);
        let mut i = 0;
        while i < n {
            // The live set only changes when the newest time reaches `next_change`, so the
            // events before that see fixed track boxes: find that segment, then keep its events
            // track by track in tight loops.
            let (len, max_t, late) = scan_segment(&t[i..], self.next_change, self.slack, self.max_t);
            let end = i + len;
            self.max_t = max_t;
            self.stats.late_events += late;
            // Tracks are independent: on a long segment they take their events in parallel
            // (the same events per track whatever the thread count).
            let (seg_t, seg_x, seg_y, seg_p) = (&t[i..end], &x[i..end], &y[i..end], &p[i..end]);
            let active = self.tracks.iter().filter(|tb| tb.rect.2 > 0).count();
            if active >= ROW_BIN_TRACKS {
                // Many drones: each event meets only the boxes on its row. Groups of tracks
                // scan the segment in parallel (each group's tracks get the same events).
                use rayon::prelude::*;
                let mut act: Vec<&mut TrackBuf> = self.tracks.iter_mut().filter(|tb| tb.rect.2 > 0).collect();
                let groups = rayon::current_num_threads().clamp(1, active / ROW_BIN_TRACKS);
                let size = active.div_ceil(groups);
                act.par_chunks_mut(size).for_each(|g| keep_by_rows(g, seg_t, seg_x, seg_y, seg_p));
            } else if (end - i) * active >= PAR_KEEP_WORK && rayon::current_num_threads() > 1 {
                // Each track on the threads it can have (a drone or two on many cores: the
                // tracks' events cut into parts too).
                use rayon::prelude::*;
                let parts = (rayon::current_num_threads() / active).min((end - i) / KEEP_PART);
                self.tracks.par_iter_mut().filter(|tb| tb.rect.2 > 0).for_each(|tb| {
                    if parts >= 2 {
                        tb.keep_inside_par(seg_t, seg_x, seg_y, seg_p, parts);
                    } else {
                        tb.keep_inside(seg_t, seg_x, seg_y, seg_p);
                    }
                });
            } else {
                for tb in self.tracks.iter_mut().filter(|tb| tb.rect.2 > 0) {
                    tb.keep_inside(seg_t, seg_x, seg_y, seg_p);
                }
            }
            self.note_track_memory();
            if end < n {
                // `next_change > max_t`, so this event is the newest: it moves the live set.
                self.max_t = t[end];
                self.update_live();
            }
            i = end;
        }
    }

    /// End of stream: every remaining job (also those never reached) is finished.
    pub fn finish(&mut self) {
        let rest: Vec<JobSpec> = self.next_planned.take().into_iter().chain(self.plan.by_ref()).collect();
        for spec in rest {
            let job = self.new_live(spec);
            self.live.push(job);
        }
        let all = std::mem::take(&mut self.live);
        self.mark_finished(all);
        for tb in &mut self.tracks {
            tb.rect = (0, 0, 0, 0);
        }
        self.next_change = i64::MAX;
    }

    /// A batch of finished jobs when enough have gathered (or any, with `force`). Finished
    /// jobs retire here, until the batch is full.
    pub fn take_batch(&mut self, force: bool) -> Option<JobBatch> {
        if let Some(b) = self.sealed.pop_front() {
            return Some(b);
        }
        if self.fill_batch() {
            // A batch sealed while filling (u32 offsets) holds earlier jobs: it goes first.
            return self.sealed.pop_front().or_else(|| self.take_building());
        }
        match &self.building {
            Some(b) if force && !b.is_empty() => self.take_building(),
            _ => None,
        }
    }

    /// The batch being built, its events cut after its last job's.
    fn take_building(&mut self) -> Option<JobBatch> {
        let mut b = self.building.take()?;
        let end = b.jobs.last().map_or(0, |d| (d.event_offset + d.event_count) as usize);
        b.events.truncate(end);
        self.building_used = 0;
        Some(b)
    }

    /// Retire finished jobs into the batch being built until it is full (true) or none are
    /// left (false); a full batch waits for [`JobBuilder::take_batch`]. The streaming loops
    /// call this beside the decoding of the next events, so retiring overlaps with reading.
    pub fn fill_batch(&mut self) -> bool {
        loop {
            if !self.sealed.is_empty() {
                return true;
            }
            let (events, jobs) = self.building.as_ref().map_or((0, 0), |b| (self.building_used, b.len()));
            if jobs > 0 && (events >= self.batch_events || jobs >= self.batch_jobs) {
                return true;
            }
            if self.finished.is_empty() {
                return false;
            }
            // The next jobs whose candidates fit the batch's room (at least one).
            let room = self.batch_events - events;
            let (mut n, mut cand) = (0, 0);
            for j in self.finished.iter().take(self.batch_jobs - jobs) {
                let c = j.candidates(&self.tracks[j.track]);
                if n > 0 && cand + c > room {
                    break;
                }
                (n, cand) = (n + 1, cand + c);
            }
            let group: Vec<LiveJob> = self.finished.drain(..n).collect();
            self.retire_all(group);
        }
    }

    /// Jobs past their end: they take the events kept until now when they retire.
    fn mark_finished(&mut self, jobs: Vec<LiveJob>) {
        for mut j in jobs {
            let tb = &self.tracks[j.track];
            j.end = tb.base + tb.fill;
            self.finished.push_back(j);
        }
    }

    /// Hand back a processed batch so its buffers serve the next one.
    pub fn recycle(&mut self, batch: JobBatch) {
        self.spare_batch = Some(batch);
    }

    fn new_live(&mut self, spec: JobSpec) -> LiveJob {
        let track = self.track_index.get(&spec.meta.track_id).copied().unwrap_or(0);
        let tb = &self.tracks[track];
        LiveJob {
            t_lo: spec.meta.t_k - self.window_us - self.lookback_us,
            start: tb.base + tb.fill,
            end: usize::MAX,
            track,
            spec,
        }
    }

    /// The box a job indexes: its clipped box, or empty (counted) when it has more pixels than
    /// a [`JobEvent::pixel`] can index.
    fn job_box(&mut self, s: &JobSpec) -> (u32, u32) {
        let (width, height) = (s.x1 - s.x0, s.y1 - s.y0);
        if width as u64 * height as u64 > MAX_JOB_PIXELS {
            self.stats.oversized_jobs += 1;
            return (0, 0);
        }
        (width, height)
    }

    /// Retire finished jobs in plan order: each takes its events from its track buffer (box
    /// and span test, sorted by time, stable) straight into the batch being built, in parallel
    /// when there is enough work (disjoint slices, the same batches for any thread count).
    fn retire_all(&mut self, jobs: Vec<LiveJob>) {
        let mut group: Vec<Retiring> = Vec::with_capacity(jobs.len());
        let (mut events_end, mut map_end) = self.building.as_ref().map_or((0, 0), |b| (self.building_used as u64, b.map_len as u64));
        for job in jobs {
            let dims = self.job_box(&job.spec);
            let cand = job.candidates(&self.tracks[job.track]);
            // Offsets into the batch's events and maps are u32: a batch that cannot take this
            // job whole is sealed (after the jobs before it) and a new one started.
            events_end += cand as u64;
            map_end += dims.0 as u64 * dims.1 as u64;
            let has_jobs = !group.is_empty() || self.building.as_ref().is_some_and(|b| !b.is_empty());
            if has_jobs && (events_end > u32::MAX as u64 || map_end > u32::MAX as u64) {
                self.append_group(std::mem::take(&mut group));
                let full = self.take_building();
                self.sealed.extend(full);
                (events_end, map_end) = (cand as u64, dims.0 as u64 * dims.1 as u64);
            }
            group.push((job, dims, cand));
        }
        self.append_group(group);
    }

    /// Append jobs that fit the batch being built (u32 offsets checked by the caller).
    fn append_group(&mut self, group: Vec<Retiring>) {
        if group.is_empty() {
            return;
        }
        let params = self.params;
        let batch_events = self.batch_events;
        let batch = self.building.get_or_insert_with(|| {
            let mut b = self.spare_batch.take().unwrap_or_default();
            b.params = params;
            b.jobs.clear();
            b.meta.clear();
            // `events` is not cleared: every slot a job owns is written before it is read, so
            // the reused buffer is zeroed only where it grows (no memset per batch).
            b.map_len = 0;
            b
        });
        let base = self.building_used;
        let total: usize = group.iter().map(|g| g.2).sum();
        // Capacity is reserved exactly: one batch's worth up front, more only for a group that
        // runs past it, so a batch holds at most `batch_events + J` slots (no doubling).
        let need = base + total;
        if batch.events.len() < need {
            if batch.events.capacity() < need {
                let want = need.max(batch_events.min(u32::MAX as usize));
                batch.events.reserve_exact(want - batch.events.len());
            }
            batch.events.resize(need, JobEvent::default());
        }
        let mut slices: Vec<&mut [JobEvent]> = Vec::with_capacity(group.len());
        let mut rest = &mut batch.events[base..need];
        for g in &group {
            let (mine, tail) = rest.split_at_mut(g.2);
            slices.push(mine);
            rest = tail;
        }
        let tracks = &self.tracks;
        // The jobs that finish together are few (one per drone): on several threads each job's
        // candidates are cut into pieces too (about two per thread over the group, none under
        // TAKE_PIECE), so that a thread that comes free mid-group (e.g. from decoding) shares them.
        let threads = rayon::current_num_threads();
        let parallel = total >= PAR_TAKE_WORK && threads > 1;
        let per_job = if parallel { (2 * threads).div_ceil(group.len()) } else { 1 };
        let take = |((job, (w, h), cand), dst): (&Retiring, &mut [JobEvent])| {
            take_events(job, *w, *h, &tracks[job.track], dst, per_job.min(cand / TAKE_PIECE).max(1))
        };
        let counts: Vec<usize> = if parallel {
            use rayon::prelude::*;
            group.par_iter().zip(slices.into_par_iter()).map(take).collect()
        } else {
            group.iter().zip(slices).map(take).collect()
        };
        // Each job keeps the slots it was given: the candidates its box and span tests rejected
        // leave a gap after its events, so nothing is moved.
        let mut at = base;
        for ((job, (width, height), cand), count) in group.into_iter().zip(counts) {
            batch.jobs.push(JobDesc {
                x0: job.spec.x0,
                y0: job.spec.y0,
                width,
                height,
                event_offset: at as u32,
                event_count: count as u32,
                map_offset: batch.map_len as u32,
                _pad: 0,
            });
            batch.map_len += width as usize * height as usize;
            batch.meta.push(job.spec.meta);
            self.stats.jobs += 1;
            self.stats.events_assigned += count as u64;
            self.stats.max_job_candidates = self.stats.max_job_candidates.max(cand);
            at += cand;
        }
        self.building_used = need;
        self.stats.max_batch_slots = self.stats.max_batch_slots.max(batch.events.capacity());
    }

    /// The stream's newest time passed a job start or a job finish: update the live set, the
    /// tracks' union boxes, and drop kept events no live job can need.
    fn update_live(&mut self) {
        while let Some(spec) = self.next_planned.take() {
            let t_lo = spec.meta.t_k - self.window_us - self.lookback_us;
            if t_lo >= self.max_t {
                self.next_planned = Some(spec);
                break;
            }
            let job = self.new_live(spec);
            self.live.push(job);
            self.next_planned = self.plan.next();
        }
        // Live jobs are in plan order, so those past their end form a prefix.
        let done = self
            .live
            .iter()
            .take_while(|j| self.max_t > j.spec.meta.t_k + self.slack)
            .count();
        let finished: Vec<LiveJob> = self.live.drain(..done).collect();
        self.mark_finished(finished);
        self.stats.max_live_jobs = self.stats.max_live_jobs.max(self.live.len());
        for (k, tb) in self.tracks.iter_mut().enumerate() {
            let mut u = (u32::MAX, u32::MAX, 0, 0);
            let mut oldest = tb.base + tb.fill;
            // Finished jobs not yet retired still need their events.
            for j in self.finished.iter().filter(|j| j.track == k) {
                oldest = oldest.min(j.start);
            }
            for j in self.live.iter().filter(|j| j.track == k) {
                oldest = oldest.min(j.start);
                let s = &j.spec;
                if s.x1 > s.x0 && s.y1 > s.y0 {
                    u = (u.0.min(s.x0), u.1.min(s.y0), u.2.max(s.x1), u.3.max(s.y1));
                }
            }
            tb.rect = if u.2 > 0 { (u.0, u.1, u.2 - u.0, u.3 - u.1) } else { (0, 0, 0, 0) };
            tb.drop_before(oldest);
        }
        self.note_track_memory();
        self.next_change = self.compute_next_change();
    }

    /// Record the track buffers' current fill and capacity in the stats' maxima.
    fn note_track_memory(&mut self) {
        let (kept, slots, live) = self.tracks.iter().fold((0, 0, 0), |(k, s, n), tb| {
            (k + tb.fill, s + tb.slots(), n + (tb.slots() > 0) as usize)
        });
        let slots = slots + self.pool.slots();
        self.stats.max_track_kept = self.stats.max_track_kept.max(kept);
        self.stats.max_live_tracks = self.stats.max_live_tracks.max(live);
        self.stats.max_track_slots = self.stats.max_track_slots.max(slots);
    }

    /// The smallest newest-time at which the live set changes.
    fn compute_next_change(&self) -> i64 {
        let start = self
            .next_planned
            .as_ref()
            .map(|s| s.meta.t_k - self.window_us - self.lookback_us + 1)
            .unwrap_or(i64::MAX);
        let end = self
            .live
            .first()
            .map(|j| j.spec.meta.t_k + self.slack + 1)
            .unwrap_or(i64::MAX);
        start.min(end)
    }
}

/// Write a job's events into `dst` (one slot per candidate) and return how many: the
/// candidates of its track buffer inside its box (`width × height` at the spec's origin) and
/// span, job-relative, stably sorted by time. With `pieces > 1` the candidates are taken in
/// that many parallel pieces, whose events are then moved together (a copy of those past the
/// first piece): the same events.
fn take_events(job: &LiveJob, width: u32, height: u32, tb: &TrackBuf, dst: &mut [JobEvent], pieces: usize) -> usize {
    if width == 0 || height == 0 {
        return 0;
    }
    let s = &job.spec;
    // width·height ≤ 2³¹ (job_box), as compact::take needs.
    let b = compact::TakeBox { x0: s.x0, y0: s.y0, width, height, t_lo: job.t_lo, span: (s.meta.t_k - job.t_lo) as u64 };
    let (from, to) = job.range_in(tb);
    let dst = &mut dst[..to - from];
    let (fill, ascending) = if pieces <= 1 {
        take_range(&b, tb, from, to, i64::MIN, dst)
    } else {
        use rayon::prelude::*;
        let step = (to - from).div_ceil(pieces).max(1);
        let filled: Vec<(usize, bool)> = dst
            .par_chunks_mut(step)
            .enumerate()
            .map(|(p, d)| {
                let a = from + p * step;
                // A piece after the first checks its order from its predecessor's last
                // candidate, so that the pieces together check every neighbouring pair.
                let before = if p > 0 { tb.time_word(a - 1) } else { i64::MIN };
                take_range(&b, tb, a, a + d.len(), before, d)
            })
            .collect();
        // Piece p's events start at slot p·step: close the gaps (piece 0 stays in place).
        let (mut fill, mut ascending) = (0, true);
        for (p, (n, asc)) in filled.into_iter().enumerate() {
            dst.copy_within(p * step..p * step + n, fill);
            fill += n;
            ascending &= asc;
        }
        (fill, ascending)
    };
    // Candidates in time order give events in time order (a subsequence, job-relative times
    // below 2³² µs): only a job with a backward step among its candidates (or, never with a
    // validated configuration, a span past 2³² µs) is checked and sorted.
    if !(ascending && b.span <= u32::MAX as u64) {
        sort_by_time(&mut dst[..fill]);
    }
    fill
}

/// Write the candidates at track-buffer positions `from..to` that lie inside `b` into `dst`
/// (one slot per candidate), job-relative and in file order; return how many, and whether the
/// candidates (after the time word `before`, `i64::MIN` for none) run in time order.
fn take_range(b: &compact::TakeBox, tb: &TrackBuf, from: usize, to: usize, before: i64, dst: &mut [JobEvent]) -> (usize, bool) {
    let mut fill = 0;
    let mut order = compact::CandidateOrder::after(before);
    let dst = &mut dst[..to - from];
    for (t_on, xy) in tb.pieces(from, to) {
        // What a piece takes starts at `fill`, with a slot for each of its candidates.
        fill += compact::take(b, t_on, xy, &mut dst[fill..fill + t_on.len()], &mut order);
    }
    (fill, order.ascending)
}

/// A job's events stably sorted by time (they arrive nearly sorted; most jobs are already).
fn sort_by_time(mine: &mut [JobEvent]) {
    if !mine.is_sorted_by_key(|e| e.t) {
        mine.sort_by_key(|e| e.t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::Just;

    /// A track buffer holding `t` (all at pixel (1, 1)), and a job over all of them whose box
    /// is that pixel and whose span holds every time.
    fn buffer_and_job(t: &[i64]) -> (TrackBuf, LiveJob) {
        let mut tb = TrackBuf::new(ChunkPool::default());
        tb.rect = (0, 0, 4, 4);
        let n = t.len();
        tb.keep_inside(t, &vec![1; n], &vec![1; n], &vec![1; n]);
        let bbox = BBox { x1: 1.0, y1: 1.0, x2: 2.0, y2: 2.0 };
        let spec = JobSpec { meta: JobMeta { track_id: 0, k: 0, t_k: 1 << 20, blades: 2, bbox }, x0: 1, y0: 1, x1: 2, y1: 2 };
        let job = LiveJob { spec, t_lo: 0, track: 0, start: 0, end: n };
        (tb, job)
    }

    /// What `scan_segment` must give, event by event.
    fn scan_by_definition(t: &[i64], next_change: i64, slack: i64, mut max_t: i64) -> (usize, i64, u64) {
        let mut late = 0;
        for (j, &ti) in t.iter().enumerate() {
            if ti >= next_change {
                return (j, max_t, late);
            }
            late += (ti < max_t.saturating_sub(slack)) as u64;
            max_t = max_t.max(ti);
        }
        (t.len(), max_t, late)
    }

    proptest::proptest! {
        #[test]
        fn the_segment_scan_equals_its_definition(
            // Runs in time order (steps 0–3 µs) with a backward step now and then, long enough
            // for several blocks; times near i64::MIN too (saturating slack).
            steps in proptest::collection::vec(proptest::prop_oneof![200 => 0i64..4, 1 => -40i64..0], 0..400),
            start in proptest::prop_oneof![Just(0i64), Just(i64::MIN + 10)],
            // Where the live set changes: anywhere, or at a block's last or first event.
            change_at in proptest::prop_oneof![0usize..450, Just(SCAN_BLOCK - 1), Just(SCAN_BLOCK), Just(2 * SCAN_BLOCK - 1)],
            slack in proptest::prop_oneof![Just(0i64), 0i64..30, Just(-1i64)],
            max_before in proptest::prop_oneof![Just(i64::MIN), -50i64..50],
        ) {
            let t: Vec<i64> = steps.iter().scan(start, |acc, &d| { *acc = acc.saturating_add(d); Some(*acc) }).collect();
            let next_change = t.get(change_at).copied().unwrap_or(i64::MAX);
            let max_t = if max_before == i64::MIN { i64::MIN } else { start.saturating_add(max_before) };
            proptest::prop_assert_eq!(scan_segment(&t, next_change, slack, max_t), scan_by_definition(&t, next_change, slack, max_t));
        }
    }

    #[test]
    fn a_backward_step_between_parallel_pieces_still_sorts_the_job() {
        // The pieces are in time order on their own; the one after the cut starts before the
        // one before it ends, so only the check across the cut sees the step back. Cuts at a
        // chunk edge and inside a chunk (a job starting mid-chunk, pieces of odd length).
        let n = 6 * CHUNK + 7;
        for (start, pieces) in [(0, 2), (0, 3), (5, 2), (CHUNK + 3, 3)] {
            let cut = start + (n - start).div_ceil(pieces);
            let t: Vec<i64> = (0..n as i64).map(|i| if i < cut as i64 { 1000 + 2 * i } else { 997 + 2 * i }).collect();
            assert!(t[cut] < t[cut - 1] && t.windows(2).filter(|w| w[1] < w[0]).count() == 1);
            let (tb, mut job) = buffer_and_job(&t);
            job.start = start;
            let mut want: Vec<u32> = t[start..].iter().map(|&ti| ti as u32).collect();
            want.sort();
            for p in [1, pieces] {
                let mut dst = vec![JobEvent::default(); n - start];
                let got = take_events(&job, 1, 1, &tb, &mut dst, p);
                let got: Vec<u32> = dst[..got].iter().map(|e| e.t).collect();
                assert_eq!(got, want, "start {start}, {p} pieces");
            }
        }
    }

    #[test]
    fn equal_times_across_parallel_pieces_keep_file_order() {
        // Equal times on both sides of the cut between pieces: in order, nothing to move.
        let t: Vec<i64> = (0..6 * CHUNK as i64).map(|i| 1000 + i / 3).collect();
        let (tb, job) = buffer_and_job(&t);
        for pieces in [1, 2, 3] {
            let mut dst = vec![JobEvent::default(); t.len()];
            let n = take_events(&job, 1, 1, &tb, &mut dst, pieces);
            assert_eq!(n, t.len());
            assert!(dst.iter().zip(&t).all(|(e, &ti)| e.t == ti as u32 && e.pixel == 1), "{pieces} pieces");
        }
    }
}
