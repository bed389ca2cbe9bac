//! FRED sequence folders: file discovery, ts_shift_us, and clear errors.

use crate::common;

use rotorcast::events::read_all;
use rotorcast::formats::OpenOptions;
use rotorcast::fred::annotations::ParseOptions;
use rotorcast::fred::sequence::{read_ts_shift, AnnotationFile, EventFileKind, Sequence};
use std::fs;

fn seq_dir(root: &std::path::Path, id: &str) -> std::path::PathBuf {
    let d = root.join(id);
    fs::create_dir_all(d.join("Event")).unwrap();
    fs::copy(common::vendored("seq60_coordinates.txt"), d.join("coordinates.txt")).unwrap();
    d
}

#[test]
fn raw_sequence_uses_the_tmp_index_shift() {
    let root = tempfile::tempdir().unwrap();
    let d = seq_dir(root.path(), "60");
    fs::copy(common::vendored("gen41_street_evt3.raw"), d.join("Event/events.raw")).unwrap();
    fs::write(
        d.join("Event/events.raw.tmp_index"),
        b"% Date 2024-01-01\n% ts_shift_us 11718000\n% end\n\x01\x02\x03",
    )
    .unwrap();
    let s = Sequence::open(&d, AnnotationFile::Coordinates).unwrap();
    assert_eq!(s.id, "60");
    assert_eq!(s.number(), Some(60));
    assert_eq!(s.events_kind, Some(EventFileKind::Raw));
    assert_eq!(s.ts_shift_us, Some(11_718_000));
    let mut src = s.open_events(&OpenOptions::default()).unwrap().unwrap();
    let (ev, _) = read_all(&mut *src).unwrap();
    assert_eq!(ev.len(), 219_596);
    assert_eq!(ev.t.iter().min(), Some(&656), "11 718 656 − 11 718 000");
    let a = s.read_annotations(ParseOptions::default()).unwrap();
    assert_eq!(a.tracks.len(), 2, "seq 60 has two drones");
    // Without the index the default EVT3 shift applies.
    fs::remove_file(d.join("Event/events.raw.tmp_index")).unwrap();
    let s = Sequence::open(&d, AnnotationFile::Coordinates).unwrap();
    assert_eq!(s.ts_shift_us, None);
    let (ev, _) = read_all(&mut *s.open_events(&OpenOptions::default()).unwrap().unwrap()).unwrap();
    assert_eq!(ev.t.iter().min(), Some(&4_096));
}

#[test]
fn hdf5_is_preferred_and_read_with_times_as_stored() {
    let root = tempfile::tempdir().unwrap();
    let d = seq_dir(root.path(), "7");
    fs::copy(common::vendored("gen41_street_evt3.raw"), d.join("Event/events.raw")).unwrap();
    fs::copy(common::vendored("hdf5/a_small_50k/events.hdf5"), d.join("Event/events.hdf5"))
        .unwrap();
    let s = Sequence::open(&d, AnnotationFile::Coordinates).unwrap();
    assert_eq!(s.events_kind, Some(EventFileKind::Hdf5));
    assert_eq!(s.ts_shift_us, None, "the raw file's index does not apply to the HDF5 file");
    let (ev, _) = read_all(&mut *s.open_events(&OpenOptions::default()).unwrap().unwrap()).unwrap();
    assert_eq!(ev.len(), 50_000);
    assert_eq!((ev.t[0], ev.t[49_999]), (1011, 1_257_691), "no time shift on HDF5 times");
    // An explicit shift (--event-time-offset-us) is subtracted.
    let opts = OpenOptions { ts_shift_us: Some(1000), ..OpenOptions::default() };
    let (ev, _) = read_all(&mut *s.open_events(&opts).unwrap().unwrap()).unwrap();
    assert_eq!(ev.t[0], 11);
    // A broken HDF5 file is an error naming it, not a panic.
    fs::write(d.join("Event/events.hdf5"), b"\x89HDF\r\n\x1a\n").unwrap();
    let e = s.open_events(&OpenOptions::default()).err().unwrap();
    assert!(e.to_string().contains("events.hdf5") && e.exit_code() == 2, "{e}");
}

#[test]
fn annotations_without_events_are_a_valid_sequence() {
    let root = tempfile::tempdir().unwrap();
    let d = seq_dir(root.path(), "230");
    let s = Sequence::open(&d, AnnotationFile::Coordinates).unwrap();
    assert_eq!(s.events, None);
    assert!(s.open_events(&OpenOptions::default()).unwrap().is_none());
}

#[test]
fn missing_folder_or_annotation_file_names_the_path() {
    let root = tempfile::tempdir().unwrap();
    let e = Sequence::open(&root.path().join("404"), AnnotationFile::Coordinates).unwrap_err();
    assert!(e.to_string().contains("404") && e.to_string().contains("no such folder"), "{e}");
    assert_eq!(e.exit_code(), 2);
    let d = seq_dir(root.path(), "5");
    let e = Sequence::open(&d, AnnotationFile::Rgb).unwrap_err();
    assert!(e.to_string().contains("coordinates_rgb.txt"), "{e}");
    fs::copy(d.join("coordinates.txt"), d.join("interpolated_coordinates.txt")).unwrap();
    let s = Sequence::open(&d, AnnotationFile::Interpolated).unwrap();
    assert!(s.annotations.ends_with("interpolated_coordinates.txt"));
}

#[test]
fn bad_ts_shift_is_an_error_naming_the_index() {
    let root = tempfile::tempdir().unwrap();
    let p = root.path().join("events.raw.tmp_index");
    fs::write(&p, b"% ts_shift_us twelve\n").unwrap();
    let e = read_ts_shift(&p).unwrap_err();
    assert!(e.to_string().contains("tmp_index") && e.to_string().contains("twelve"), "{e}");
    fs::write(&p, b"% ts_shift_us -9223372036854775808\n").unwrap();
    assert!(read_ts_shift(&p).unwrap_err().to_string().contains("out of range"));
    fs::write(&p, b"% other 1\n").unwrap();
    assert_eq!(read_ts_shift(&p).unwrap(), None);
}
