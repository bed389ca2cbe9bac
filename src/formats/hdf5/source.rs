//! [`Hdf5Source`]: streams `/CD/events` in file order, decoding the chunks a batch needs in
//! parallel (rayon) straight into the caller's batch columns. Memory is the caller's batch plus
//! one decoded chunk (≤ 65 535 events) for batches that start or end inside a chunk.

use super::container::Container;
use super::ecf::OutColumns;
use crate::error::Result;
use crate::events::{DecodeStats, EventBatch, EventSource, Geometry, Trigger};
use rayon::prelude::*;

/// A streaming reader of a Prophesee HDF5 event file. Times are as stored (no time shift).
pub struct Hdf5Source {
    c: Container,
    geometry: Geometry,
    /// Next event (dataset index) to deliver.
    pos: u64,
    /// A decoded chunk for deliveries that start or end inside it.
    carry: EventBatch,
    carry_chunk: Option<usize>,
    scratch: Vec<u8>,
    /// After a seek: drop leading events before this time.
    skip_before: Option<i64>,
    /// Stop before the first event at or after this time.
    end_time: Option<i64>,
    done: bool,
    stats: DecodeStats,
    /// Events outside the geometry in the batch being filled (counted while decoding).
    outside: usize,
    next_trigger: usize,
    triggers_out: Vec<Trigger>,
    /// The cut of a truncated file was reported at the end of this pass.
    cut_reported: bool,
}

impl Hdf5Source {
    pub fn new(c: Container) -> Self {
        Hdf5Source {
            geometry: c.geometry,
            c,
            pos: 0,
            carry: EventBatch::default(),
            carry_chunk: None,
            scratch: Vec::new(),
            skip_before: None,
            end_time: None,
            done: false,
            stats: DecodeStats::default(),
            outside: 0,
            next_trigger: 0,
            triggers_out: Vec::new(),
            cut_reported: false,
        }
    }

    /// The parsed container (chunk table, index, triggers, whether geometry came from the file).
    pub fn container(&self) -> &Container {
        &self.c
    }

    /// Events in the file.
    pub fn len(&self) -> u64 {
        self.c.len
    }

    pub fn is_empty(&self) -> bool {
        self.c.len == 0
    }

    /// Override the geometry (the file's attributes, or 1280×720 when it has none). Events
    /// outside it are dropped and counted in [`DecodeStats::out_of_sensor`].
    pub fn set_geometry(&mut self, g: Geometry) {
        self.geometry = g;
    }

    /// First and last event times as stored, decoding only the last chunk; `None` when empty.
    pub fn time_span(&self) -> Result<Option<(i64, i64)>> {
        let Some(last) = self.c.chunks.len().checked_sub(1) else {
            return Ok(None);
        };
        let first = self.c.chunk_first_time(0)?;
        let mut b = EventBatch::default();
        self.c.decode_chunk_append(last, &mut Vec::new(), &mut b)?;
        Ok(b.t.last().map(|&t_last| (first, t_last)))
    }

    /// Restart the stream at the first event with time ≥ `t` (µs, as stored), using
    /// `/CD/indexes` when present and a binary search over chunk start times otherwise. Events
    /// are delivered from there in file order; triggers before `t` are skipped. Assumes
    /// time-sorted events, as Metavision writes them. An index point is checked (the event
    /// before it must precede `t`); one that fails falls back to the binary search, so a wrong
    /// index cannot make a seek skip events.
    pub fn seek(&mut self, t: i64) -> Result<()> {
        let from_index = self.c.index.as_ref().map(|ix| ix.seek_point(t));
        let start = match from_index {
            Some(0) => 0,
            Some(sp) if self.event_time(sp - 1)? < t => sp,
            _ => self.chunk_start_before(t)?,
        };
        self.seek_event(start);
        self.skip_before = Some(t);
        self.next_trigger =
            self.c.triggers.iter().position(|tr| tr.t >= t).unwrap_or(self.c.triggers.len());
        Ok(())
    }

    /// Restart the stream at event `index` (clipped to the file's length).
    pub fn seek_event(&mut self, index: u64) {
        self.pos = index.min(self.c.len);
        self.skip_before = None;
        self.done = false;
        self.cut_reported = false;
        self.triggers_out.clear();
    }

    /// Stop the stream before the first event at or after `end` (µs); `None` reads to the end.
    /// With [`seek`](Self::seek) this reads a time range `[start, end)`.
    pub fn set_end_time(&mut self, end: Option<i64>) {
        self.end_time = end;
    }

    /// Time of event `index` (< len), decoding its chunk into the carry buffer.
    fn event_time(&mut self, index: u64) -> Result<i64> {
        let ci = self.c.chunk_of(index);
        if self.carry_chunk != Some(ci) {
            self.carry.clear();
            self.carry_chunk = None;
            self.c.decode_chunk_append(ci, &mut self.scratch, &mut self.carry)?;
            self.carry_chunk = Some(ci);
        }
        Ok(self.carry.t[(index - self.c.chunks[ci].first_event) as usize])
    }

    /// First event of the last chunk whose first time is below `t` (binary search; assumes
    /// chunks are in time order, as Metavision writes them).
    fn chunk_start_before(&self, t: i64) -> Result<u64> {
        let (mut lo, mut hi) = (0usize, self.c.chunks.len());
        // Invariant: chunks before `lo` start before `t` or lo == 0; chunks at/after `hi` do not.
        while lo + 1 < hi {
            let mid = (lo + hi) / 2;
            if self.c.chunk_first_time(mid)? < t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(self.c.chunks.get(lo).map_or(0, |c| c.first_event))
    }

    /// Write up to `max − filled` events from `pos` on into `batch` after its first `filled`
    /// events; returns the new fill. Columns may be longer than the fill (stale slots are
    /// overwritten rather than cleared and re-zeroed: reusing a batch costs no memset).
    fn fill(&mut self, batch: &mut EventBatch, mut filled: usize, max: usize) -> Result<usize> {
        while filled < max && self.pos < self.c.len {
            let space = max - filled;
            let ci = self.c.chunk_of(self.pos);
            let chunk = self.c.chunks[ci];
            if self.pos == chunk.first_event && space >= chunk.events {
                let mut end = ci;
                let mut total = 0;
                while end < self.c.chunks.len() && total + self.c.chunks[end].events <= space {
                    total += self.c.chunks[end].events;
                    end += 1;
                }
                self.decode_whole(ci..end, filled, total, batch)?;
                filled += total;
                self.pos += total as u64;
            } else {
                self.event_time(self.pos)?; // loads chunk `ci` into the carry
                let off = (self.pos - chunk.first_event) as usize;
                let take = space.min(chunk.events - off);
                let (r, w) = (off..off + take, filled..filled + take);
                ensure_len(batch, filled + take);
                batch.t[w.clone()].copy_from_slice(&self.carry.t[r.clone()]);
                batch.x[w.clone()].copy_from_slice(&self.carry.x[r.clone()]);
                batch.y[w.clone()].copy_from_slice(&self.carry.y[r.clone()]);
                batch.p[w.clone()].copy_from_slice(&self.carry.p[r]);
                self.outside += count_outside(&batch.x[w.clone()], &batch.y[w], self.geometry);
                filled += take;
                self.pos += take as u64;
            }
        }
        Ok(filled)
    }

    /// Decode whole chunks `range` (holding `total` events) in parallel into `batch` from
    /// event `base` on.
    fn decode_whole(
        &mut self,
        range: std::ops::Range<usize>,
        base: usize,
        total: usize,
        batch: &mut EventBatch,
    ) -> Result<()> {
        ensure_len(batch, base + total);
        let mut parts = Vec::with_capacity(range.len());
        {
            let (mut t, mut x) = (&mut batch.t[base..], &mut batch.x[base..]);
            let (mut y, mut p) = (&mut batch.y[base..], &mut batch.p[base..]);
            for i in range {
                let m = self.c.chunks[i].events;
                let (t1, t2) = std::mem::take(&mut t).split_at_mut(m);
                let (x1, x2) = std::mem::take(&mut x).split_at_mut(m);
                let (y1, y2) = std::mem::take(&mut y).split_at_mut(m);
                let (p1, p2) = std::mem::take(&mut p).split_at_mut(m);
                (t, x, y, p) = (t2, x2, y2, p2);
                parts.push((i, OutColumns { t: t1, x: x1, y: y1, p: p1 }));
            }
        }
        let c = &self.c;
        let g = self.geometry;
        // Each task also counts its events outside the geometry, while they are in cache.
        let results: Vec<Result<usize>> = parts
            .into_par_iter()
            .map_init(Vec::new, |buf, (i, cols)| {
                let OutColumns { t, x, y, p } = cols;
                let reborrowed = OutColumns { t: &mut *t, x: &mut *x, y: &mut *y, p: &mut *p };
                c.decode_chunk(i, buf, reborrowed)?;
                Ok(count_outside(x, y, g))
            })
            .collect();
        let mut outside = 0;
        for r in results {
            outside += r?;
        }
        self.outside += outside;
        Ok(())
    }

    /// Drop events outside the geometry (as the `.raw` readers do) when the fill counted any,
    /// counting them. Returns true when nothing is left of the batch.
    fn drop_out_of_sensor(&mut self, b: &mut EventBatch) -> bool {
        let bad = std::mem::take(&mut self.outside);
        if bad == 0 {
            return false;
        }
        let (w, h) = (self.geometry.width, self.geometry.height);
        let outside = |x: u16, y: u16| x as u32 >= w || y as u32 >= h;
        self.stats.out_of_sensor += bad as u64;
        let mut k = 0;
        for i in 0..b.len() {
            if !outside(b.x[i], b.y[i]) {
                (b.t[k], b.x[k], b.y[k], b.p[k]) = (b.t[i], b.x[i], b.y[i], b.p[i]);
                k += 1;
            }
        }
        b.truncate(k);
        k == 0
    }

    fn release_triggers(&mut self, upto: i64) {
        let end = self.end_time.unwrap_or(i64::MAX);
        while let Some(tr) = self.c.triggers.get(self.next_trigger) {
            if tr.t > upto && !self.done {
                break;
            }
            if tr.t < end {
                self.triggers_out.push(*tr);
            }
            self.next_trigger += 1;
        }
    }
}

/// Events of columns `x`, `y` outside `g` (branch-free, so it vectorises).
fn count_outside(x: &[u16], y: &[u16], g: Geometry) -> usize {
    x.iter().zip(y).map(|(&x, &y)| ((x as u32 >= g.width) | (y as u32 >= g.height)) as usize).sum()
}

/// Make every column at least `n` long (zeroing only the growth).
fn ensure_len(b: &mut EventBatch, n: usize) {
    if b.t.len() < n {
        b.t.resize(n, 0);
    }
    if b.x.len() < n {
        b.x.resize(n, 0);
    }
    if b.y.len() < n {
        b.y.resize(n, 0);
    }
    if b.p.len() < n {
        b.p.resize(n, 0);
    }
}

impl EventSource for Hdf5Source {
    fn geometry(&self) -> Geometry {
        self.geometry
    }

    fn next_batch(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool> {
        let max = max.max(1);
        while !self.done {
            self.outside = 0;
            match self.fill(batch, 0, max) {
                Ok(filled) => batch.truncate(filled),
                Err(e) => {
                    self.done = true;
                    batch.clear();
                    return Err(e);
                }
            }
            if batch.is_empty() {
                self.done = true;
                break;
            }
            if self.drop_out_of_sensor(batch) {
                continue;
            }
            if let Some(t) = self.skip_before {
                match batch.t.iter().position(|&ti| ti >= t) {
                    Some(i) => {
                        batch.drain_front(i);
                        self.skip_before = None;
                    }
                    None => {
                        batch.clear();
                        continue;
                    }
                }
            }
            if let Some(end) = self.end_time {
                if let Some(i) = batch.t.iter().position(|&ti| ti >= end) {
                    batch.truncate(i);
                    self.done = true;
                }
            }
            let upto = batch.t.last().copied().unwrap_or(i64::MIN);
            self.release_triggers(upto);
            return Ok(!batch.is_empty());
        }
        batch.clear();
        self.release_triggers(i64::MAX);
        // A truncated file: every event of its whole chunks was handed out; the missing
        // chunk is reported once, as the word readers report a cut word.
        if let (Some(cut), false, None) = (self.c.cut, self.cut_reported, self.end_time) {
            self.cut_reported = true;
            return Err(crate::error::Error::Truncated {
                path: self.c.path.clone(),
                offset: cut.offset,
                unit: "an event chunk of /CD/events",
                stray: cut.stray,
            });
        }
        Ok(false)
    }

    fn take_triggers(&mut self) -> Vec<Trigger> {
        std::mem::take(&mut self.triggers_out)
    }

    fn stats(&self) -> DecodeStats {
        self.stats
    }
}
