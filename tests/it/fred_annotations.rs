//! The real FRED annotation files (vendored in tests/data, Apache-2.0) parse with the right
//! tracks, frames and replacement counts.

use rotorcast::fred::annotations::{read, ParseOptions};
use std::path::Path;

fn load(name: &str) -> rotorcast::fred::annotations::Annotations {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name);
    read(&p, ParseOptions::default()).unwrap()
}

#[test]
fn real_annotation_files_have_the_known_tracks_and_replacements() {
    // (file, lines, tracks, replaced): line counts from `wc -l`, replacements from docs/method.md §1.
    for (name, lines, tracks, replaced) in [
        ("seq0_coordinates.txt", 1790, 1, 1),
        ("seq60_coordinates.txt", 3655, 2, 0),
        ("seq132_coordinates.txt", 2637, 1, 12),
        ("seq230_coordinates.txt", 3673, 1, 11),
    ] {
        let a = load(name);
        assert_eq!(a.lines, lines, "{name} lines");
        assert_eq!(a.tracks.len(), tracks, "{name} tracks");
        assert_eq!(a.replaced, replaced, "{name} replaced");
        assert_eq!(
            a.frame_count() + a.replaced,
            a.lines,
            "{name}: every line is a frame or a replacement"
        );
    }
}

#[test]
fn seq60_has_drones_one_and_two_and_seq132_has_many_gaps() {
    let a = load("seq60_coordinates.txt");
    let ids: Vec<u32> = a.tracks.iter().map(|t| t.id).collect();
    assert_eq!(ids, vec![1, 2]);
    let first = &a.track(2).unwrap().frames[0];
    assert_eq!(first.k, 9); // 0.299997 s
    assert_eq!((first.bbox.x1, first.bbox.y2), (511.0, 273.0));
    let seq132 = load("seq132_coordinates.txt");
    let segs = seq132.tracks[0].segments();
    // FRED fixtures README: 222 gaps longer than one frame, so 223 segments.
    assert_eq!(segs.len(), 223);
    assert_eq!(load("seq0_coordinates.txt").tracks[0].frames[0].k, 406); // 13.533198 s
}
