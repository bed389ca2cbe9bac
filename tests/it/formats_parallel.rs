//! The parallel word-format reader (`formats::open_parallel`) against the sequential one
//! (`formats::open_bytes`): exactly the same events, order, times, triggers, counters and
//! errors for every chunk size, chunks per round and thread count — on random word streams
//! (wraps, vectors, equal times, small backward steps, unknown words, out-of-sensor pixels,
//! a truncated last word), on the real fixtures, and on damaged copies of them; and where the
//! EVT 3.0 decoder stops at a full batch.

use crate::common;

use proptest::prelude::*;
use rotorcast::events::{DecodeStats, EventBatch, EventSource, Geometry, Trigger};
use rotorcast::formats::{self, Format, OpenOptions};
use std::io::Cursor;
use std::path::Path;

/// Everything a reader hands out: events, triggers, final counters, and the error it ended
/// with (as displayed: file and byte offset).
#[derive(Debug, PartialEq)]
struct Outcome {
    events: EventBatch,
    triggers: Vec<Trigger>,
    stats: DecodeStats,
    error: Option<String>,
}

fn drain(src: &mut dyn EventSource, max: usize) -> Outcome {
    let mut events = EventBatch::default();
    let mut triggers = Vec::new();
    let mut b = EventBatch::default();
    let mut error = None;
    // Bounded: a reader that never ends fails the test instead of hanging it.
    for _ in 0..10_000_000 {
        match src.next_batch(&mut b, max) {
            Ok(true) => {
                events.extend_from(&b);
                triggers.extend(src.take_triggers());
            }
            Ok(false) => break,
            Err(e) => {
                error = Some(e.to_string());
                break;
            }
        }
    }
    triggers.extend(src.take_triggers());
    Outcome { events, triggers, stats: src.stats(), error }
}

/// A fixture from `../shared/fixtures` and its bytes.
fn fixture(rel: &str) -> (std::path::PathBuf, Vec<u8>) {
    let path = common::shared_fixture(rel);
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes)
}

/// 16-bit words as the little-endian bytes of a word-format payload.
fn le_bytes(words: &[u16]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

fn sequential(label: &Path, bytes: &[u8], opts: &OpenOptions) -> Outcome {
    match formats::open_bytes(label, bytes.to_vec(), opts) {
        Ok(mut s) => drain(s.as_mut(), 4096),
        Err(e) => Outcome {
            events: Default::default(),
            triggers: vec![],
            stats: Default::default(),
            error: Some(e.to_string()),
        },
    }
}

fn parallel(
    label: &Path,
    bytes: &[u8],
    opts: &OpenOptions,
    chunk: usize,
    chunks: usize,
    threads: usize,
    max: usize,
) -> Outcome {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        match formats::open_parallel(label, Cursor::new(bytes.to_vec()), opts, chunk, chunks) {
            Ok(mut s) => drain(s.as_mut(), max),
            Err(e) => Outcome {
                events: Default::default(),
                triggers: vec![],
                stats: Default::default(),
                error: Some(e.to_string()),
            },
        }
    })
}

/// A file of `format` with the writer's header and `payload` as its words.
fn with_header(format: Format, payload: &[u8]) -> Vec<u8> {
    let mut bytes =
        formats::encode_to_vec(format, Geometry::GEN3, &EventBatch::default(), &[]).unwrap();
    bytes.extend_from_slice(payload);
    bytes
}

fn label(format: Format) -> &'static Path {
    Path::new(if format == Format::Dat { "random.dat" } else { "random.raw" })
}

/// EVT 3.0 words: every type, TIME_HIGH both stepping forward (small steps, equal times) and
/// jumping anywhere (wraps, backward steps), x and y beyond the 640×480 sensor.
fn evt3_payload() -> impl Strategy<Value = Vec<u8>> {
    let word = prop_oneof![
        6 => (0u16..0x800).prop_map(|y| y),                       // ADDR_Y
        10 => (0u16..0x1000).prop_map(|v| 0x2000 | v),            // ADDR_X
        3 => (0u16..0x1000).prop_map(|v| 0x3000 | v),             // VECT_BASE_X
        3 => (0u16..0x1000).prop_map(|v| 0x4000 | v),             // VECT_12
        3 => (0u16..0x1000).prop_map(|v| 0x5000 | v),             // VECT_8
        6 => (0u16..0x1000).prop_map(|v| 0x6000 | v),             // TIME_LOW
        2 => (0u16..0x1000).prop_map(|v| 0x8000 | v),             // TIME_HIGH anywhere
        4 => (0u16..3).prop_map(|d| 0xF000 | d),                  // marker: TIME_HIGH + d
        1 => (0u16..0x1000).prop_map(|v| 0xA000 | v),             // EXT_TRIGGER
        1 => prop_oneof![Just(0x1u16), Just(0x7), Just(0x9), Just(0xB), Just(0xC), Just(0xE)]
            .prop_map(|t| t << 12),                               // OTHERS, CONTINUED, unknown
    ];
    prop::collection::vec(word, 0..3000).prop_map(|words| {
        let mut high = 0u16;
        let mut out = Vec::with_capacity(2 * words.len());
        for w in words {
            let w = if w >> 12 == 0xF {
                high = (high + (w & 3)) & 0xFFF;
                0x8000 | high
            } else {
                if w >> 12 == 0x8 {
                    high = w & 0xFFF;
                }
                w
            };
            out.extend_from_slice(&w.to_le_bytes());
        }
        out
    })
}

/// 32-bit EVT 2.0 words (also the info halves of EVT 2.1): CD, TIME_HIGH (stepping and
/// jumping by more than half the 28-bit range), triggers, unknown types.
fn evt2_words() -> impl Strategy<Value = Vec<u32>> {
    let word = prop_oneof![
        8 => (0u32..2, any::<u32>()).prop_map(|(ty, v)| (ty << 28) | (v & 0x0FFF_FFFF)),
        2 => (0u32..4).prop_map(|d| 0xF000_0000 | d),             // marker: TIME_HIGH + d
        1 => any::<u32>().prop_map(|v| 0x8000_0000 | (v & 0x0FFF_FFFF)),
        1 => any::<u32>().prop_map(|v| 0xA000_0000 | (v & 0x0FFF_FFFF)),
        1 => (2u32..8).prop_map(|t| t << 28),
    ];
    prop::collection::vec(word, 0..1500).prop_map(|words| {
        let mut high = 0u32;
        words
            .into_iter()
            .map(|w| {
                if w >> 28 == 0xF {
                    high = (high + (w & 3)) & 0x0FFF_FFFF;
                    0x8000_0000 | high
                } else {
                    if w >> 28 == 0x8 {
                        high = w & 0x0FFF_FFFF;
                    }
                    w
                }
            })
            .collect()
    })
}

fn settings() -> impl Strategy<Value = (usize, usize, usize, usize)> {
    // chunk bytes (rounded down to whole words), chunks per round, threads, batch size
    (1usize..700, 1usize..6, 1usize..4, prop_oneof![Just(1usize), 1usize..100, Just(4096)])
}

fn check(
    format: Format,
    bytes: &[u8],
    opts: &OpenOptions,
    (chunk, chunks, threads, max): (usize, usize, usize, usize),
) {
    let l = label(format);
    let want = sequential(l, bytes, opts);
    let got = parallel(l, bytes, opts, chunk, chunks, threads, max);
    assert_eq!(
        got, want,
        "{format:?}, chunk {chunk}, {chunks} chunks, {threads} threads, batch {max}"
    );
}

fn opts_strategy() -> impl Strategy<Value = OpenOptions> {
    prop_oneof![
        Just(OpenOptions::default()),
        Just(OpenOptions { time_shift: false, ..OpenOptions::default() }),
        Just(OpenOptions { ts_shift_us: Some(12_345), ..OpenOptions::default() }),
        Just(OpenOptions { geometry: Some(Geometry::GEN3), ..OpenOptions::default() }), // the header's own, restated
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn evt3_random_words_decode_identically(payload in evt3_payload(), s in settings(), opts in opts_strategy(), stray in any::<bool>()) {
        let mut bytes = with_header(Format::Evt3, &payload);
        if stray {
            bytes.push(0x21);
        }
        check(Format::Evt3, &bytes, &opts, s);
    }

    #[test]
    fn evt2_random_words_decode_identically(words in evt2_words(), s in settings(), opts in opts_strategy(), stray in 0usize..4) {
        let mut payload: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        payload.extend(std::iter::repeat_n(7u8, stray));
        check(Format::Evt2, &with_header(Format::Evt2, &payload), &opts, s);
    }

    #[test]
    fn evt21_random_words_decode_identically(
        words in evt2_words(), masks in prop::collection::vec(any::<u32>(), 1500),
        legacy in any::<bool>(), s in settings(), opts in opts_strategy(), stray in 0usize..8,
    ) {
        let format = if legacy { Format::Evt21Legacy } else { Format::Evt21 };
        let mut payload = Vec::new();
        for (info, mask) in words.iter().zip(&masks) {
            let v = if legacy { ((*mask as u64) << 32) | *info as u64 } else { ((*info as u64) << 32) | *mask as u64 };
            payload.extend_from_slice(&v.to_le_bytes());
        }
        payload.extend(std::iter::repeat_n(7u8, stray));
        check(format, &with_header(format, &payload), &opts, s);
    }

    #[test]
    fn dat_random_records_decode_identically(
        times in prop::collection::vec(prop_oneof![
            8 => 0u32..1000,                                   // small steps, equal times
            1 => Just(u32::MAX),                               // marker: jump near the top
            1 => any::<u32>(),                                 // anywhere: wraps, steps back
        ], 0..1500),
        words in prop::collection::vec(any::<u32>(), 1500),
        s in settings(), opts in opts_strategy(), stray in 0usize..8,
    ) {
        let mut t = 0u32;
        let mut payload = Vec::new();
        for (step, w) in times.iter().zip(&words) {
            t = if *step == u32::MAX { u32::MAX - 5 } else if *step < 1000 { t.wrapping_add(*step) } else { *step };
            // x, y mostly on a 640×480 sensor; polarity 0, 1 or an unknown value.
            let w = (w % 700) | (((w >> 10) % 520) << 14) | (((w >> 20) % 3) << 28);
            payload.extend_from_slice(&t.to_le_bytes());
            payload.extend_from_slice(&w.to_le_bytes());
        }
        payload.extend(std::iter::repeat_n(7u8, stray));
        check(Format::Dat, &with_header(Format::Dat, &payload), &opts, s);
    }
}

const FIXTURES: [&str; 5] = [
    "events/evk4_evt3.raw",
    "events/evk4_same_as_evt3.dat",
    "events/gen3_sparklers_evt2.raw",
    "events/gen3_spinner_evt2.raw",
    "events/gen41_street_evt3.raw",
];

/// Real files, every chunk size from one word up to several rounds' worth.
#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn real_fixtures_decode_identically_for_every_chunk_size_and_thread_count() {
    for rel in FIXTURES {
        let (path, bytes) = fixture(rel);
        let opts = OpenOptions::default();
        let want = sequential(&path, &bytes, &opts);
        assert!(want.error.is_none() && want.events.len() > 100_000, "{rel}");
        for (chunk, chunks, threads) in [
            (8, 3, 2),
            (1000, 2, 1),
            (4096, 4, 3),
            (65536, 8, 2),
            (128 << 10, 0, 4),
            (formats::parallel::CHUNK_BYTES, 0, 2),
            (3 << 20, 2, 2),
        ] {
            let got = parallel(&path, &bytes, &opts, chunk, chunks, threads, 50_000);
            assert!(got == want, "{rel}: chunk {chunk}, {chunks} chunks, {threads} threads differ");
        }
    }
}

/// Damaged real files: a truncated last word, and random bytes written over the payload
/// (out-of-protocol words, wild time jumps). Same events and the same error.
#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn damaged_fixtures_decode_identically() {
    for rel in FIXTURES {
        let (path, clean) = fixture(rel);
        let mut cases =
            vec![clean[..clean.len() - 1].to_vec(), clean[..clean.len() / 2 + 3].to_vec()];
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        for _ in 0..3 {
            let mut b = clean.clone();
            for _ in 0..2000 {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let at = 4096 + (state as usize) % (b.len() - 4096);
                b[at] = (state >> 40) as u8;
            }
            cases.push(b);
        }
        for (i, bytes) in cases.iter().enumerate() {
            let want = sequential(&path, bytes, &OpenOptions::default());
            for (chunk, threads) in [(6, 2), (4096, 3), (100_000, 2)] {
                let got =
                    parallel(&path, bytes, &OpenOptions::default(), chunk, 3, threads, 10_000);
                assert!(
                    got == want,
                    "{rel} damage case {i}: chunk {chunk}, {threads} threads differ ({:?} vs {:?})",
                    got.error,
                    want.error
                );
            }
        }
    }
}

/// `open` (parallel) gives what `open_sequential` gives on a file, --geometry (the header's own,
/// restated) included.
#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn open_uses_the_parallel_reader_with_the_sequential_results() {
    let path = common::shared_fixture("events/evk4_evt3.raw");
    for opts in [
        OpenOptions::default(),
        OpenOptions { geometry: Some(Geometry::GEN41), ..OpenOptions::default() },
    ] {
        let want = drain(formats::open_sequential(&path, &opts).unwrap().as_mut(), 1 << 17);
        let got = drain(formats::open(&path, &opts).unwrap().as_mut(), 1 << 17);
        assert!(got == want);
        assert!(want.stats.time_wraps == 1 && want.events.len() > 100_000);
    }
}

/// The EVT 3.0 decoder takes an ADDR_Y with its ADDR_X, and the TIME_LOW after an event, in
/// one step. At a full batch it must still stop where one word per step would: right after the
/// event that filled the batch, so the bytes used (the byte offsets of damage reports and the
/// resume point) do not move; the TIME_LOW is then decoded with the next call.
#[test]
fn evt3_decoder_stops_after_the_event_that_fills_the_batch() {
    use rotorcast::formats::{evt3::Evt3Decoder, stream::WordDecoder, TimeShift};
    // TIME_HIGH 1, ADDR_Y 5, ADDR_X 7 (ON), TIME_LOW 3, ADDR_X 8 (OFF).
    let words: [u16; 5] = [0x8001, 0x0005, 0x2807, 0x6003, 0x2008];
    let bytes = le_bytes(&words);
    let mut d = Evt3Decoder::new(Geometry::GEN41, TimeShift::None);
    let (mut out, mut trig, mut stats) =
        (EventBatch::default(), Vec::new(), DecodeStats::default());
    // Room for one word's worth of events: the first event fills the batch.
    let used = d.decode(&bytes, &mut out, Evt3Decoder::MAX_PER_WORD, &mut trig, &mut stats);
    assert_eq!(used, 6, "TIME_HIGH, ADDR_Y and ADDR_X only");
    assert_eq!((out.len(), out.t[0], out.x[0], out.y[0], out.p[0]), (1, 4096, 7, 5, 1));
    let mut rest = EventBatch::default();
    let used2 = d.decode(&bytes[used..], &mut rest, 100, &mut trig, &mut stats);
    assert_eq!(used2, 4);
    assert_eq!((rest.len(), rest.t[0], rest.x[0], rest.y[0], rest.p[0]), (1, 4099, 8, 5, 0));
}

/// A reader over bytes that fails with an I/O error once `fail_at` bytes are read, and is
/// interrupted (`ErrorKind::Interrupted`, to be retried) on every third read before that.
struct FailingReader {
    inner: Cursor<Vec<u8>>,
    fail_at: u64,
    reads: u32,
}

impl std::io::Read for FailingReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.reads += 1;
        let left = self.fail_at.saturating_sub(self.inner.position());
        if left == 0 {
            return Err(std::io::Error::other("disk read failed"));
        }
        if self.reads.is_multiple_of(3) {
            return Err(std::io::ErrorKind::Interrupted.into());
        }
        let n = buf.len().min(left as usize);
        self.inner.read(&mut buf[..n])
    }
}

impl std::io::Seek for FailingReader {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(to)
    }
}

/// A read error while later rounds are read ahead: every event of the words read before it
/// comes out first, as from a file that ends there, then the error, naming the file; the
/// interrupted reads before it are retried, not reported.
#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn a_read_error_comes_after_every_event_read_before_it() {
    let (path, bytes) = fixture("events/evk4_evt3.raw");
    let opts = OpenOptions::default();
    // On a word boundary (EVT 3.0: 2 bytes after the header), past many rounds of 4 × 4 KiB.
    let head = formats::header::read_header(&mut Cursor::new(&bytes), &path).unwrap().len;
    let fail_at = head + (((bytes.len() as u64 - head) * 2 / 3) & !1);
    let mut want = sequential(&path, &bytes[..fail_at as usize], &opts);
    assert!(want.error.is_none() && want.events.len() > 50_000);
    want.error = Some(format!("{}: disk read failed", path.display()));
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let got = pool.install(|| {
            let r = FailingReader { inner: Cursor::new(bytes.clone()), fail_at, reads: 0 };
            let mut src = formats::open_parallel(&path, r, &opts, 4096, 4).unwrap();
            drain(src.as_mut(), 10_000)
        });
        assert_eq!(got.events, want.events, "{threads} threads");
        assert_eq!(got.error, want.error, "{threads} threads");
    }
}

/// A consumer that stops after one batch drops the reader while chunks read ahead are still
/// being decoded on the pool: the tasks finish on their own data (no hang, no crash when the
/// pool goes too), and the batch it got is the sequential reader's first.
#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn a_reader_dropped_while_chunks_decode_ahead_leaves_nothing_behind() {
    let (path, bytes) = fixture("events/evk4_evt3.raw");
    let opts = OpenOptions::default();
    let all = sequential(&path, &bytes, &opts).events;
    for _ in 0..20 {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
        let got = pool.install(|| {
            let mut src =
                formats::open_parallel(&path, Cursor::new(bytes.clone()), &opts, 2048, 8).unwrap();
            let mut b = EventBatch::default();
            assert!(src.next_batch(&mut b, 1000).unwrap());
            b
        });
        drop(pool);
        let n = got.len();
        assert!(n > 0 && n <= 1000);
        assert!(
            got.t == all.t[..n]
                && got.x == all.x[..n]
                && got.y == all.y[..n]
                && got.p == all.p[..n]
        );
    }
}

/// A toy word decoder: 2-byte words, one event per word at `t` = the word, after `on_word` has
/// seen the word (a panic or a wait there stands in for the decoder's work). Its state is
/// empty, so any chunk can start anywhere.
#[derive(Clone)]
struct ToyDecoder(fn(u16));

impl rotorcast::formats::stream::WordDecoder for ToyDecoder {
    const WORD: usize = 2;
    const MAX_PER_WORD: usize = 1;
    fn decode_words(&mut self, data: &[u8], out: rotorcast::formats::stream::Out<'_>) -> usize {
        out.each_word(data, 1, |out, w: [u8; 2]| {
            let w = u16::from_le_bytes(w);
            (self.0)(w);
            out.events.push(w as i64, 0, 0, 1);
        })
    }
}

impl rotorcast::formats::parallel::SplitDecoder for ToyDecoder {
    type Summary = ();
    fn summarize(_: &[u8]) {}
    fn can_advance(&self) -> bool {
        true
    }
    fn advance(&mut self, _: &()) {}
}

/// The toy decoder with a bug: it panics on the word 0xDEAD.
fn panicky(w: u16) {
    assert!(w != 0xDEAD, "toy decoder: poisoned word");
}

/// A decoder that panics inside a pool task (a bug) ends the stream with an error naming the
/// file and the chunk's bytes, after every event before that chunk: not a process abort, and
/// no event after it.
#[test]
fn a_decoder_panic_on_the_pool_is_an_error_after_the_events_before_it() {
    use rotorcast::formats::parallel::ParallelReader;
    let words: Vec<u16> = (1..=4000u16).map(|i| if i == 3000 { 0xDEAD } else { i }).collect();
    let bytes = le_bytes(&words);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let path = Path::new("toy.raw");
    // 100 words a chunk: the poisoned word (index 2999) is in chunk 29, bytes 5800..6000.
    let got = pool.install(|| {
        let r = ParallelReader::new(
            path,
            Cursor::new(bytes),
            0,
            Geometry::GEN3,
            ToyDecoder(panicky),
            200,
            4,
        );
        drain(&mut { r }, 64)
    });
    let want: Vec<i64> = (1..=2900).collect();
    assert_eq!(got.events.t, want);
    let err = got.error.expect("an error");
    assert!(
        err.contains("toy.raw") && err.contains("bytes 5800..6000") && err.contains("a bug"),
        "{err}"
    );
}

/// Who decoded the gated toy decoder's marked words, for the test below (the only user).
struct Gate {
    /// The thread the reader runs on.
    reader: Option<std::thread::ThreadId>,
    /// The pool's other thread is held (by a job waiting for `first_started`).
    held: bool,
    /// The reader has begun chunk 0 (word 0xC0DE).
    first_started: bool,
    /// Chunk 1 (word 0x6A7E) was taken by a pool task, or by the reader.
    gated_on_task: bool,
    gated_on_reader: bool,
    /// Chunk 2 (word 0x1A7E) is decoded, and whether the reader decoded it.
    later_done: bool,
    later_on_reader: bool,
}

impl Gate {
    const NEW: Gate = Gate {
        reader: None,
        held: false,
        first_started: false,
        gated_on_task: false,
        gated_on_reader: false,
        later_done: false,
        later_on_reader: false,
    };
}

static GATE: std::sync::Mutex<Gate> = std::sync::Mutex::new(Gate::NEW);
static GATE_CHANGED: std::sync::Condvar = std::sync::Condvar::new();

fn gate() -> std::sync::MutexGuard<'static, Gate> {
    GATE.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Update the gate and wake whoever waits on it.
fn gate_set(f: impl FnOnce(&mut Gate)) {
    f(&mut gate());
    GATE_CHANGED.notify_all();
}

/// Wait until `ready` holds. Nothing here waits on time: the limit only turns a deadlock (a
/// reader that waits for the gated chunk instead of decoding a later one) into a panic,
/// which the reader hands out as an error, instead of a hung test.
fn gate_wait(what: &str, ready: impl Fn(&Gate) -> bool) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let mut g = gate();
    while !ready(&g) {
        let Some(left) = deadline.checked_duration_since(std::time::Instant::now()) else {
            drop(g);
            panic!("toy decoder: waited a minute for {what}: deadlocked");
        };
        g = GATE_CHANGED.wait_timeout(g, left).unwrap_or_else(std::sync::PoisonError::into_inner).0;
    }
}

/// The toy decoder for the test below: word 0xC0DE (chunk 0) waits until chunk 1 has been
/// taken, word 0x6A7E (chunk 1) on a pool task waits for word 0x1A7E (chunk 2) to have been
/// decoded; each notes the thread it ran on.
fn gated(w: u16) {
    let on_reader = |g: &Gate| g.reader == Some(std::thread::current().id());
    match w {
        0xC0DE => {
            gate_set(|g| g.first_started = true);
            gate_wait("a thread to take chunk 1", |g| g.gated_on_task || g.gated_on_reader);
        }
        0x6A7E => {
            let mut task = false;
            gate_set(|g| {
                task = !on_reader(g);
                if task {
                    g.gated_on_task = true;
                } else {
                    g.gated_on_reader = true;
                }
            });
            if task {
                gate_wait("chunk 2 to be decoded", |g| g.later_done);
            }
        }
        0x1A7E => gate_set(|g| {
            g.later_done = true;
            g.later_on_reader = on_reader(g);
        }),
        _ => {}
    }
}

/// On two threads, while a pool task decodes the chunk the reader needs next, the reader
/// decodes a later chunk instead of waiting: here the task cannot finish until a later chunk
/// is decoded, so a reader that only waits would deadlock (the toy decoder gives up after a
/// minute, which ends the stream with an error). The order is fixed, not left to timing: the
/// pool's other thread is held until the reader has begun chunk 0, and chunk 0 waits until
/// that thread, now free, has taken chunk 1 (the tasks run in file order).
#[test]
fn the_reader_decodes_a_later_chunk_while_a_task_decodes_the_one_it_needs() {
    use rotorcast::formats::parallel::ParallelReader;
    // 10 words a chunk, 4 chunks a round: chunk 0 waits, chunk 1 is gated, chunk 2 opens it.
    let words: Vec<u16> = (0..80u16)
        .map(|i| match i {
            0 => 0xC0DE,
            10 => 0x6A7E,
            20 => 0x1A7E,
            _ => i,
        })
        .collect();
    let bytes = le_bytes(&words);
    let want: Vec<i64> = words.iter().map(|&w| w as i64).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for run in 0..3 {
        *gate() = Gate::NEW;
        pool.spawn(|| {
            gate_set(|g| g.held = true);
            gate_wait("the reader to begin chunk 0", |g| g.first_started);
        });
        gate_wait("the pool's other thread to be held", |g| g.held);
        let got = pool.install(|| {
            gate_set(|g| g.reader = Some(std::thread::current().id()));
            let r = ParallelReader::new(
                Path::new("gate.raw"),
                Cursor::new(bytes.clone()),
                0,
                Geometry::GEN3,
                ToyDecoder(gated),
                20,
                4,
            );
            drain(&mut { r }, 7)
        });
        assert_eq!(got.error, None, "run {run}");
        assert_eq!(got.events.t, want, "run {run}");
        let g = gate();
        assert!(
            g.gated_on_task && !g.gated_on_reader,
            "run {run}: the gated chunk did not go to a pool task"
        );
        assert!(g.later_on_reader, "run {run}: the reader did not decode the later chunk");
    }
}
