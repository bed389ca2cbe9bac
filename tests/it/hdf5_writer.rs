//! The HDF5 writer's files read back exactly through the reader: events, triggers, geometry,
//! index seeking; empty files; chunk boundaries; a deep chunk B-tree.

use crate::common;
use crate::hdf5_support;

use hdf5_support::{assert_same_events, read_truth};
use rotorcast::events::{read_all, Event, EventBatch, EventSink, EventSource, Geometry, Trigger};
use rotorcast::formats::hdf5;

fn write(
    path: &std::path::Path,
    g: Geometry,
    events: &EventBatch,
    triggers: &[Trigger],
    batch: usize,
) {
    let mut w: Box<dyn EventSink> = Box::new(hdf5::create(path, g).unwrap());
    let mut i = 0;
    while i < events.len() {
        let end = (i + batch).min(events.len());
        let mut b = EventBatch::default();
        for k in i..end {
            b.push(events.get(k));
        }
        w.write_batch(&b).unwrap();
        i = end;
    }
    w.write_triggers(triggers).unwrap();
    w.finish().unwrap();
}

#[test]
fn a_written_copy_of_a_small_50k_reads_back_identically_with_index_and_triggers() {
    let truth = read_truth(&common::vendored("hdf5/a_small_50k/events.bin"));
    let triggers =
        vec![Trigger { t: 2000, id: 0, value: 1 }, Trigger { t: 600_000, id: 3, value: 0 }];
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("copy.hdf5");
    write(&path, Geometry::GEN41, &truth, &triggers, 9999);
    let mut src = hdf5::open(&path).unwrap();
    assert!(src.container().geometry_from_file);
    assert_eq!(src.geometry(), Geometry::GEN41);
    assert_eq!(src.container().chunks.len(), 4);
    assert!(src.container().chunks.iter().all(|c| c.ecf));
    let (got, trig) = read_all(&mut src).unwrap();
    assert_same_events(&got, &truth, "copy");
    assert_eq!(trig, triggers);
    // Our index has the reference's entry count and is a valid seek index.
    let ix = src.container().index.clone().unwrap();
    assert_eq!(ix.t_first, 1011);
    assert_eq!(ix.ids.len(), 630, "⌊t_rel_last / 2000⌋ + 2 entries");
    let t0 = 700_123;
    src.seek(t0).unwrap();
    let (tail, _) = read_all(&mut src).unwrap();
    let start = truth.t.iter().position(|&t| t >= t0).unwrap();
    assert_eq!(tail.len(), truth.len() - start);
    assert_eq!(tail.get(0), truth.get(start));
    // Our encoder reproduces the reference's choices: the same stored chunk sizes as the
    // Prophesee-written original.
    let original = hdf5::open(&common::vendored("hdf5/a_small_50k/events.hdf5")).unwrap();
    let sizes = |s: &hdf5::Hdf5Source| {
        s.container().chunks.iter().map(|c| c.stored_size).collect::<Vec<_>>()
    };
    assert_eq!(sizes(&src), sizes(&original));
}

#[test]
fn an_empty_written_file_reads_back_empty() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.hdf5");
    write(&path, Geometry::GEN3, &EventBatch::default(), &[], 10);
    let mut src = hdf5::open(&path).unwrap();
    assert_eq!(src.len(), 0);
    assert_eq!(src.geometry(), Geometry::GEN3);
    assert!(src.container().index.is_none());
    assert!(!src.next_batch(&mut EventBatch::default(), 100).unwrap());
}

#[test]
fn many_chunks_build_a_multi_level_chunk_btree_that_reads_back() {
    // 64 chunks fill one B-tree leaf: 71 chunks need two leaves under a root node.
    let n = 16_384 * 70 + 5;
    let events: EventBatch = (0..n as i64)
        .map(|i| Event {
            t: 10 + i / 7,
            x: (i * 31 % 1280) as u16,
            y: (i / 50 % 720) as u16,
            p: (i % 3 == 0) as u8,
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("many.hdf5");
    write(&path, Geometry::GEN41, &events, &[], 100_000);
    let mut src = hdf5::open(&path).unwrap();
    assert_eq!(src.container().chunks.len(), 71);
    let (got, _) = read_all(&mut src).unwrap();
    assert_same_events(&got, &events, "71 chunks");
}

#[test]
fn events_the_codec_cannot_store_or_absurd_time_spans_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.hdf5");
    let wide: EventBatch = [Event { t: 0, x: 3000, y: 1, p: 0 }].into_iter().collect();
    let mut w: Box<dyn EventSink> = Box::new(hdf5::create(&path, Geometry::GEN41).unwrap());
    w.write_batch(&wide).unwrap();
    let e = w.finish().unwrap_err();
    assert!(e.to_string().contains("bad.hdf5") && e.to_string().contains("x = 3000"), "{e}");
    // A jump of 2^62 µs would need an index of 2^52 entries: refused, not allocated.
    let jump: EventBatch = [0, 1 << 62].iter().map(|&t| Event { t, x: 1, y: 1, p: 0 }).collect();
    let mut w = hdf5::create(&path, Geometry::GEN41).unwrap();
    let e = w.write_batch(&jump).unwrap_err();
    assert!(e.to_string().contains("time index"), "{e}");
}
