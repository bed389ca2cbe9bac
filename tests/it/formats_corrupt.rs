//! Corrupt input gives a typed error naming the file and the byte offset, never a panic.

use crate::common;

use rotorcast::error::Error;
use rotorcast::events::{read_all, Event, EventBatch, Geometry};
use rotorcast::formats::{self, Format, OpenOptions};
use std::path::Path;

fn decode_err(label: &str, bytes: Vec<u8>) -> Error {
    decode_with(label, bytes, &OpenOptions::default())
}

fn decode_with(label: &str, bytes: Vec<u8>, opts: &OpenOptions) -> Error {
    let p = Path::new(label);
    match formats::open_bytes(p, bytes, opts) {
        Err(e) => e,
        Ok(mut src) => read_all(&mut *src).expect_err("expected a decode error"),
    }
}

fn sample(format: Format) -> Vec<u8> {
    let ev: EventBatch = (0..1000)
        .map(|i| Event { t: 10 * i, x: (i % 640) as u16, y: (i % 480) as u16, p: (i % 2) as u8 })
        .collect();
    formats::encode_to_vec(format, Geometry::GEN3, &ev, &[]).unwrap()
}

fn header_len(bytes: &[u8]) -> usize {
    formats::header::read_header(&mut &bytes[..], Path::new("x")).unwrap().len as usize
}

/// A file cut inside a word: the reader hands out every event before it and reports the
/// cut as damage at the offset of the incomplete word; `strict` makes it that error.
#[test]
fn truncated_mid_word_is_damage_at_the_offset_of_the_stray_bytes() {
    for (format, word, label) in [
        (Format::Evt3, 2, "cut.raw"),
        (Format::Evt2, 4, "cut.raw"),
        (Format::Evt21, 8, "cut.raw"),
        (Format::Evt21Legacy, 8, "cut.raw"),
        (Format::Dat, 8, "cut.dat"),
    ] {
        let mut b = sample(format);
        let payload = header_len(&b) + if format == Format::Dat { 2 } else { 0 };
        b.truncate(b.len() - 1);
        let expect = payload + (b.len() - payload) / word * word;
        let mut src =
            formats::open_bytes(Path::new(label), b.clone(), &OpenOptions::default()).unwrap();
        let (events, _) = read_all(&mut *src).unwrap();
        assert!(events.len() >= 990, "{format}: {}", events.len());
        let r = src.damage().unwrap();
        assert!(r.is_damaged(), "{format}");
        let t = r.truncated.unwrap();
        assert_eq!((t.offset as usize, t.stray_bytes as usize), (expect, word - 1), "{format}");
        let strict = OpenOptions { strict: true, ..OpenOptions::default() };
        let mut src = formats::open_bytes(Path::new(label), b, &strict).unwrap();
        match read_all(&mut *src).expect_err("strict") {
            Error::Corrupt { path, offset, msg } => {
                assert_eq!(path, Path::new(label));
                assert_eq!(offset as usize, expect, "{format}: {msg}");
                assert!(msg.contains("truncated file?"), "{msg}");
            }
            e => panic!("{format}: {e}"),
        }
    }
}

#[test]
fn truncated_header_is_a_header_error_with_its_offset() {
    let b = sample(Format::Evt3);
    let e = decode_err("h.raw", b[..15].to_vec()).to_string();
    assert!(e.contains("h.raw") && e.contains("byte 10") && e.contains("no line end"), "{e}");
}

#[test]
fn real_fixture_truncated_at_an_odd_byte_is_damaged_at_the_end_only() {
    let p = common::vendored("gen41_street_evt3.raw");
    let mut b = std::fs::read(&p).unwrap();
    b.truncate(b.len() - 1001); // an odd cut
    let strict = OpenOptions { strict: true, ..OpenOptions::default() };
    let e = decode_with("street_cut.raw", b.clone(), &strict);
    let msg = e.to_string();
    assert!(
        msg.contains("street_cut.raw") && msg.contains(&format!("byte offset {}", b.len() - 1)),
        "{msg}"
    );
    assert_eq!(e.exit_code(), 2);
    // Without strict: the only damage is the cut (no sign in the data before it).
    let mut src =
        formats::open_bytes(Path::new("street_cut.raw"), b.clone(), &OpenOptions::default())
            .unwrap();
    read_all(&mut *src).unwrap();
    let r = src.damage().unwrap();
    assert_eq!(
        (r.time_jumps, r.time_reversals, r.out_of_sensor, r.truncated.map(|t| t.offset)),
        (0, 0, 0, Some(b.len() as u64 - 1))
    );
}

#[test]
fn dat_without_type_bytes_or_with_other_types_is_corrupt() {
    let b = b"% Version 2\n% Width 640\n% Height 480\n".to_vec();
    let n = b.len() as u64;
    match decode_err("x.dat", b.clone()) {
        Error::Corrupt { offset, .. } => assert_eq!(offset, n),
        e => panic!("{e}"),
    }
    let mut c = b.clone();
    c.extend_from_slice(&[0x0D, 0x10]);
    match decode_err("x.dat", c) {
        Error::Corrupt { offset, msg, .. } => {
            assert_eq!(offset, n);
            assert!(msg.contains("0x0D"), "{msg}");
        }
        e => panic!("{e}"),
    }
}

#[test]
fn garbage_headers_are_header_errors() {
    for (bytes, want) in [
        (&b"% format EVT9\n\x00\x00"[..], "unknown `% format EVT9`"),
        (&b"% evt 4.0\n\x00\x00"[..], "unknown `% evt 4.0`"),
        (&b"% camera nice\n\x00\x00"[..], "no `% format` or `% evt`"),
        (&b"%evt 3.0\n"[..], "no `% ` header lines"),
    ] {
        let e = decode_err("g.raw", bytes.to_vec());
        assert!(matches!(e, Error::Header { .. }), "{e}");
        assert!(e.to_string().contains(want) && e.to_string().contains("g.raw"), "{e}");
    }
}

#[test]
fn missing_geometry_asks_for_the_flag() {
    let mut b = b"% evt 3.0\n% system_ID 99\n".to_vec();
    b.extend_from_slice(&[0x00, 0x80, 0x03, 0x00, 0x05, 0x20]); // TIME_HIGH 0, ADDR_Y 3, ADDR_X 5
    let e = decode_err("nogeo.raw", b.clone());
    assert!(e.to_string().contains("--geometry"), "{e}");
    let opts = OpenOptions { geometry: Some(Geometry::GEN3), ..Default::default() };
    let mut src = formats::open_bytes(Path::new("nogeo.raw"), b, &opts).unwrap();
    assert_eq!(src.geometry(), Geometry::GEN3);
    assert_eq!(read_all(&mut *src).unwrap().0.get(0), Event { t: 0, x: 5, y: 3, p: 0 });
}

#[test]
fn random_bytes_are_rejected_by_the_header() {
    let mut s = 7u64;
    let bytes: Vec<u8> = (0..100_000)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            (s >> 56) as u8
        })
        .collect();
    for label in ["rand.raw", "rand.dat", "rand.bin"] {
        let e = decode_err(label, bytes.clone());
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains(label), "{e}");
    }
}

#[test]
fn missing_files_and_folders_are_read_errors() {
    let e = formats::open(Path::new("/nonexistent/x.raw"), &OpenOptions::default()).err().unwrap();
    assert!(matches!(e, Error::Read { .. }) && e.to_string().contains("/nonexistent/x.raw"), "{e}");
    let e = formats::open(Path::new("tests"), &OpenOptions::default()).err().unwrap();
    assert!(e.to_string().contains("folder"), "{e}");
    let e = formats::open(Path::new("x/events.hdf5"), &OpenOptions::default()).err().unwrap();
    assert!(matches!(e, Error::Read { .. }) && e.to_string().contains("x/events.hdf5"), "{e}");
}
