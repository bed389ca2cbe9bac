//! The streaming machinery every word-based format shares: a fixed-size read buffer over any
//! `Read + Seek` (a file, or a `Cursor` over bytes in tests), a per-format [`WordDecoder`] that
//! turns whole words into events, exact `max`-sized batches, and time-range seeking through a
//! [`super::index::TimeIndex`].
//!
//! Why a read buffer and not a memory map: pages of a mapped file count towards the process's
//! resident set while they stay mapped, so a 1 GB recording read through a map shows ~1 GB RSS.
//! Reading 1 MiB at a time keeps the peak memory of a decode constant; the copy costs far less
//! than decoding.

pub use super::columns::Columns;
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
        r.seek(SeekFrom::Start(payload_start)).map_err(|e| Error::read(path, e))?;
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
            let used = self.decoder.decode(data, out, limit, &mut self.triggers, &mut self.stats);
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
        self.r.seek(SeekFrom::Start(offset)).map_err(|e| Error::read(&self.path, e))?;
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
        self.index.as_ref().ok_or_else(|| Error::Runtime("time index missing after build".into()))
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
        self.range = Some(Range { t0, t1, done: t1 <= t0 });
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
            if (self.deferred.is_some() && !batch.is_empty())
                || self.triggers.len() >= TRIGGER_BACKLOG
            {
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
