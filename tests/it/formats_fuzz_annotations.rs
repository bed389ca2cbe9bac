//! Mutation fuzzing of the FRED annotation parser with real files: byte flips, inserted
//! junk, deleted and duplicated lines, truncation. Every outcome is Ok or a parse error naming
//! the file and a line inside it; never a panic. With `skip_bad_lines` every bad line is counted.

use crate::common;

use proptest::prelude::*;
use rotorcast::error::Error;
use rotorcast::fred::annotations::{parse, ParseOptions};
use std::path::Path;

const FILES: [&str; 4] = [
    "seq0_coordinates.txt",
    "seq60_coordinates.txt",
    "seq132_coordinates.txt",
    "seq230_coordinates.txt",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn mutated_annotations_never_panic(
        which in 0usize..4,
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..12),
        junk in prop::option::of((any::<prop::sample::Index>(), "[ -~\\r\\n]{1,20}")),
        drop_line in prop::option::of(any::<prop::sample::Index>()),
        cut in prop::option::of(any::<prop::sample::Index>()),
    ) {
        let path = common::vendored(FILES[which]);
        let mut bytes = std::fs::read(&path).unwrap();
        for (i, v) in &flips {
            let k = i.index(bytes.len());
            bytes[k] = *v;
        }
        if let Some((i, s)) = junk {
            let k = i.index(bytes.len());
            bytes.splice(k..k, s.into_bytes());
        }
        let mut text = String::from_utf8_lossy(&bytes).into_owned();
        if let Some(i) = drop_line {
            let lines: Vec<&str> = text.split('\n').collect();
            let k = i.index(lines.len());
            let mut v = lines.clone();
            let dup = v[k];
            v.insert(k, dup); // duplicate one line …
            v.remove((k + 1).min(v.len() - 1)); // … and drop its neighbour
            text = v.join("\n");
        }
        if let Some(c) = cut {
            let mut k = c.index(text.len() + 1);
            while !text.is_char_boundary(k) { k -= 1; }
            text.truncate(k);
        }
        let label = Path::new("fuzz_coordinates.txt");
        let n_lines = text.lines().count();
        match parse(&text, label, ParseOptions::default()) {
            Ok(a) => prop_assert!(a.lines <= n_lines),
            Err(Error::Parse { path, line, .. }) => {
                prop_assert_eq!(path.as_path(), label);
                prop_assert!(line >= 1 && line <= n_lines.max(1), "line {} of {}", line, n_lines);
            }
            Err(e) => prop_assert!(false, "unexpected error kind: {}", e),
        }
        let skipping = parse(&text, label, ParseOptions { skip_bad_lines: true });
        prop_assert!(skipping.is_ok(), "{:?}", skipping.err());
    }
}

/// Extreme numbers: every time or coordinate a float parser accepts.
fn extreme() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(1e13),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(-0.0),
        Just(1e6),
        Just(1e6 + 1e-3),
        Just(9.2e18),
        Just((1u64 << 20) as f64),
        Just((1u64 << 20) as f64 + 1.0),
        -1e300f64..1e300,
        0.0f64..2e6,
        any::<f64>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Whatever the numbers, a parse is an error naming line 1 or gives frames whose times
    /// and boxes are inside the documented bounds (no wrapped `33333·k`).
    #[test]
    fn extreme_times_and_coordinates_are_bounded_or_rejected(t in extreme(), c in extreme(), d in extreme(), id in extreme()) {
        use rotorcast::fred::annotations::{frame_time_us, MAX_COORD_PX, MAX_TIME_S};
        let text = format!("{t:e}: {c:e}, 0, {d:e}, 10, {id:e}\n");
        let label = Path::new("extreme.txt");
        match parse(&text, label, ParseOptions::default()) {
            Ok(a) => {
                for tr in &a.tracks {
                    for f in &tr.frames {
                        let us = frame_time_us(f.k);
                        prop_assert!(us >= 0 && us as f64 <= MAX_TIME_S * 1e6 + 33_333.0, "{} µs from {}", us, text);
                        for v in [f.bbox.x1, f.bbox.y1, f.bbox.x2, f.bbox.y2] {
                            prop_assert!(v.abs() <= MAX_COORD_PX, "{} from {}", v, text);
                        }
                    }
                }
            }
            Err(Error::Parse { path, line, .. }) => {
                prop_assert_eq!(path.as_path(), label);
                prop_assert_eq!(line, 1);
            }
            Err(e) => prop_assert!(false, "unexpected error kind: {}", e),
        }
    }
}

/// The case: `1e13` s wrapped `33333·k` to a negative time with exit 0.
#[test]
fn an_annotation_time_of_1e13_is_a_parse_error_naming_the_line() {
    let e =
        parse("0.0: 0, 0, 1, 1\n1e13: 0, 0, 1, 1\n", Path::new("c.txt"), ParseOptions::default())
            .unwrap_err();
    assert!(matches!(e, Error::Parse { line: 2, .. }), "{e}");
    assert!(e.to_string().starts_with("c.txt:2: time"), "{e}");
    let e =
        parse("0.0: 0, 0, 1e300, 1\n", Path::new("c.txt"), ParseOptions::default()).unwrap_err();
    assert!(e.to_string().starts_with("c.txt:1: x2"), "{e}");
}
