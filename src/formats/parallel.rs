//! Parallel decoding of one word-based file (EVT 3.0, EVT 2.0, EVT 2.1, DAT) with exactly the
//! sequential decoder's events, order, times, triggers, counters and errors.
//!
//! Each round reads a fixed number of bytes (`chunk_bytes × chunks`, whole words) and splits
//! them into chunks. The decoder state at every chunk start is found without decoding: a
//! cheap parallel pass computes each chunk's [`SplitDecoder::Summary`] (what its words do to the
//! state: last TIME_HIGH and the wraps among its TIME_HIGHs, last TIME_LOW, last ADDR_Y, vector
//! base …), and a sequential pass over the summaries (one step per chunk) carries the state
//! from chunk to chunk, so 24-bit (EVT3) or 28-bit (EVT2) time-base wraps across chunks resolve
//! exactly. Then every chunk is decoded by a task on the rayon pool, by the same `decode` the
//! sequential reader runs, from its exact start state; results are handed out in file order.
//! The next round is read and its tasks started while the current one is handed out, so
//! decoding runs ahead of the consumer on whichever threads are free (a consumer that needs a
//! chunk no task has started decodes it itself; while a task decodes the chunk it needs, it
//! decodes a later one, and sleeps only when none is left): the job builder and the decoder
//! share the cores instead of taking turns.
//!
//! A stream that has not started yet (no TIME_HIGH seen: words are skipped until one comes)
//! cannot be carried by a summary, so chunks are decoded serially until it has started.
//!
//! Memory: at most two rounds' bytes (`chunk_bytes × chunks`, up to 1 MiB each by default) and
//! their decoded events (at most `MAX_PER_WORD` per word, 13 bytes each), plus the chunk being
//! handed out, whatever the file size.

use super::stream::{WordDecoder, TRIGGER_BACKLOG};
use crate::error::{Error, Result};
use crate::events::{DecodeStats, EventBatch, EventSource, Geometry, Trigger};
use rayon::prelude::*;
use std::collections::VecDeque;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};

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
/// small, small enough that a thread that comes free (from job building) finds a chunk to
/// decode soon and a join waiting on it is not held long (≈ 7 k events, ≈ 0.1 ms); a round of
/// 8 chunks per thread stays within 256 KiB – 1 MiB.
pub const CHUNK_BYTES: usize = 32 << 10;

/// One chunk: its words as read, then its decoded output.
#[derive(Default)]
struct Decoded {
    /// The chunk's bytes (whole words), kept with the chunk so that its decoding can run on
    /// the pool after the reader has moved on.
    words: Vec<u8>,
    events: EventBatch,
    triggers: Vec<Trigger>,
    stats: DecodeStats,
    /// File byte range the chunk's words came from (for the damage checks' byte offsets).
    bytes: (u64, u64),
}

/// Decode all of the chunk's words from `d` into its buffers (recycled: reused, so a round
/// does not page-fault fresh memory), as the sequential reader would.
fn decode_chunk<D: WordDecoder>(d: &mut D, mut out: Decoded) -> Decoded {
    out.events.clear();
    out.triggers.clear();
    out.stats = DecodeStats::default();
    let words = std::mem::take(&mut out.words);
    let mut rest = &words[..];
    while !rest.is_empty() {
        // Room for at least a quarter of the remaining words' events; Vec growth is amortised.
        let limit = out.events.len() + (rest.len() / D::WORD / 4).max(4096) + D::MAX_PER_WORD;
        let used = d.decode(rest, &mut out.events, limit, &mut out.triggers, &mut out.stats);
        rest = &rest[used..];
    }
    out.words = words;
    out
}

/// A decoded chunk, or the file byte range of a chunk whose decoding panicked (a bug, handed
/// out as an error instead of taking the process down from a pool task).
type SlotOut = std::result::Result<Decoded, (u64, u64)>;

/// Where a chunk read ahead stands.
enum SlotState<D> {
    /// Not started: its start state and words, for whichever thread claims it first (a pool
    /// task; the reader when it needs the chunk before any task has started it, or decoding
    /// it ahead while a task decodes the chunk it needs).
    Waiting(D, Decoded),
    /// Taken by a thread (a pool task or the reader) that is decoding it or has handed it out.
    Claimed,
    Done(SlotOut),
}

/// A chunk on its way to being handed out.
struct Slot<D> {
    state: Mutex<SlotState<D>>,
    filled: Condvar,
}

impl<D: WordDecoder> Slot<D> {
    fn new(state: SlotState<D>) -> Arc<Slot<D>> {
        Arc::new(Slot { state: Mutex::new(state), filled: Condvar::new() })
    }

    fn lock(&self) -> MutexGuard<'_, SlotState<D>> {
        // Nothing panics while holding the lock; take the state as it is.
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The chunk to decode, if no thread has claimed it yet.
    fn claim(&self) -> Option<(D, Decoded)> {
        let mut state = self.lock();
        match std::mem::replace(&mut *state, SlotState::Claimed) {
            SlotState::Waiting(d, c) => Some((d, c)),
            other => {
                *state = other;
                None
            }
        }
    }

    /// Decode the claimed chunk, catching a panic.
    fn decode(mut d: D, c: Decoded) -> SlotOut {
        let bytes = c.bytes;
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| decode_chunk(&mut d, c)))
            .map_err(|_| bytes)
    }

    /// Decode the chunk unless another thread already took it (a pool task's body, and what
    /// the reader does with a later chunk while the one it needs is being decoded).
    fn run(&self) -> bool {
        let Some((d, c)) = self.claim() else { return false };
        let out = Self::decode(d, c);
        *self.lock() = SlotState::Done(out);
        self.filled.notify_all();
        true
    }

    /// The result, if the chunk is done (the slot is left claimed: it has been handed out).
    fn take_done(state: &mut SlotState<D>) -> Option<SlotOut> {
        match std::mem::replace(state, SlotState::Claimed) {
            SlotState::Done(out) => Some(out),
            other => {
                *state = other;
                None
            }
        }
    }

    /// The decoded chunk if it is ready, decoded on this thread if no task has started it
    /// (so the reader never waits behind chunks queued after the one it needs); `None` while
    /// a task is decoding it.
    fn poll(&self) -> Option<SlotOut> {
        if let Some((d, c)) = self.claim() {
            return Some(Self::decode(d, c));
        }
        Self::take_done(&mut self.lock())
    }

    /// The decoded chunk of a slot a task has claimed, waited for (that task is running, so
    /// this ends).
    fn wait(&self) -> SlotOut {
        let mut state = self.lock();
        loop {
            if let Some(out) = Self::take_done(&mut state) {
                return out;
            }
            state = self.filled.wait(state).unwrap_or_else(PoisonError::into_inner);
        }
    }
}

/// A parallel reader of one word-based format over any `Read` (a file, a `Cursor`).
pub struct ParallelReader<D: SplitDecoder, R: Read + Send> {
    path: PathBuf,
    geometry: Geometry,
    r: R,
    /// File offset of the next byte to read.
    offset: u64,
    eof: bool,
    /// The decoder state after the last chunk read (decoded or advanced by its summary).
    decoder: D,
    chunk_bytes: usize,
    chunks: usize,
    /// Chunks read, in file order, decoded or being decoded.
    ready: VecDeque<Arc<Slot<D>>>,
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
    /// `chunks` chunks (0: eight per rayon thread, 8 to 32).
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
        let chunks =
            if chunks == 0 { (8 * rayon::current_num_threads()).clamp(8, 32) } else { chunks };
        ParallelReader {
            path: path.to_path_buf(),
            geometry,
            r,
            offset: payload_start,
            eof: false,
            decoder,
            chunk_bytes,
            chunks,
            ready: VecDeque::new(),
            spare: Vec::new(),
            cur: Decoded::default(),
            pos: 0,
            triggers: Vec::new(),
            stats: DecodeStats::default(),
            deferred: None,
        }
    }

    /// Read the next round's bytes, a chunk at a time, into recycled chunks (whole words;
    /// stray bytes at the end of the file and read errors are deferred as the sequential
    /// reader reports them).
    fn read_round(&mut self) -> Vec<Decoded> {
        let mut round = Vec::with_capacity(self.chunks);
        let mut got = 0;
        while round.len() < self.chunks && !self.eof {
            let mut c = self.spare.pop().unwrap_or_default();
            c.words.clear();
            // Up to a chunk's bytes (interrupted reads retried); on an error the bytes read
            // before it are kept, and decoded before the error is handed out.
            match (&mut self.r).take(self.chunk_bytes as u64).read_to_end(&mut c.words) {
                Ok(n) => self.eof = n < self.chunk_bytes,
                Err(e) => {
                    self.eof = true;
                    self.deferred = Some(Error::read(&self.path, e));
                }
            }
            got += c.words.len();
            round.push(c);
        }
        let whole = got - got % D::WORD;
        if self.deferred.is_none() && whole < got {
            // Only at the end of the file (reads fill the chunks otherwise): the same error,
            // at the same offset, as the sequential reader.
            let stray = got - whole;
            self.deferred = Some(Error::Truncated {
                path: self.path.clone(),
                offset: self.offset + whole as u64,
                unit: D::UNIT,
                stray: stray as u64,
            });
        }
        // Every chunk but the last is full (whole words): the stray bytes are the last's.
        if let Some(last) = round.last_mut() {
            let keep = last.words.len() - (got - whole);
            last.words.truncate(keep);
        }
        while let Some(c) = round.pop_if(|c| c.words.is_empty()) {
            self.spare.push(c);
        }
        for c in &mut round {
            let len = c.words.len() as u64;
            c.bytes = (self.offset, self.offset + len);
            self.offset += len;
        }
        round
    }

    /// Read the next round and queue its chunks: decoded at once while the stream has not
    /// started (a summary cannot carry the state) or on one thread (the summary pass would
    /// only add work); otherwise each chunk's start state comes from the summaries of the
    /// chunks before it and the chunk is decoded by a task on the pool, so that decoding runs
    /// ahead of the hand-out on whichever threads are free.
    fn round(&mut self) {
        let round = self.read_round();
        let serial = rayon::current_num_threads() == 1;
        let mut rest = Vec::with_capacity(round.len());
        for c in round {
            // Once started, a stream stays started: the chunks left go to the pool.
            if rest.is_empty() && (serial || !self.decoder.can_advance()) {
                let out = decode_chunk(&mut self.decoder, c);
                self.ready.push_back(Slot::new(SlotState::Done(Ok(out))));
            } else {
                rest.push(c);
            }
        }
        let sums: Vec<D::Summary> = rest.par_iter().map(|c| D::summarize(&c.words)).collect();
        for (c, s) in rest.into_iter().zip(&sums) {
            let d = self.decoder.clone();
            self.decoder.advance(s);
            let slot = Slot::new(SlotState::Waiting(d, c));
            self.ready.push_back(slot.clone());
            // FIFO: free threads take the chunks in file order, the next one needed first.
            rayon::spawn_fifo(move || {
                slot.run();
            });
        }
    }

    /// The next chunk to hand out, if any; `false` once everything is out.
    fn next_chunk(&mut self) -> bool {
        loop {
            // Read ahead (when decoding runs on the pool): at most two rounds are queued.
            let ahead = rayon::current_num_threads() > 1 && self.ready.len() < self.chunks;
            if !self.eof && (self.ready.is_empty() || ahead) {
                self.round();
            }
            if let Some(slot) = self.ready.pop_front() {
                // While a task decodes the chunk needed next, decode a later one rather than
                // sleep (else on two threads the reader and that task take turns).
                let out = loop {
                    if let Some(out) = slot.poll() {
                        break out;
                    }
                    if !self.ready.iter().any(|later| later.run()) {
                        break slot.wait();
                    }
                };
                let c = match out {
                    Ok(c) => c,
                    Err((from, to)) => {
                        // Everything before this chunk is out; nothing after it is handed out.
                        self.eof = true;
                        self.ready.clear();
                        self.deferred = Some(Error::Runtime(format!(
                            "{}: decoding bytes {from}..{to} failed inside the decoder (a bug in rotorcast; please report it with this file)",
                            self.path.display()
                        )));
                        return false;
                    }
                };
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Event;
    use crate::formats::{evt3::Evt3Decoder, Format, TimeShift};
    use std::io::Cursor;

    /// An EVT 3.0 file of `n` events (rising times, pixels all over a Gen3 sensor) as the
    /// writer encodes it, and where its payload starts.
    fn evt3_file(n: usize) -> (Vec<u8>, u64) {
        let mut b = EventBatch::default();
        for i in 0..n {
            b.push(Event {
                t: i as i64 * 3,
                x: (i * 7 % 640) as u16,
                y: (i * 13 % 480) as u16,
                p: (i % 2) as u8,
            });
        }
        let bytes = crate::formats::encode_to_vec(Format::Evt3, Geometry::GEN3, &b, &[]).unwrap();
        let start = super::super::header::read_header(&mut Cursor::new(&bytes), Path::new("t.raw"))
            .unwrap()
            .len;
        (bytes, start)
    }

    /// On several threads the reader has the next round queued after its first batch (it reads
    /// ahead), never queues more than two rounds nor holds more than `2 × chunks` chunk buffers
    /// (the bound in docs/host.md), and its byte offset only moves forward, ending at the file's end.
    #[test]
    fn the_reader_reads_ahead_within_two_rounds_and_its_offset_ends_at_the_file_end() {
        let (bytes, start) = evt3_file(300_000);
        let chunks = 4;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        pool.install(|| {
            let mut file = Cursor::new(bytes.clone());
            file.set_position(start);
            let d = Evt3Decoder::new(Geometry::GEN3, TimeShift::None);
            let mut r = ParallelReader::new(
                Path::new("t.raw"),
                file,
                start,
                Geometry::GEN3,
                d,
                4096,
                chunks,
            );
            let mut b = EventBatch::default();
            let (mut n, mut batches, mut last) = (0, 0, 0);
            while r.next_batch(&mut b, 5000).unwrap() {
                if batches == 0 {
                    assert!(
                        r.ready.len() >= chunks,
                        "no round read ahead: {} queued",
                        r.ready.len()
                    );
                }
                assert!(r.ready.len() < 2 * chunks, "{} chunks queued", r.ready.len());
                let held = r.ready.len() + r.spare.len() + 1;
                assert!(held <= 2 * chunks + 1, "{held} chunk buffers");
                let off = r.byte_offset().unwrap();
                assert!(off >= last && off <= bytes.len() as u64, "offset {off} after {last}");
                last = off;
                n += b.len();
                batches += 1;
            }
            assert_eq!(n, 300_000);
            assert_eq!(r.byte_offset(), Some(bytes.len() as u64));
        });
    }
}
