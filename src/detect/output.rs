//! Detections in FRED's `coordinates.txt` format, `time: x1, y1, x2, y2, id` (CRLF, as FRED's
//! files; times as FRED prints them, so that `k = round(t / 0.033333)` reads back the frame),
//! readable by every command that reads annotations.

use super::track::TrackedBox;
use crate::synth::dataset::fred_time;
use std::fmt::Write as _;

/// The text of a detections file; `boxes` sorted by (frame, id).
pub fn coordinates_text(boxes: &[TrackedBox]) -> String {
    let mut s = String::with_capacity(boxes.len() * 40);
    for b in boxes {
        let r = &b.bbox;
        let _ = write!(
            s,
            "{}: {}.0, {}.0, {}.0, {}.0, {}\r\n",
            fred_time(b.k),
            r.x1,
            r.y1,
            r.x2,
            r.y2,
            b.id
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::cluster::PixelBox;
    use crate::fred::annotations::{parse, ParseOptions};

    #[test]
    fn the_text_parses_back_as_annotations_with_the_same_frames_and_boxes() {
        let b = |k, id, x1| TrackedBox {
            k,
            id,
            bbox: PixelBox { x1, y1: 5, x2: x1 + 30, y2: 25 },
            frequency_hz: 200.0,
        };
        let boxes = [b(3, 1, 10), b(3, 2, 100), b(406, 1, 12)];
        let text = coordinates_text(&boxes);
        assert!(text.starts_with("0.099999: 10.0, 5.0, 40.0, 25.0, 1\r\n"), "{text}");
        let a = parse(&text, std::path::Path::new("d.txt"), ParseOptions::default()).unwrap();
        assert_eq!(a.tracks.len(), 2);
        assert_eq!(
            a.tracks[0].frames.iter().map(|f| (f.k, f.bbox.x1)).collect::<Vec<_>>(),
            vec![(3, 10.0), (406, 12.0)]
        );
        assert_eq!(a.tracks[1].frames[0].bbox.x2, 130.0);
    }
}
