//! The streaming machinery every word-based format shares: a fixed-size read buffer over any
//! `Read + Seek` (a file, or a `Cursor` over bytes in tests), a per-format [`WordDecoder`] that
//! turns whole words into events, exact `max`-sized batches, and time-range seeking through a
//! [`super::index::TimeIndex`].
//!
//! Why a read buffer and not a memory map: pages of a mapped file count towards the process's
//! resident set while they stay mapped, so a 1 GB recording read through a map shows ~1 GB RSS.
//! Reading 1 MiB at a time keeps the peak memory of a decode constant; the copy costs far less
//! than decoding.

use super::index::{IndexEntry, TimeIndex};
use crate::error::{Error, Result};
use crate::events::{DecodeStats, EventBatch, EventSource, Geometry, Trigger, DEFAULT_BATCH};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Bytes read per refill.
pub const READ_CHUNK: usize = 1 << 20;

/// A batch call returns early once this many triggers wait in `take_triggers` (a file that is
/// mostly triggers must not make one call hold them all). The batch may then be empty while
/// the stream goes on: only `false` means the end.
pub const TRIGGER_BACKLOG: usize = 1 << 16;

/// A format's word decoder: all its state between words, so that cloning it at a word boundary
/// is a complete checkpoint for seeking.
pub trait WordDecoder: Clone + Send + 'static {
    /// Bytes per word.
    const WORD: usize;
    /// What a word is called when a file ends inside one (`a 2-byte word`, `an 8-byte record`).
    const UNIT: &'static str = "a word";
    /// Most events a single word can emit.
    const MAX_PER_WORD: usize;

    /// Decode whole words from `data` (its length is a multiple of `WORD`), appending events to
    /// `out` while `out.len() + MAX_PER_WORD <= limit`. Returns the bytes consumed.
    #[inline]
    fn decode(
        &mut self,
        data: &[u8],
        out: &mut EventBatch,
        limit: usize,
        triggers: &mut Vec<Trigger>,
        stats: &mut DecodeStats,
    ) -> usize {
        self.decode_words(data, Out { events: Columns::new(out, limit), triggers, stats })
    }

    /// The format's part of [`WordDecoder::decode`], with the event columns reserved up to the
    /// limit: the same contract (stop before a word whose events might not fit).
    fn decode_words(&mut self, data: &[u8], out: Out<'_>) -> usize;
}

/// The [`WordDecoder`] of a decoder that takes one `$bytes`-byte word at a time (DAT, EVT 2.0,
/// EVT 2.1) through its inherent `fn word(&mut self, w: [u8; $bytes], out: &mut Out<'_>)`,
/// which may emit up to `$max_per_word` events.
macro_rules! word_at_a_time {
    ($decoder:ty, $bytes:literal, $unit:literal, $max_per_word:literal) => {
        impl crate::formats::stream::WordDecoder for $decoder {
            const WORD: usize = $bytes;
            const UNIT: &'static str = $unit;
            const MAX_PER_WORD: usize = $max_per_word;

            fn decode_words(&mut self, data: &[u8], out: crate::formats::stream::Out<'_>) -> usize {
                out.each_word::<$bytes>(data, $max_per_word, |out, w| self.word(w, out))
            }
        }
    };
}
pub(crate) use word_at_a_time;

/// Where a decoder's words go: the event columns (room reserved up to the caller's limit), the
/// triggers, the counters.
pub struct Out<'a> {
    pub events: Columns<'a>,
    pub triggers: &'a mut Vec<Trigger>,
    pub stats: &'a mut DecodeStats,
}

impl Out<'_> {
    /// The loop of the decoders that take one word at a time (DAT, EVT 2.0, EVT 2.1): hand
    /// each whole `N`-byte word of `data` to `word`, in order, while `max_per_word` more events
    /// fit. Returns the bytes consumed.
    #[inline(always)]
    pub fn each_word<const N: usize>(
        mut self,
        data: &[u8],
        max_per_word: usize,
        mut word: impl FnMut(&mut Self, [u8; N]),
    ) -> usize {
        let (words, _) = data.as_chunks::<N>();
        let mut used = 0;
        for &w in words {
            if !self.events.room(max_per_word) {
                break;
            }
            used += N;
            word(&mut self, w);
        }
        used
    }
}

/// A reader of one word-based format over `R`.
pub struct WordReader<D: WordDecoder, R: Read + Seek + Send> {
    path: PathBuf,
    geometry: Geometry,
    r: R,
    /// Byte offset of the first payload byte (after the header and any preamble).
    payload_start: u64,
    buf: Vec<u8>,
    /// Unconsumed bytes are `buf[start..end]`; `buf_offset` is the file offset of `buf[0]`.
    start: usize,
    end: usize,
    buf_offset: u64,
    eof: bool,
    initial: D,
    decoder: D,
    triggers: Vec<Trigger>,
    stats: DecodeStats,
    /// Events decoded but not yet handed out (small `max`, or range filtering).
    spill: EventBatch,
    index: Option<TimeIndex<D>>,
    range: Option<Range>,
    /// An error met after some events of a batch were decoded: those events are handed out
    /// first, the error on the next call.
    deferred: Option<Error>,
}

#[derive(Clone, Copy, Debug)]
struct Range {
    t0: i64,
    t1: i64,
    done: bool,
}

impl<D: WordDecoder, R: Read + Seek + Send> WordReader<D, R> {
    /// `r` must be positioned anywhere; reading starts at `payload_start`.
    pub fn new(
        path: &Path,
        mut r: R,
        payload_start: u64,
        geometry: Geometry,
        decoder: D,
    ) -> Result<Self> {
        r.seek(SeekFrom::Start(payload_start))
            .map_err(|e| Error::read(path, e))?;
        Ok(WordReader {
            path: path.to_path_buf(),
            geometry,
            r,
            payload_start,
            buf: vec![0; READ_CHUNK],
            start: 0,
            end: 0,
            buf_offset: payload_start,
            eof: false,
            initial: decoder.clone(),
            decoder,
            triggers: Vec::new(),
            stats: DecodeStats::default(),
            spill: EventBatch::default(),
            index: None,
            range: None,
            deferred: None,
        })
    }

    /// File offset of the next unconsumed byte.
    pub fn offset(&self) -> u64 {
        self.buf_offset + self.start as u64
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Make at least one whole word available unless the stream is over. Returns the number of
    /// whole-word bytes available (0 at the end). A trailing partial word is a corrupt-data
    /// error at its offset.
    fn fill(&mut self) -> Result<usize> {
        let avail = self.end - self.start;
        if avail >= D::WORD {
            return Ok(avail - avail % D::WORD);
        }
        if self.eof {
            if avail > 0 {
                return Err(Error::Truncated {
                    path: self.path.clone(),
                    offset: self.offset(),
                    unit: D::UNIT,
                    stray: avail as u64,
                });
            }
            return Ok(0);
        }
        self.buf.copy_within(self.start..self.end, 0);
        self.buf_offset += self.start as u64;
        self.start = 0;
        self.end = avail;
        while self.end < self.buf.len() {
            match self.r.read(&mut self.buf[self.end..]) {
                Ok(0) => {
                    self.eof = true;
                    break;
                }
                Ok(n) => self.end += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(Error::read(&self.path, e)),
            }
            // One successful read is enough; the buffer refills again when drained.
            if self.end - self.start >= D::WORD {
                break;
            }
        }
        self.fill()
    }

    /// Decode into `out` until it holds `limit - MAX_PER_WORD` or more events or the stream ends.
    /// Returns false when the stream is exhausted (nothing more will come).
    fn decode_into(&mut self, out: &mut EventBatch, limit: usize) -> Result<bool> {
        if let Some(e) = self.deferred.take() {
            return Err(e);
        }
        while out.len() + D::MAX_PER_WORD <= limit {
            let avail = match self.fill() {
                Ok(n) => n,
                Err(e) if !out.is_empty() => {
                    self.deferred = Some(e);
                    return Ok(false);
                }
                Err(e) => return Err(e),
            };
            if avail == 0 {
                return Ok(false);
            }
            if let Some(range) = &mut self.range {
                if let Some(ix) = &self.index {
                    if ix.nothing_before_after(self.buf_offset + self.start as u64, range.t1) {
                        range.done = true;
                        return Ok(false);
                    }
                }
            }
            let data = &self.buf[self.start..self.start + avail];
            let used = self.decoder.decode(
                data,
                out,
                limit,
                &mut self.triggers,
                &mut self.stats,
            );
            self.start += used;
            if used == 0 {
                // No room for one more word's events (cannot happen with reserved capacity;
                // guards against spinning).
                return Ok(true);
            }
            if self.triggers.len() >= TRIGGER_BACKLOG {
                return Ok(true);
            }
        }
        Ok(true)
    }

    /// Rewind to `offset` with decoder state `d` (a checkpoint).
    fn restore(&mut self, offset: u64, d: D) -> Result<()> {
        self.r
            .seek(SeekFrom::Start(offset))
            .map_err(|e| Error::read(&self.path, e))?;
        self.buf_offset = offset;
        self.start = 0;
        self.end = 0;
        self.eof = false;
        self.decoder = d;
        self.spill.clear();
        self.deferred = None;
        Ok(())
    }

    /// Build (once) the coarse time index: one pass over the whole file, a checkpoint every
    /// [`DEFAULT_BATCH`] events. Restores the current position afterwards.
    pub fn time_index(&mut self) -> Result<&TimeIndex<D>> {
        if self.index.is_none() {
            let saved_offset = self.offset();
            let saved = self.decoder.clone();
            let saved_spill = std::mem::take(&mut self.spill);
            let saved_range = self.range.take();
            let saved_stats = self.stats;
            let saved_triggers = self.triggers.len();
            self.restore(self.payload_start, self.initial.clone())?;
            let mut entries = Vec::new();
            let mut batch = EventBatch::with_capacity(DEFAULT_BATCH);
            let mut max_before = i64::MIN;
            loop {
                let offset = self.offset();
                let decoder = self.decoder.clone();
                batch.clear();
                let more = match self.decode_into(&mut batch, DEFAULT_BATCH) {
                    // A truncated file is indexed up to its last whole word; reading the range
                    // that reaches the cut reports it again (as damage, `formats::validate`).
                    Err(Error::Truncated { .. }) => false,
                    other => other?,
                };
                let (mut lo, mut hi) = (i64::MAX, i64::MIN);
                for &t in &batch.t {
                    lo = lo.min(t);
                    hi = hi.max(t);
                }
                entries.push(IndexEntry {
                    offset,
                    decoder,
                    max_t_before: max_before,
                    min_t: lo,
                    max_t: hi,
                    events: batch.len() as u64,
                });
                max_before = max_before.max(hi);
                match self.deferred.take() {
                    Some(Error::Truncated { .. }) => break,
                    Some(e) => return Err(e),
                    None => {}
                }
                if !more {
                    break;
                }
            }
            self.triggers.truncate(saved_triggers);
            self.stats = saved_stats;
            self.index = Some(TimeIndex::new(entries));
            self.restore(saved_offset, saved)?;
            self.spill = saved_spill;
            self.range = saved_range;
        }
        // Just built or already present.
        self.index
            .as_ref()
            .ok_or_else(|| Error::Runtime("time index missing after build".into()))
    }

    /// Restrict the stream to events with `t0 <= t < t1` (after the time shift) and position it
    /// at the last index checkpoint before which every event is earlier than `t0`. The following
    /// `next_batch` calls yield exactly the events of the range in file order, then `false`.
    /// Builds the index on first use (one pass over the file).
    pub fn seek_range(&mut self, t0: i64, t1: i64) -> Result<()> {
        self.time_index()?;
        let (offset, d) = match &self.index {
            Some(ix) => ix.checkpoint_for(t0),
            None => (self.payload_start, self.initial.clone()),
        };
        self.restore(offset, d)?;
        self.triggers.clear();
        self.range = Some(Range {
            t0,
            t1,
            done: t1 <= t0,
        });
        Ok(())
    }

    /// Back to streaming the whole file from its start.
    pub fn rewind(&mut self) -> Result<()> {
        self.range = None;
        self.triggers.clear();
        self.restore(self.payload_start, self.initial.clone())
    }

    fn next_filtered(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool> {
        loop {
            let take = (max - batch.len()).min(self.spill.len());
            if take > 0 {
                batch.t.extend_from_slice(&self.spill.t[..take]);
                batch.x.extend_from_slice(&self.spill.x[..take]);
                batch.y.extend_from_slice(&self.spill.y[..take]);
                batch.p.extend_from_slice(&self.spill.p[..take]);
                self.spill.drain_front(take);
            }
            if batch.len() >= max {
                return Ok(true);
            }
            let Some(range) = self.range else {
                return Ok(!batch.is_empty());
            };
            if range.done {
                return Ok(!batch.is_empty());
            }
            if (self.deferred.is_some() && !batch.is_empty()) || self.triggers.len() >= TRIGGER_BACKLOG {
                return Ok(true);
            }
            let mut scratch = std::mem::take(&mut self.spill);
            let more = self.decode_into(&mut scratch, DEFAULT_BATCH)?;
            // Keep only in-range events, in order.
            let mut k = 0;
            for i in 0..scratch.len() {
                let t = scratch.t[i];
                if t >= range.t0 && t < range.t1 {
                    scratch.t[k] = t;
                    scratch.x[k] = scratch.x[i];
                    scratch.y[k] = scratch.y[i];
                    scratch.p[k] = scratch.p[i];
                    k += 1;
                }
            }
            scratch.truncate(k);
            self.spill = scratch;
            if !more && self.deferred.is_none() {
                if let Some(r) = &mut self.range {
                    r.done = true;
                }
            }
        }
    }
}

impl<D: WordDecoder, R: Read + Seek + Send> EventSource for WordReader<D, R> {
    fn geometry(&self) -> Geometry {
        self.geometry
    }

    fn next_batch(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool> {
        batch.clear();
        let max = max.max(1);
        if self.range.is_some() {
            return self.next_filtered(batch, max);
        }
        if self.spill.is_empty() && max >= 4 * D::MAX_PER_WORD {
            let more = self.decode_into(batch, max)?;
            return Ok(more || !batch.is_empty());
        }
        // Small batches: decode a normal batch aside and hand it out piecewise.
        let mut more = true;
        if self.spill.is_empty() {
            let mut spill = std::mem::take(&mut self.spill);
            more = self.decode_into(&mut spill, 4096)?;
            self.spill = spill;
        }
        let take = max.min(self.spill.len());
        batch.t.extend_from_slice(&self.spill.t[..take]);
        batch.x.extend_from_slice(&self.spill.x[..take]);
        batch.y.extend_from_slice(&self.spill.y[..take]);
        batch.p.extend_from_slice(&self.spill.p[..take]);
        self.spill.drain_front(take);
        Ok(more || !batch.is_empty())
    }

    fn take_triggers(&mut self) -> Vec<Trigger> {
        std::mem::take(&mut self.triggers)
    }

    fn stats(&self) -> DecodeStats {
        self.stats
    }
}

/// Append-only columns with capacity reserved up front, so the decoders' hot loops write
/// without per-push capacity checks on the `Vec`s.
///
/// Sound by construction: the only way to lengthen the columns is [`Columns::push`] (or
/// [`Columns::push_unchecked`], whose caller promises room), each of which writes the slot
/// before counting it, so `Drop` never declares an unwritten slot initialised. There is no
/// way from safe code to set the length directly:
///
/// ```compile_fail
/// // Would expose four uninitialised events (the soundness hole of earlier versions).
/// let mut b = rotorcast::events::EventBatch::default();
/// rotorcast::formats::stream::Columns::new(&mut b, 4).set_len(4);
/// ```
///
/// ```
/// let mut b = rotorcast::events::EventBatch::default();
/// let mut c = rotorcast::formats::stream::Columns::new(&mut b, 4);
/// c.push(7, 1, 2, 1);
/// drop(c);
/// assert_eq!(b.t, [7]);
/// ```
pub struct Columns<'a> {
    out: &'a mut EventBatch,
    // Cached column pointers: the hot loops keep them in registers instead of reloading the
    // `Vec` headers after every store. Valid while `out` is borrowed (nothing reallocates).
    t: *mut i64,
    x: *mut u16,
    y: *mut u16,
    p: *mut u8,
    n: usize,
    limit: usize,
}

impl<'a> Columns<'a> {
    pub fn new(out: &'a mut EventBatch, limit: usize) -> Self {
        let n = out.len();
        // Columns of unequal length (a caller's bug) are cut to the shortest, so that every
        // slot below `n` is initialised in all four.
        let n = n.min(out.x.len()).min(out.y.len()).min(out.p.len());
        out.truncate(n);
        let extra = limit.saturating_sub(n);
        out.t.reserve(extra);
        out.x.reserve(extra);
        out.y.reserve(extra);
        out.p.reserve(extra);
        let limit = limit
            .max(n)
            .min(out.t.capacity())
            .min(out.x.capacity())
            .min(out.y.capacity())
            .min(out.p.capacity());
        Columns {
            t: out.t.as_mut_ptr(),
            x: out.x.as_mut_ptr(),
            y: out.y.as_mut_ptr(),
            p: out.p.as_mut_ptr(),
            out,
            n,
            limit,
        }
    }

    /// True when `k` more events fit.
    #[inline(always)]
    pub fn room(&self, k: usize) -> bool {
        self.n + k <= self.limit
    }

    /// Slots still free (`limit - len`).
    #[inline(always)]
    pub fn spare(&self) -> usize {
        self.limit - self.n
    }

    /// Write one event; a push past the limit is skipped (debug builds assert).
    #[inline(always)]
    pub fn push(&mut self, t: i64, x: u16, y: u16, p: u8) {
        debug_assert!(self.n < self.limit);
        if self.n < self.limit {
            // SAFETY: n < limit <= capacity of every column.
            unsafe { self.write(t, x, y, p) }
        }
    }

    /// Write one event without the limit check, for hot loops that check room once per word.
    ///
    /// # Safety
    /// The caller guarantees `self.len() < limit`, e.g. through `room(k)` before `k` pushes.
    #[inline(always)]
    pub unsafe fn push_unchecked(&mut self, t: i64, x: u16, y: u16, p: u8) {
        debug_assert!(self.n < self.limit);
        // SAFETY: the caller guarantees `n < limit`, which is all `write` requires.
        unsafe { self.write(t, x, y, p) }
    }

    /// # Safety
    /// `self.n < self.limit`.
    #[inline(always)]
    unsafe fn write(&mut self, t: i64, x: u16, y: u16, p: u8) {
        // SAFETY: n < limit <= capacity of every column, so each slot is inside its
        // allocation; the slot is written before `n` counts it.
        unsafe {
            self.t.add(self.n).write(t);
            self.x.add(self.n).write(x);
            self.y.add(self.n).write(y);
            self.p.add(self.n).write(p);
        }
        self.n += 1;
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
}

impl Drop for Columns<'_> {
    fn drop(&mut self) {
        // SAFETY: n <= limit <= capacity of every column (nothing reallocated them: `out` stays
        // borrowed), and every slot below n was initialised before `new` (which cut the columns
        // to their common length) or written by `write` before n counted it.
        unsafe {
            self.out.t.set_len(self.n);
            self.out.x.set_len(self.n);
            self.out.y.set_len(self.n);
            self.out.p.set_len(self.n);
        }
    }
}

#[cfg(test)]
mod columns_tests {
    use super::*;

    #[test]
    fn dropping_unwritten_columns_adds_nothing() {
        let mut b = EventBatch::default();
        drop(Columns::new(&mut b, 4));
        assert!(b.is_empty());
        assert!(b.t.capacity() >= 4);
    }

    #[test]
    fn pushes_append_after_existing_events_and_stop_at_the_limit() {
        let mut b: EventBatch = [crate::events::Event { t: 1, x: 2, y: 3, p: 1 }].into_iter().collect();
        let mut c = Columns::new(&mut b, 3);
        assert_eq!(c.len(), 1);
        assert!(c.room(2) && !c.room(3));
        c.push(4, 5, 6, 0);
        // SAFETY: len 2 < limit 3.
        unsafe { c.push_unchecked(7, 8, 9, 1) };
        assert!(!c.room(1));
        drop(c);
        assert_eq!(b.t, [1, 4, 7]);
        assert_eq!(b.x, [2, 5, 8]);
        assert_eq!(b.y, [3, 6, 9]);
        assert_eq!(b.p, [1, 0, 1]);
    }

    /// Every decoder writes through `Columns` (EVT 3.0 through `push_unchecked`); small enough
    /// to run under Miri.
    #[test]
    fn every_format_round_trips_through_columns() {
        use crate::events::{Event, Geometry};
        use crate::formats::{encode_to_vec, open_bytes, Format, OpenOptions};
        let events: EventBatch = (0..300u16)
            .map(|i| Event { t: 10 + i as i64 * 7, x: (i * 13) % 640, y: (i * 7) % 480, p: (i % 2) as u8 })
            .collect();
        for format in [Format::Evt3, Format::Evt2, Format::Evt21, Format::Evt21Legacy, Format::Dat] {
            let bytes = encode_to_vec(format, Geometry::GEN3, &events, &[]).unwrap();
            let name = if format == Format::Dat { "t.dat" } else { "t.raw" };
            let opts = OpenOptions { time_shift: false, ..OpenOptions::default() };
            let mut src = open_bytes(std::path::Path::new(name), bytes, &opts).unwrap();
            let mut got = EventBatch::default();
            let mut b = EventBatch::default();
            // Small batches: the limit check runs on many calls.
            while src.next_batch(&mut b, 64).unwrap() {
                got.extend_from(&b);
            }
            assert_eq!(got, events, "{format}");
            assert!(!src.damage().unwrap().is_damaged(), "{format}");
        }
    }

    #[test]
    fn unequal_columns_are_cut_to_the_shortest_before_writing() {
        let mut b = EventBatch::default();
        b.t.extend([1, 2, 3]);
        b.x.extend([1, 2]);
        b.y.extend([1, 2, 3]);
        b.p.extend([1, 2, 3]);
        let mut c = Columns::new(&mut b, 4);
        c.push(9, 9, 9, 1);
        drop(c);
        assert_eq!(b.t, [1, 2, 9]);
        assert_eq!(b.x, [1, 2, 9]);
    }
}
