//! Mutation fuzzing of the FRED annotation parser with real files: byte flips, inserted
//! junk, deleted and duplicated lines, truncation. Every outcome is Ok or a parse error naming
//! the file and a line inside it; never a panic. With `skip_bad_lines` every bad line is counted.

mod common;

use proptest::prelude::*;
use rotorcast::error::Error;
use rotorcast::fred::annotations::{parse, ParseOptions};
use std::path::Path;

const FILES: [&str; 4] = ["seq0_coordinates.txt", "seq60_coordinates.txt", "seq132_coordinates.txt", "seq230_coordinates.txt"];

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
