//! Mutation fuzzing of the ECF decoder and of the HDF5 container reader: byte flips,
//! truncations, forged counts and sizes. Every outcome must be `Ok` or a typed `Err` — never a
//! panic (our code's or the HDF5 parser's, which `Container::open` would catch and report) and
//! never a huge allocation (a tracking allocator records the largest single request).
//!
//! `HDF5_FUZZ_CASES=N` runs N cases per property (default: a quick CI-sized run).

use crate::hdf5_support;

use crate::common;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use rotorcast::events::{EventBatch, EventSource};
use rotorcast::formats::hdf5::{self, ecf};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Once;

/// Records the largest single allocation request made on a fuzzing thread. Other tests may
/// share this process, its allocator and its panic hook: only the threads that run fuzz cases
/// (the test's own, while it holds [`exclusive`], and those of its [`pool`]) are counted, so
/// their allocations and panics are never the fuzzer's.
struct Tracking;
static LARGEST: AtomicUsize = AtomicUsize::new(0);
static PANICS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static REPORTING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static FUZZING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether this thread runs fuzz cases (false while its thread-locals are being torn down).
fn fuzzing() -> bool {
    FUZZING.try_with(|f| f.get()).unwrap_or(false)
}

/// Note a request; print where a huge one comes from (once per request, not recursively).
fn note(size: usize) {
    if !fuzzing() {
        return;
    }
    LARGEST.fetch_max(size, Ordering::Relaxed);
    if size >= ALLOC_LIMIT && !REPORTING.with(|r| r.replace(true)) {
        eprintln!(
            "huge allocation of {size} bytes:\n{}",
            std::backtrace::Backtrace::force_capture()
        );
        REPORTING.with(|r| r.set(false));
    }
}

// SAFETY: every method hands its arguments unchanged to `System` and returns what it returns,
// so `System`'s implementation of the contract holds; `note` only reads the requested size
// (its own allocations re-enter `alloc`, where `REPORTING` stops the recursion).
unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note(l.size());
        // SAFETY: the caller's guarantees for `alloc` (non-zero size) are `System.alloc`'s.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from this allocator with layout `l`, that is from `System` (every
        // allocation is `System`'s), as `System.dealloc` requires.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        note(new);
        // SAFETY: as in `dealloc`, `p` is `System`'s block of layout `l`; `new` meets the
        // caller's guarantees for `realloc` (non-zero, no overflow when rounded to `l`'s align).
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static ALLOC: Tracking = Tracking;

/// A fuzz test's hold on the counters: fuzz tests run one at a time (the counters are
/// global), and the holder's thread is counted until the hold is dropped.
struct Exclusive {
    _lock: std::sync::MutexGuard<'static, ()>,
}

impl Drop for Exclusive {
    fn drop(&mut self) {
        FUZZING.with(|f| f.set(false));
    }
}

/// Take the counters for this test (waiting for another fuzz test to finish) and zero them.
fn exclusive() -> Exclusive {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    count_panics();
    PANICS.store(0, Ordering::SeqCst);
    LARGEST.store(0, Ordering::SeqCst);
    FUZZING.with(|f| f.set(true));
    Exclusive { _lock: g }
}

/// A rayon pool of the global pool's size whose threads are counted: the container reader
/// decodes chunks in parallel, and the global pool's threads also run other tests' work.
fn pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(rayon::current_num_threads())
        .start_handler(|_| FUZZING.with(|f| f.set(true)))
        .build()
        .unwrap()
}

/// Count every panic on a fuzzing thread, including ones caught inside the library.
fn count_panics() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let prev = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if fuzzing() {
                PANICS.fetch_add(1, Ordering::SeqCst);
            }
            prev(info);
        }));
    });
}

fn config(default_cases: u32) -> Config {
    let cases = std::env::var("HDF5_FUZZ_CASES").ok().and_then(|s| s.parse().ok());
    Config { cases: cases.unwrap_or(default_cases), failure_persistence: None, ..Config::default() }
}

/// Largest allocation any valid input here needs: a 16-bit-count chunk's columns, the biggest
/// fixture file's metadata, a decode batch. Anything near the limit would be a forged size.
const ALLOC_LIMIT: usize = 16 << 20;

#[derive(Clone, Debug)]
enum Mutation {
    Flip { at: usize, xor: u8 },
    Set { at: usize, value: u8 },
    Truncate { keep: usize },
    Extend { extra: Vec<u8> },
    ForgeU32 { at: usize, value: u32 },
    ForgeU64 { at: usize, value: u64 },
}

fn mutation(hot_len: usize) -> impl Strategy<Value = Mutation> {
    // Positions are taken modulo the file length, biased towards the first `hot_len` bytes.
    let pos = prop_oneof![3 => 0..hot_len.max(1), 1 => 0usize..usize::MAX / 2];
    prop_oneof![
        (pos.clone(), 1u8..=255).prop_map(|(at, xor)| Mutation::Flip { at, xor }),
        (pos.clone(), any::<u8>()).prop_map(|(at, value)| Mutation::Set { at, value }),
        (0usize..usize::MAX / 2).prop_map(|keep| Mutation::Truncate { keep }),
        prop::collection::vec(any::<u8>(), 1..64).prop_map(|extra| Mutation::Extend { extra }),
        (
            pos.clone(),
            prop_oneof![any::<u32>(), Just(u32::MAX), Just(0xFFFF << 2), Just(0x3FFFF << 2)]
        )
            .prop_map(|(at, value)| Mutation::ForgeU32 { at, value }),
        (pos, prop_oneof![any::<u64>(), Just(u64::MAX), Just(1 << 40), Just(0)])
            .prop_map(|(at, value)| Mutation::ForgeU64 { at, value }),
    ]
}

fn apply(data: &mut Vec<u8>, muts: &[Mutation]) {
    for m in muts {
        let len = data.len().max(1);
        match m {
            Mutation::Flip { at, xor } => {
                if let Some(b) = data.get_mut(at % len) {
                    *b ^= xor
                }
            }
            Mutation::Set { at, value } => {
                if let Some(b) = data.get_mut(at % len) {
                    *b = *value
                }
            }
            Mutation::Truncate { keep } => data.truncate(keep % len),
            Mutation::Extend { extra } => data.extend_from_slice(extra),
            Mutation::ForgeU32 { at, value } => {
                let at = at % len;
                if at + 4 <= data.len() {
                    data[at..at + 4].copy_from_slice(&value.to_le_bytes());
                }
            }
            Mutation::ForgeU64 { at, value } => {
                let at = at % len;
                if at + 8 <= data.len() {
                    data[at..at + 8].copy_from_slice(&value.to_le_bytes());
                }
            }
        }
    }
}

fn vector_bytes(name: &str) -> Vec<u8> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/hdf5/ecf_vectors")
        .join(format!("{name}.ecf"));
    std::fs::read(p).unwrap()
}

#[test]
fn mutated_ecf_streams_decode_or_fail_cleanly() {
    let _g = exclusive();
    let vectors: Vec<Vec<u8>> = hdf5_support::VECTORS.iter().map(|n| vector_bytes(n)).collect();
    let mut runner = TestRunner::new(config(3000));
    let strategy = (0..vectors.len(), prop::collection::vec(mutation(64), 1..6));
    let (ok, err) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    runner
        .run(&strategy, |(v, muts)| {
            let mut s = vectors[v].clone();
            apply(&mut s, &muts);
            let mut out = EventBatch::default();
            match ecf::decode(&s, &mut out) {
                Ok(n) => {
                    ok.set(ok.get() + 1);
                    prop_assert_eq!(out.len(), n);
                    prop_assert!(n <= ecf::MAX_EVENTS);
                    prop_assert!(out.p.iter().all(|&p| p <= 1));
                }
                Err(e) => {
                    err.set(err.get() + 1);
                    prop_assert!(e.offset <= s.len(), "offset {} past {}", e.offset, s.len());
                    prop_assert!(out.is_empty(), "a failed decode leaves no partial events");
                }
            }
            prop_assert!(out.t.capacity() <= ecf::MAX_EVENTS + 5);
            Ok(())
        })
        .unwrap();
    let (ok, err) = (ok.get(), err.get());
    eprintln!("ecf fuzz: {ok} decoded, {err} rejected");
    assert!(err > 0 && ok > 0, "the mutations exercise both outcomes");
    assert_eq!(PANICS.load(Ordering::SeqCst), 0);
    assert!(LARGEST.load(Ordering::Relaxed) < ALLOC_LIMIT);
}

#[test]
fn random_bytes_after_a_valid_header_decode_or_fail_cleanly() {
    let _g = exclusive();
    let mut runner = TestRunner::new(config(2000));
    let strategy =
        (0u32..=0xFFFF, 0u32..4, any::<u64>(), prop::collection::vec(any::<u8>(), 0..2000));
    runner
        .run(&strategy, |(n, flags, t0, body)| {
            let mut s = (n << 2 | flags).to_le_bytes().to_vec();
            s.extend_from_slice(&t0.to_le_bytes());
            s.extend_from_slice(&body);
            let mut out = EventBatch::default();
            if let Ok(k) = ecf::decode(&s, &mut out) {
                prop_assert_eq!(k as u32, n);
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(PANICS.load(Ordering::SeqCst), 0);
}

/// Open and fully read a (possibly corrupt) container; every error must name the file.
fn read_container(path: &std::path::Path) -> Result<usize, String> {
    let mut src = hdf5::open(path).map_err(|e| e.to_string())?;
    // Seek into the middle (index or chunk-time path), read a little, then restart.
    if let Ok(Some((first, last))) = src.time_span() {
        let _ = src.seek(first / 2 + last / 2);
        let _ = src.next_batch(&mut EventBatch::default(), 1000);
    }
    src.seek_event(0);
    let mut b = EventBatch::default();
    let mut n = 0;
    loop {
        match src.next_batch(&mut b, 20_000) {
            Ok(true) => n += b.len(),
            Ok(false) => return Ok(n),
            Err(e) => return Err(e.to_string()),
        }
    }
}

fn fuzz_container(fixture: &str, default_cases: u32) {
    let _g = exclusive();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let src = if fixture == "a_small_50k" {
        dir.join("tests/data/hdf5/a_small_50k/events.hdf5")
    } else {
        common::shared_fixture(&format!("hdf5/{fixture}/events.hdf5"))
    };
    let original = std::fs::read(&src).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("mutated.hdf5");
    // Metadata (superblock, object headers, B-tree, heaps) sits before the first chunk at
    // ~10.8 KB in these files: bias mutations there.
    let mut runner = TestRunner::new(config(default_cases));
    let pool = pool();
    let (ok, err) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    let kinds = std::cell::RefCell::new(std::collections::BTreeMap::<String, u32>::new());
    runner
        .run(&prop::collection::vec(mutation(12_000), 1..4), |muts| {
            let mut data = original.clone();
            apply(&mut data, &muts);
            std::fs::write(&path, &data).unwrap();
            LARGEST.store(0, Ordering::SeqCst);
            let outcome = pool.install(|| read_container(&path));
            let largest = LARGEST.load(Ordering::SeqCst);
            prop_assert!(largest < ALLOC_LIMIT, "allocation of {} bytes", largest);
            match outcome {
                Ok(_) => ok.set(ok.get() + 1),
                Err(msg) => {
                    err.set(err.get() + 1);
                    prop_assert!(
                        msg.contains("mutated.hdf5"),
                        "error does not name the file: {}",
                        msg
                    );
                    // Group by message shape: the text after the file name, digits elided.
                    let kind = msg
                        .split_once("mutated.hdf5")
                        .map_or(msg.as_str(), |(_, rest)| rest)
                        .chars()
                        .map(|c| if c.is_ascii_digit() { '#' } else { c })
                        .take(90)
                        .collect::<String>();
                    *kinds.borrow_mut().entry(kind).or_default() += 1;
                }
            }
            Ok(())
        })
        .unwrap();
    let (ok, err, kinds) = (ok.get(), err.get(), kinds.into_inner());
    eprintln!("{fixture} container fuzz: {ok} read, {err} rejected; error kinds {kinds:#?}");
    assert!(err > 0, "mutations were detected at all");
    assert_eq!(PANICS.load(Ordering::SeqCst), 0, "a panic happened (see stderr)");
    assert!(
        LARGEST.load(Ordering::Relaxed) < ALLOC_LIMIT,
        "largest allocation {}",
        LARGEST.load(Ordering::Relaxed)
    );
}

#[test]
fn mutated_a_small_50k_containers_read_or_fail_cleanly() {
    fuzz_container("a_small_50k", 150);
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn mutated_deep_btree_containers_read_or_fail_cleanly() {
    fuzz_container("d_deep_btree_chunk16", 60);
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn mutated_empty_containers_read_or_fail_cleanly() {
    fuzz_container("c_empty", 150);
}
