//! The track buffers: per track, the events inside the union box of its live jobs, kept once
//! in file order in chunks that a shared pool recycles, and the segment scan that finds where
//! the stream passes a job's start or end.

use super::box_filter;

/// A track-buffer chunk: the time words (`t << 1 | on`, [`box_filter::kept_time`]) and pixel words
/// (`x | y << 16`) of [`CHUNK_SLOTS`] kept events, 12 bytes per event (the track buffers are the
/// builder's largest memory), in two arrays so that the packing loops move whole vectors. A
/// kept time is clamped to ±2⁶¹ µs; every job span lies far inside that (annotation times are at
/// most 10¹² µs), so a clamped time is outside every span exactly as the true one was.
pub(super) struct Chunk {
    pub(super) t_on: Box<[i64]>,
    pub(super) xy: Box<[u32]>,
}

impl Chunk {
    pub(super) fn new() -> Chunk {
        Chunk {
            t_on: vec![0; CHUNK_SLOTS].into_boxed_slice(),
            xy: vec![0; CHUNK_SLOTS].into_boxed_slice(),
        }
    }
}

/// Emptied track-buffer chunks, shared by a builder's tracks: a chunk is allocated only when
/// the pool is empty, so chunks in use and in the pool together never exceed the most that were
/// in use at once (docs/host.md's bound on the builder's memory holds with the pool counted).
#[derive(Clone, Default)]
pub(super) struct ChunkPool(std::sync::Arc<std::sync::Mutex<Vec<Chunk>>>);

impl ChunkPool {
    pub(super) fn chunks(&self) -> std::sync::MutexGuard<'_, Vec<Chunk>> {
        // A panic elsewhere cannot leave the list itself broken: take it as it is.
        self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
    pub(super) fn take(&self) -> Chunk {
        let reused = self.chunks().pop();
        reused.unwrap_or_else(Chunk::new)
    }
    pub(super) fn give(&self, c: Chunk) {
        self.chunks().push(c);
    }
    /// Slots waiting in the pool.
    pub(super) fn slots(&self) -> usize {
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
pub(super) struct TrackBuf {
    /// Union box of this track's live jobs as (x0, y0, width, height); width 0 when none.
    pub(super) rect: (u32, u32, u32, u32),
    /// Chunk `c` holds stream positions `base + c·CHUNK ..`; the last one is being filled.
    pub(super) chunks: std::collections::VecDeque<Chunk>,
    /// Where emptied chunks go and new ones come from (a track drops and starts several
    /// chunks every frame).
    pub(super) pool: ChunkPool,
    /// Events kept: positions `base .. base + fill`.
    pub(super) fill: usize,
    /// Stream position of the first slot of `chunks[0]` (positions count kept events).
    pub(super) base: usize,
}

/// Kept events per track-buffer chunk.
pub const CHUNK: usize = 1 << 13;

/// Slots of one chunk: [`CHUNK`] events and the candidate room behind them.
pub const CHUNK_SLOTS: usize = CHUNK + KEEP_STEP;

impl TrackBuf {
    pub(super) fn new(pool: ChunkPool) -> TrackBuf {
        TrackBuf { rect: (0, 0, 0, 0), chunks: Default::default(), pool, fill: 0, base: 0 }
    }

    /// Slots allocated (the pool's are counted by the builder).
    pub(super) fn slots(&self) -> usize {
        self.chunks.len() * CHUNK_SLOTS
    }

    /// Keep the events inside `rect` (events in file order), [`KEEP_STEP`] candidates at a
    /// time, so the room for candidates stays `KEEP_STEP` slots whatever the source's batch size.
    pub(super) fn keep_inside(&mut self, t: &[i64], x: &[u16], y: &[u16], p: &[u8]) {
        for a in (0..t.len()).step_by(KEEP_STEP) {
            let b = (a + KEEP_STEP).min(t.len());
            self.keep_step(&t[a..b], &x[a..b], &y[a..b], &p[a..b]);
        }
    }

    /// [`Self::keep_inside`] in `parts` contiguous parts on all threads, for a track with more
    /// threads than the other live tracks can use: the parts first count their events inside
    /// `rect`, which fixes where each part's events go in the buffer, then write them there in
    /// parallel. The kept events, their order and the chunks are exactly `keep_inside`'s.
    pub(super) fn keep_inside_par(
        &mut self,
        t: &[i64],
        x: &[u16],
        y: &[u16],
        p: &[u8],
        parts: usize,
    ) {
        use rayon::prelude::*;
        let n = t.len();
        let step = n.div_ceil(parts.max(1)).max(1);
        let rect = self.rect;
        let inside = move |xi: u16, yi: u16| box_filter::in_rect(rect, xi, yi);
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
        let mut regions: Vec<Vec<(&mut [i64], &mut [u32])>> =
            counts.iter().map(|_| Vec::new()).collect();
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
                out.0[fill] = box_filter::kept_time(t[j], p[j] != 0);
                out.1[fill] = box_filter::kept_xy(x[j], y[j]);
                fill += inside(x[j], y[j]) as usize;
            }
        });
        self.fill = end;
    }

    pub(super) fn keep_step(&mut self, t: &[i64], x: &[u16], y: &[u16], p: &[u8]) {
        let n = t.len();
        let rect = self.rect;
        // The tail chunk always has room below CHUNK: the candidates fit in its slots.
        let (tail, at) = self.tail();
        let fill = box_filter::keep(
            rect,
            t,
            x,
            y,
            p,
            &mut tail.t_on[at..at + n],
            &mut tail.xy[at..at + n],
        );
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
    pub(super) fn tail(&mut self) -> (&mut Chunk, usize) {
        if self.chunks.is_empty() {
            let c = self.pool.take();
            self.chunks.push_back(c);
        }
        let last = self.chunks.len() - 1;
        (&mut self.chunks[last], self.fill - last * CHUNK)
    }

    /// Keep one event, as its time and pixel words (the caller tested the box).
    #[inline]
    pub(super) fn keep_one(&mut self, t_on: i64, xy: u32) {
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
    pub(super) fn pieces(
        &self,
        from: usize,
        to: usize,
    ) -> impl Iterator<Item = (&[i64], &[u32])> + '_ {
        let (first, last) = (from / CHUNK, to.div_ceil(CHUNK));
        (first..last.min(self.chunks.len())).map(move |c| {
            let lo = from.max(c * CHUNK) - c * CHUNK;
            let hi = to.min((c + 1) * CHUNK) - c * CHUNK;
            (&self.chunks[c].t_on[lo..hi], &self.chunks[c].xy[lo..hi])
        })
    }

    /// The time word kept at position `pos` (relative to `base`, below `fill`).
    pub(super) fn time_word(&self, pos: usize) -> i64 {
        self.chunks[pos / CHUNK].t_on[pos % CHUNK]
    }

    /// Forget kept events before stream position `oldest`: whole chunks go to the pool, nothing
    /// is copied.
    pub(super) fn drop_before(&mut self, oldest: usize) {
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
pub(super) fn keep_by_rows(
    tracks: &mut [&mut TrackBuf],
    t: &[i64],
    x: &[u16],
    y: &[u16],
    p: &[u8],
) {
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
                tb.keep_one(
                    box_filter::kept_time(t[j], p[j] != 0),
                    box_filter::kept_xy(x[j], y[j]),
                );
            }
        }
    }
}

/// Events per block of [`scan_segment`]'s fast path.
pub(super) const SCAN_BLOCK: usize = 64;

/// How many of `t` (file order) come before the first at or past `next_change`, the newest
/// time after them (from `max_t`, the newest before), and how many of them are late (more than
/// `slack` behind the newest time before them). With `slack ≥ 0`, a block of [`SCAN_BLOCK`]
/// events in time order whose first is not late and whose last is before `next_change` has no
/// late event and ends at its last time, so it is taken whole by one vectorisable order check;
/// other blocks (and every block when `slack < 0`) go event by event.
pub(super) fn scan_segment(
    t: &[i64],
    next_change: i64,
    slack: i64,
    mut max_t: i64,
) -> (usize, i64, u64) {
    let n = t.len();
    let mut late = 0u64;
    let mut end = 0;
    while end < n {
        let block_end = (end + SCAN_BLOCK).min(n);
        let block = &t[end..block_end];
        if slack >= 0 && block.len() == SCAN_BLOCK {
            let (first, last) = (block[0], block[SCAN_BLOCK - 1]);
            let ascending = block[1..]
                .iter()
                .zip(&block[..SCAN_BLOCK - 1])
                .fold(true, |ok, (b, a)| ok & (a <= b));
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

/// Candidate events a track buffer takes at a time.
pub const KEEP_STEP: usize = 1024;

/// Bytes of one track-buffer slot.
pub const TRACK_SLOT_BYTES: usize = std::mem::size_of::<i64>() + std::mem::size_of::<u32>();
