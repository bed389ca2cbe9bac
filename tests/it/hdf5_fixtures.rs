//! Every Prophesee HDF5 fixture decodes to exactly its ground truth, through the streaming
//! source, with triggers, seeking and time ranges.

use crate::common;
use crate::hdf5_support;

use hdf5_support::{assert_same_events, read_truth};
use rotorcast::events::{read_all, EventBatch, EventSource, Geometry};
use rotorcast::formats::hdf5;
use std::path::{Path, PathBuf};

fn folder(name: &str) -> PathBuf {
    if name == "a_small_50k" {
        return common::vendored("hdf5/a_small_50k");
    }
    common::shared_fixture(&format!("hdf5/{name}"))
}

fn check_whole_file(dir: &Path, n_events: usize, n_chunks: usize) -> EventBatch {
    let truth = read_truth(&dir.join("events.bin"));
    assert_eq!(truth.len(), n_events);
    let mut src = hdf5::open(&dir.join("events.hdf5")).unwrap();
    assert_eq!(src.len(), n_events as u64);
    assert_eq!(src.container().chunks.len(), n_chunks);
    assert_eq!(src.geometry(), Geometry::GEN41, "no geometry attributes: FRED default");
    assert!(!src.container().geometry_from_file);
    let (got, _) = read_all(&mut src).unwrap();
    assert_same_events(&got, &truth, &dir.display().to_string());
    // Odd batch sizes exercise batches that start and end inside chunks.
    let mut src = hdf5::open(&dir.join("events.hdf5")).unwrap();
    let mut all = EventBatch::default();
    let mut b = EventBatch::default();
    let mut sizes = [1, 7, 16_383, 40_000, 3].iter().cycle();
    while src.next_batch(&mut b, *sizes.next().unwrap()).unwrap() {
        all.extend_from(&b);
    }
    assert_same_events(&all, &truth, "odd batch sizes");
    truth
}

#[test]
fn a_small_50k_decodes_to_its_ground_truth_including_the_short_last_chunk() {
    let dir = folder("a_small_50k");
    let truth = check_whole_file(&dir, 50_000, 4);
    let src = hdf5::open(&dir.join("events.hdf5")).unwrap();
    assert_eq!(src.container().chunks[3].events, 848);
    assert_eq!(src.time_span().unwrap(), Some((1011, 1_257_691)));
    assert_eq!(truth.t[0], 1011);
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn b_multichunk_2m_decodes_to_its_ground_truth_with_its_ten_triggers() {
    let dir = folder("b_multichunk_2M");
    let truth = check_whole_file(&dir, 2_000_003, 123);
    let mut src = hdf5::open(&dir.join("events.hdf5")).unwrap();
    assert_eq!(src.container().chunks[122].events, 1155);
    let mut b = EventBatch::default();
    let mut triggers = vec![];
    let mut last_t = i64::MIN;
    while src.next_batch(&mut b, 100_000).unwrap() {
        last_t = *b.t.last().unwrap();
        for tr in src.take_triggers() {
            assert!(tr.t <= last_t, "trigger at {} released before events reach it", tr.t);
            triggers.push(tr);
        }
    }
    triggers.extend(src.take_triggers());
    assert_eq!(triggers.len(), 10);
    assert_eq!(last_t, 5_029_979_606);
    assert_eq!(triggers[0].t, 5_000_000_123);
    assert!(triggers.iter().all(|t| t.value <= 1));
    assert!(triggers.windows(2).all(|w| w[0].t <= w[1].t));
    assert_eq!(truth.t[0], 5_000_000_123);
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn c_empty_yields_no_events_and_no_triggers() {
    let dir = folder("c_empty");
    check_whole_file(&dir, 0, 0);
    let mut src = hdf5::open(&dir.join("events.hdf5")).unwrap();
    assert!(src.container().index.is_none(), "no offset attribute");
    assert_eq!(src.time_span().unwrap(), None);
    src.seek(1000).unwrap();
    assert!(!src.next_batch(&mut EventBatch::default(), 10).unwrap());
    assert!(src.take_triggers().is_empty());
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn d_deep_btree_with_4375_sixteen_event_chunks_decodes_to_its_ground_truth() {
    let dir = folder("d_deep_btree_chunk16");
    check_whole_file(&dir, 70_000, 4375);
}

/// Events with time in [t0, t1), by brute force over the ground truth, from the first one ≥ t0.
fn truth_range(truth: &EventBatch, t0: i64, t1: Option<i64>) -> EventBatch {
    let start = truth.t.iter().position(|&t| t >= t0).unwrap_or(truth.len());
    let mut out = EventBatch::default();
    for i in start..truth.len() {
        if t1.is_some_and(|e| truth.t[i] >= e) {
            break;
        }
        out.push(truth.get(i));
    }
    out
}

#[test]
fn seeking_by_time_through_the_index_matches_the_ground_truth() {
    check_seeking("a_small_50k");
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn seeking_in_the_shared_fixtures_matches_their_ground_truth() {
    check_seeking("b_multichunk_2M");
    check_seeking("d_deep_btree_chunk16");
}

fn check_seeking(name: &str) {
    {
        let dir = folder(name);
        let truth = read_truth(&dir.join("events.bin"));
        let mut src = hdf5::open(&dir.join("events.hdf5")).unwrap();
        assert!(src.container().index.is_some(), "{name} has /CD/indexes");
        let (first, last) = (truth.t[0], *truth.t.last().unwrap());
        let span = last - first;
        for (k, frac) in [0.0, 0.001, 0.25, 0.5, 0.77, 0.999, 1.0].iter().enumerate() {
            let t0 = first + (span as f64 * frac) as i64 + k as i64;
            let t1 = (k % 2 == 0).then_some(t0 + 33_333);
            src.seek(t0).unwrap();
            src.set_end_time(t1);
            let (got, _) = read_all(&mut src).unwrap();
            let want = truth_range(&truth, t0, t1);
            assert_same_events(&got, &want, &format!("{name} seek {t0} until {t1:?}"));
        }
        // Before the recording and past it.
        src.set_end_time(None);
        src.seek(first - 10_000).unwrap();
        assert_eq!(read_all(&mut src).unwrap().0.len(), truth.len());
        src.seek(last + 1).unwrap();
        assert_eq!(read_all(&mut src).unwrap().0.len(), 0);
    }
}

#[test]
fn index_seek_points_are_at_or_before_the_first_event_at_their_time() {
    let dir = folder("a_small_50k");
    let truth = read_truth(&dir.join("events.bin"));
    let src = hdf5::open(&dir.join("events.hdf5")).unwrap();
    let ix = src.container().index.clone().unwrap();
    assert_eq!(ix.t_first, 1011);
    assert_eq!(ix.ids.len(), 630);
    for t in (truth.t[0]..*truth.t.last().unwrap()).step_by(997) {
        let first_at = truth.t.iter().position(|&ti| ti >= t).unwrap() as u64;
        let sp = ix.seek_point(t);
        assert!(sp <= first_at, "seek point {sp} after first event {first_at} at t {t}");
        // And useful: the point lies within 5 index steps (10 ms) before the wanted time.
        assert!(
            truth.t[sp as usize] >= t - 5 * hdf5::container::INDEX_STEP_US,
            "t {t} sp {sp} t_sp {} first_at {first_at} k {}",
            truth.t[sp as usize],
            (t - 1011) / 2000 + 1
        );
    }
}

#[test]
fn a_missing_file_is_a_read_error_naming_it() {
    let e = hdf5::open(Path::new("/nonexistent/events.hdf5")).err().unwrap();
    assert!(e.to_string().contains("/nonexistent/events.hdf5"), "{e}");
    assert_eq!(e.exit_code(), 2);
}

#[test]
fn events_outside_an_overridden_geometry_are_dropped_and_counted() {
    let dir = folder("a_small_50k");
    let truth = read_truth(&dir.join("events.bin"));
    let g = Geometry { width: 640, height: 480 };
    let inside: EventBatch = truth.iter().filter(|e| g.contains(e.x as u32, e.y as u32)).collect();
    assert!(inside.len() < truth.len() && !inside.is_empty());
    let mut src = hdf5::open(&dir.join("events.hdf5")).unwrap();
    src.set_geometry(g);
    let (got, _) = read_all(&mut src).unwrap();
    assert_same_events(&got, &inside, "inside 640x480");
    assert_eq!(src.stats().out_of_sensor, (truth.len() - inside.len()) as u64);
}

#[test]
fn a_corrupt_chunk_is_an_error_naming_file_chunk_and_byte_offset() {
    let dir = folder("a_small_50k");
    let original = std::fs::read(dir.join("events.hdf5")).unwrap();
    let chunk = hdf5::open(&dir.join("events.hdf5")).unwrap().container().chunks[2];
    let tmp = tempfile::tempdir().unwrap();
    let at = chunk.address as usize;

    // A forged count: the stream claims 100 events where the dataset needs 16 384.
    let mut data = original.clone();
    let flags = data[at] & 3;
    data[at..at + 4].copy_from_slice(&(100u32 << 2 | flags as u32).to_le_bytes());
    let path = tmp.path().join("forged_n.hdf5");
    std::fs::write(&path, &data).unwrap();
    let mut src = hdf5::open(&path).unwrap();
    let mut b = EventBatch::default();
    let mut delivered = 0;
    let err = loop {
        match src.next_batch(&mut b, 16_384) {
            Ok(true) => delivered += b.len(),
            Ok(false) => panic!("corruption not detected"),
            Err(e) => break e,
        }
    };
    assert_eq!(delivered, 2 * 16_384, "chunks 0 and 1 are intact and delivered");
    match &err {
        rotorcast::Error::Corrupt { path: p, offset, msg } => {
            assert_eq!(p, &path);
            assert_eq!(*offset, chunk.address);
            assert!(msg.contains("chunk 2 (events 32768..49152)"), "{msg}");
            assert!(msg.contains("holds 100 events"), "{msg}");
        }
        other => panic!("wrong error {other:?}"),
    }
    assert_eq!(err.exit_code(), 2);
    assert!(!src.next_batch(&mut b, 16_384).unwrap(), "the stream ends after an error");

    // Garbage inside the timestamps: the offset lies inside the chunk's stored bytes.
    let mut data = original;
    for b in &mut data[at + 12..at + 40] {
        *b = 0xF0; // a delta escape longer than 16 nibbles
    }
    let path = tmp.path().join("bad_times.hdf5");
    std::fs::write(&path, &data).unwrap();
    let err = read_all(&mut hdf5::open(&path).unwrap()).unwrap_err();
    match err {
        rotorcast::Error::Corrupt { offset, msg, .. } => {
            assert!((chunk.address..chunk.address + chunk.stored_size as u64).contains(&offset));
            assert!(msg.contains("chunk 2") && msg.contains("16 nibbles"), "{msg}");
        }
        other => panic!("wrong error {other:?}"),
    }
}

#[test]
fn seeking_without_an_index_or_with_a_wrong_one_still_finds_every_event() {
    let dir = folder("a_small_50k");
    let truth = read_truth(&dir.join("events.bin"));
    let data = std::fs::read(dir.join("events.hdf5")).unwrap();
    let src = hdf5::open(&dir.join("events.hdf5")).unwrap();
    // Where the /CD/indexes records sit: find entry 2's bytes {124, 2002}.
    let entry2: Vec<u8> = [124u64.to_le_bytes(), 2002i64.to_le_bytes()].concat();
    let at = data.windows(16).position(|w| w == entry2.as_slice()).unwrap();
    let n_entries = src.container().index.as_ref().unwrap().ids.len();
    let tmp = tempfile::tempdir().unwrap();
    let t0 = 700_000;
    let want = truth_range(&truth, t0, None);
    // (a) every id pushed forward by 5000 events: the check catches it and falls back.
    let mut forward = data.clone();
    for k in 2..n_entries {
        let p = at + (k - 2) * 16;
        let id = u64::from_le_bytes(forward[p..p + 8].try_into().unwrap());
        forward[p..p + 8].copy_from_slice(&(id + 5000).to_le_bytes());
    }
    // (b) a non-monotonic index is ignored.
    let mut shuffled = data;
    shuffled[at + 16..at + 24].copy_from_slice(&1u64.to_le_bytes());
    for (name, bytes) in [("forward", forward), ("shuffled", shuffled)] {
        let path = tmp.path().join(format!("{name}.hdf5"));
        std::fs::write(&path, bytes).unwrap();
        let mut src = hdf5::open(&path).unwrap();
        src.seek(t0).unwrap();
        let (got, _) = read_all(&mut src).unwrap();
        assert_same_events(&got, &want, name);
    }
}
