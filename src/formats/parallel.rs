//! Parallel decoding of one word-based file (EVT 3.0, EVT 2.0, EVT 2.1, DAT) with exactly the
//! sequential decoder's events, order, times, triggers, counters and errors.
//!
//! Each round reads a fixed number of bytes (`chunk_bytes × chunks`, whole words) and splits
//! them into chunks. The decoder state at every chunk start is found without decoding: a
//! cheap parallel pass computes each chunk's [`SplitDecoder::Summary`] (what its words do to the
//! state: last TIME_HIGH and the wraps among its TIME_HIGHs, last TIME_LOW, last ADDR_Y, vector
//! base …), and a sequential pass over the summaries (one step per chunk) carries the state
//! from chunk to chunk, so 24-bit (EVT3) or 28-bit (EVT2) time-base wraps across chunks resolve
//! exactly. Then every chunk is decoded on its own thread by the same `decode` the sequential
//! reader runs, from its exact start state; results are handed out in file order.
//!
//! A stream that has not started yet (no TIME_HIGH seen: words are skipped until one comes)
//! cannot be carried by a summary, so chunks are decoded serially until it has started.
//!
//! Memory: one round's bytes (`chunk_bytes × chunks`, 1 MiB by default) and its decoded events
//! (at most `MAX_PER_WORD` per word, 13 bytes each), whatever the file size.

use super::stream::{WordDecoder, TRIGGER_BACKLOG};
use crate::error::{Error, Result};
use crate::events::{DecodeStats, EventBatch, EventSource, Geometry, Trigger};
use rayon::prelude::*;
use std::collections::VecDeque;
use std::io::Read;
use std::path::{Path, PathBuf};

/// A word decoder whose state after a run of words can be computed from a state-free summary
/// of those words.
pub trait SplitDecoder: WordDecoder {
    type Summary: Send + Sync;
    /// What decoding `data` (whole words) does to the state, computed without the state.
    fn summarize(data: &[u8]) -> Self::Summary;
    /// Whether [`SplitDecoder::advance`] is exact from this state (EVT: a TIME_HIGH was seen).
    fn can_advance(&self) -> bool;
    /// Become the state that decoding the summarised words from this state leaves.
    fn advance(&mut self, s: &Self::Summary);
}

/// Bytes per chunk by default: large enough that a chunk's fixed cost (a task, a summary) is
/// small, small enough that a round on many threads stays ~1 MiB.
pub const CHUNK_BYTES: usize = 128 << 10;

/// One chunk's decoded output.
#[derive(Default)]
struct Decoded {
    events: EventBatch,
    triggers: Vec<Trigger>,
    stats: DecodeStats,
    /// File byte range the chunk's words came from (for the damage checks' byte offsets).
    bytes: (u64, u64),
}

/// Decode all of `data` (whole words) from `d` into `out` (a recycled chunk: its buffers are
/// reused, so a round does not page-fault fresh memory), as the sequential reader would.
fn decode_chunk<D: WordDecoder>(d: &mut D, data: &[u8], mut out: Decoded) -> Decoded {
    out.events.clear();
    out.triggers.clear();
    out.stats = DecodeStats::default();
    let mut rest = data;
    while !rest.is_empty() {
        // Room for at least a quarter of the remaining words' events; Vec growth is amortised.
        let limit = out.events.len() + (rest.len() / D::WORD / 4).max(4096) + D::MAX_PER_WORD;
        let used = d.decode(rest, &mut out.events, limit, &mut out.triggers, &mut out.stats);
        rest = &rest[used..];
    }
    out
}

/// A parallel reader of one word-based format over any `Read` (a file, a `Cursor`).
pub struct ParallelReader<D: SplitDecoder, R: Read + Send> {
    path: PathBuf,
    geometry: Geometry,
    r: R,
    /// File offset of the next byte to read.
    offset: u64,
    eof: bool,
    decoder: D,
    chunk_bytes: usize,
    chunks: usize,
    buf: Vec<u8>,
    ready: VecDeque<Decoded>,
    /// Handed-out chunks whose buffers the next round reuses.
    spare: Vec<Decoded>,
    /// The chunk being handed out and the position in it.
    cur: Decoded,
    pos: usize,
    triggers: Vec<Trigger>,
    stats: DecodeStats,
    /// An error met after some events: handed out once every event before it is.
    deferred: Option<Error>,
}

impl<D: SplitDecoder, R: Read + Send> ParallelReader<D, R> {
    /// `r` must be positioned at the first payload byte, which is at file offset
    /// `payload_start`. `chunk_bytes` is rounded to whole words; a round decodes
    /// `chunks` chunks (0: twice the rayon threads, at most 8).
    pub fn new(
        path: &Path,
        r: R,
        payload_start: u64,
        geometry: Geometry,
        decoder: D,
        chunk_bytes: usize,
        chunks: usize,
    ) -> Self {
        let chunk_bytes = (chunk_bytes / D::WORD).max(1) * D::WORD;
        let chunks = if chunks == 0 { (2 * rayon::current_num_threads()).clamp(2, 8) } else { chunks };
        ParallelReader {
            path: path.to_path_buf(),
            geometry,
            r,
            offset: payload_start,
            eof: false,
            decoder,
            chunk_bytes,
            chunks,
            buf: Vec::new(),
            ready: VecDeque::new(),
            spare: Vec::new(),
            cur: Decoded::default(),
            pos: 0,
            triggers: Vec::new(),
            stats: DecodeStats::default(),
            deferred: None,
        }
    }

    /// Read and decode the next round into `ready`.
    fn round(&mut self) {
        let want = self.chunk_bytes * self.chunks;
        self.buf.resize(want, 0);
        let mut got = 0;
        while got < want {
            match self.r.read(&mut self.buf[got..]) {
                Ok(0) => {
                    self.eof = true;
                    break;
                }
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.eof = true;
                    self.deferred = Some(Error::read(&self.path, e));
                    break;
                }
            }
        }
        let whole = got - got % D::WORD;
        if self.deferred.is_none() && whole < got {
            // Only at the end of the file (reads fill the buffer otherwise): the same error,
            // at the same offset, as the sequential reader.
            let stray = got - whole;
            self.deferred = Some(Error::corrupt(
                &self.path,
                self.offset + whole as u64,
                format!(
                    "file ends inside a {}-byte word ({stray} stray bytes; truncated file?)",
                    D::WORD
                ),
            ));
        }
        let base = self.offset;
        self.offset += whole as u64;
        let chunks: Vec<&[u8]> = self.buf[..whole].chunks(self.chunk_bytes).collect();
        let cb = self.chunk_bytes as u64;
        let range = |i: usize| (base + i as u64 * cb, (base + (i as u64 + 1) * cb).min(base + whole as u64));
        let mut first = 0;
        // Not started yet (a summary cannot carry the state), or one thread (the summary pass
        // would only add work): decode serially.
        let serial = rayon::current_num_threads() == 1;
        while first < chunks.len() && (serial || !self.decoder.can_advance()) {
            let mut out = decode_chunk(&mut self.decoder, chunks[first], self.spare.pop().unwrap_or_default());
            out.bytes = range(first);
            self.ready.push_back(out);
            first += 1;
        }
        let rest = &chunks[first..];
        if rest.is_empty() {
            return;
        }
        let sums: Vec<D::Summary> = rest[..rest.len() - 1].par_iter().map(|c| D::summarize(c)).collect();
        let mut starts = Vec::with_capacity(rest.len());
        let mut d = self.decoder.clone();
        for s in &sums {
            starts.push(d.clone());
            d.advance(s);
        }
        starts.push(d);
        let bufs: Vec<Decoded> = (0..rest.len()).map(|_| self.spare.pop().unwrap_or_default()).collect();
        let decoded: Vec<(Decoded, D)> = rest
            .par_iter()
            .zip(starts)
            .zip(bufs)
            .with_max_len(1)
            .map(|((c, mut d), buf)| (decode_chunk(&mut d, c, buf), d))
            .collect();
        for (k, (mut out, d)) in decoded.into_iter().enumerate() {
            out.bytes = range(first + k);
            self.ready.push_back(out);
            // The last chunk's end state is the next round's start (decoded, so exact).
            self.decoder = d;
        }
    }

    /// The next chunk to hand out, if any; `false` once everything is out.
    fn next_chunk(&mut self) -> bool {
        loop {
            if let Some(c) = self.ready.pop_front() {
                self.stats.unknown_words += c.stats.unknown_words;
                self.stats.invalid_words += c.stats.invalid_words;
                self.stats.out_of_sensor += c.stats.out_of_sensor;
                self.stats.time_wraps += c.stats.time_wraps;
                self.triggers.extend_from_slice(&c.triggers);
                let done = std::mem::replace(&mut self.cur, c);
                self.spare.push(done);
                self.pos = 0;
                return true;
            }
            if self.eof {
                return false;
            }
            self.round();
        }
    }
}

impl<D: SplitDecoder, R: Read + Send> EventSource for ParallelReader<D, R> {
    fn geometry(&self) -> Geometry {
        self.geometry
    }

    fn next_batch(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool> {
        batch.clear();
        let max = max.max(1);
        let mut loaded = false;
        loop {
            let c = &self.cur.events;
            let take = (c.len() - self.pos).min(max - batch.len());
            if take > 0 {
                let r = self.pos..self.pos + take;
                batch.t.extend_from_slice(&c.t[r.clone()]);
                batch.x.extend_from_slice(&c.x[r.clone()]);
                batch.y.extend_from_slice(&c.y[r.clone()]);
                batch.p.extend_from_slice(&c.p[r]);
                self.pos += take;
            }
            if batch.len() >= max {
                return Ok(true);
            }
            // A consumer that does not drain triggers must not make them pile up (as the
            // sequential reader: the batch may then be short or empty while the stream goes on).
            // Each call still moves on by at least one chunk.
            if loaded && self.triggers.len() >= TRIGGER_BACKLOG {
                return Ok(true);
            }
            loaded = true;
            if !self.next_chunk() {
                if !batch.is_empty() {
                    return Ok(true);
                }
                return match self.deferred.take() {
                    Some(e) => Err(e),
                    None => Ok(false),
                };
            }
        }
    }

    fn take_triggers(&mut self) -> Vec<Trigger> {
        std::mem::take(&mut self.triggers)
    }

    fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Where the hand-out stands: interpolated inside the current chunk by events handed out.
    fn byte_offset(&self) -> Option<u64> {
        let (a, b) = self.cur.bytes;
        let n = self.cur.events.len().max(1) as u64;
        Some(a + (b - a) * self.pos.min(n as usize) as u64 / n)
    }
}
