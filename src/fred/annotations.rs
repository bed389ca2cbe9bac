//! FRED `coordinates.txt` parser.
//!
//! A line is `time: x1, y1, x2, y2[, id[, class]]`: time in seconds, corners in
//! pixels (top-left, bottom-right), an integer id that older files write as `1.0`, and a drone
//! model string. Four fields mean one drone with id 0; five mean no class. CRLF line ends and
//! blank lines are accepted. Two lines with the same id and frame index: the later one wins, and
//! the replacement is counted (docs/method.md §1). A line that does not parse is an error naming the
//! file and line, unless the caller asks to skip bad lines; skipped lines are counted, never
//! silently dropped.

use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// FRED's frame period in seconds as written in its files.
pub const FRAME_PERIOD_S: f64 = 0.033333;
/// Frame period in µs: frame k is at `t_k = 33333·k` µs exactly.
pub const FRAME_PERIOD_US: i64 = 33_333;
/// Latest annotation time accepted, s (≈ 11.6 days; FRED's sequences last minutes). Keeps
/// `k` below 3·10⁷ and `33333·k` (µs) below 10¹², far from overflow in every later sum.
pub const MAX_TIME_S: f64 = 1e6;
/// Largest box coordinate magnitude accepted, px: boxes may extend past the sensor, but not
/// by more than 2^20 px (64× the largest sensor side), so pixel arithmetic on them is exact.
pub const MAX_COORD_PX: f64 = (1u32 << 20) as f64;

/// Frame index of an annotation time: `k = round(t / 0.033333)`.
pub fn frame_index(t_s: f64) -> i64 {
    (t_s / FRAME_PERIOD_S).round() as i64
}

/// Time of frame k in µs (saturating: parsed files keep `k` far below overflow).
pub fn frame_time_us(k: i64) -> i64 {
    FRAME_PERIOD_US.saturating_mul(k)
}

/// An axis-aligned box in pixels, as annotated (floats, may extend past the sensor).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BBox {
    pub x1: f64,
    pub y1: f64,
    pub x2: f64,
    pub y2: f64,
}

impl BBox {
    pub fn center(&self) -> (f64, f64) {
        ((self.x1 + self.x2) / 2.0, (self.y1 + self.y2) / 2.0)
    }

    /// Intersection over union; 0 for boxes that do not overlap or have no area.
    pub fn iou(&self, o: &BBox) -> f64 {
        let w = (self.x2.min(o.x2) - self.x1.max(o.x1)).max(0.0);
        let h = (self.y2.min(o.y2) - self.y1.max(o.y1)).max(0.0);
        let inter = w * h;
        let area = |b: &BBox| (b.x2 - b.x1).max(0.0) * (b.y2 - b.y1).max(0.0);
        let union = area(self) + area(o) - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }
}

/// One annotated frame of one track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub k: i64,
    pub bbox: BBox,
}

/// All annotated frames of one drone id, sorted by frame index.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    pub id: u32,
    /// Drone model from the first line that names one (`None` in 4- and 5-field files).
    pub class: Option<String>,
    pub frames: Vec<Frame>,
}

impl Track {
    /// Maximal runs of consecutive frame indices; a missing frame ends a segment.
    pub fn segments(&self) -> Vec<&[Frame]> {
        let mut out = Vec::new();
        let mut start = 0;
        for i in 1..=self.frames.len() {
            if i == self.frames.len() || self.frames[i].k != self.frames[i - 1].k + 1 {
                if i > start {
                    out.push(&self.frames[start..i]);
                }
                start = i;
            }
        }
        out
    }
}

/// A parsed annotation file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Annotations {
    /// Tracks sorted by id.
    pub tracks: Vec<Track>,
    /// Lines whose (id, frame) was already annotated earlier in the file (the later line won).
    pub replaced: usize,
    /// Lines skipped as unparsable (only with [`ParseOptions::skip_bad_lines`]).
    pub skipped: Vec<(usize, String)>,
    /// Number of annotation lines read (non-blank).
    pub lines: usize,
}

impl Annotations {
    pub fn frame_count(&self) -> usize {
        self.tracks.iter().map(|t| t.frames.len()).sum()
    }

    pub fn track(&self, id: u32) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == id)
    }
}

#[derive(Clone, Copy, Debug, Default)]
pub struct ParseOptions {
    /// Skip (and count) lines that do not parse instead of failing.
    pub skip_bad_lines: bool,
}

/// Read and parse an annotation file.
pub fn read(path: &Path, opts: ParseOptions) -> Result<Annotations> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count();
        Error::parse(path, line, "not valid UTF-8 text")
    })?;
    parse(text, path, opts)
}

/// Parse annotation text; `path` is only used in error messages.
pub fn parse(text: &str, path: &Path, opts: ParseOptions) -> Result<Annotations> {
    struct Building {
        class: Option<String>,
        frames: BTreeMap<i64, BBox>,
    }
    let mut tracks: BTreeMap<u32, Building> = BTreeMap::new();
    let mut out = Annotations::default();
    for (i, raw) in text.split('\n').enumerate() {
        let line_no = i + 1;
        let line = raw.strip_suffix('\r').unwrap_or(raw);
        if line.trim().is_empty() {
            continue;
        }
        out.lines += 1;
        let parsed = match parse_line(line) {
            Ok(p) => p,
            Err(msg) if opts.skip_bad_lines => {
                out.skipped.push((line_no, msg));
                continue;
            }
            Err(msg) => return Err(Error::parse(path, line_no, msg)),
        };
        let track = tracks
            .entry(parsed.id)
            .or_insert_with(|| Building { class: None, frames: BTreeMap::new() });
        if track.class.is_none() {
            track.class = parsed.class;
        }
        if track.frames.insert(frame_index(parsed.t), parsed.bbox).is_some() {
            out.replaced += 1;
        }
    }
    out.tracks = tracks
        .into_iter()
        .map(|(id, b)| Track {
            id,
            class: b.class,
            frames: b.frames.into_iter().map(|(k, bbox)| Frame { k, bbox }).collect(),
        })
        .collect();
    Ok(out)
}

struct Line {
    t: f64,
    bbox: BBox,
    id: u32,
    class: Option<String>,
}

fn parse_line(line: &str) -> std::result::Result<Line, String> {
    let (time, rest) = line
        .split_once(':')
        .ok_or_else(|| format!("expected `time: x1, y1, x2, y2[, id[, class]]`, got {line:?}"))?;
    let t = parse_number(time, "time")?;
    if t < 0.0 {
        return Err(format!("negative time {t}"));
    }
    if t > MAX_TIME_S {
        return Err(format!("time {t} s is past the {MAX_TIME_S} s an annotation may have"));
    }
    let fields: Vec<&str> = rest.split(',').map(str::trim).collect();
    if !(4..=6).contains(&fields.len()) {
        return Err(format!(
            "expected 4, 5 or 6 comma-separated fields after the time, got {}",
            fields.len()
        ));
    }
    let c = |i: usize, name: &str| {
        let v = parse_number(fields[i], name)?;
        if v.abs() > MAX_COORD_PX {
            return Err(format!(
                "{name} {v} is more than {MAX_COORD_PX} px from the sensor origin"
            ));
        }
        Ok(v)
    };
    let bbox = BBox { x1: c(0, "x1")?, y1: c(1, "y1")?, x2: c(2, "x2")?, y2: c(3, "y2")? };
    if bbox.x2 < bbox.x1 || bbox.y2 < bbox.y1 {
        return Err(format!(
            "box corners out of order: ({}, {}) .. ({}, {})",
            bbox.x1, bbox.y1, bbox.x2, bbox.y2
        ));
    }
    let id = match fields.get(4) {
        None => 0,
        Some(s) => {
            let v = parse_number(s, "id")?;
            if v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64 {
                return Err(format!("id {s:?} is not a non-negative integer"));
            }
            v as u32
        }
    };
    let class = match fields.get(5) {
        None => None,
        Some(&"") => return Err("empty class field".into()),
        Some(s) => Some(s.to_string()),
    };
    Ok(Line { t, bbox, id, class })
}

fn parse_number(s: &str, name: &str) -> std::result::Result<f64, String> {
    let s = s.trim();
    let v: f64 = s.parse().map_err(|_| format!("{name} {s:?} is not a number"))?;
    if !v.is_finite() {
        return Err(format!("{name} {s:?} is not finite"));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(text: &str) -> Result<Annotations> {
        parse(text, Path::new("t.txt"), ParseOptions::default())
    }

    #[test]
    fn six_field_lines_give_tracks_with_ids_and_classes() {
        let a = p("0.0: 1, 2, 11, 22, 3, DJI Mini 2\r\n0.033333: 2, 3, 12, 23, 3, DJI Mini 2\r\n0.033333: 5, 5, 6, 6, 1, Betafpv air75\r\n").unwrap();
        assert_eq!(a.tracks.len(), 2);
        assert_eq!(a.tracks[0].id, 1);
        assert_eq!(a.tracks[0].class.as_deref(), Some("Betafpv air75"));
        assert_eq!(a.tracks[1].frames.len(), 2);
        assert_eq!(a.tracks[1].frames[1].k, 1);
        assert_eq!(a.tracks[1].frames[1].bbox.center(), (7.0, 13.0));
    }

    #[test]
    fn four_fields_mean_track_zero_and_float_ids_are_integers() {
        let a = p("1.0: 0, 0, 1, 1\n").unwrap();
        assert_eq!(a.tracks[0].id, 0);
        assert_eq!(a.tracks[0].class, None);
        let a = p("1.0: 0, 0, 1, 1, 2.0\n").unwrap();
        assert_eq!(a.tracks[0].id, 2);
        assert!(p("1.0: 0, 0, 1, 1, 2.5\n").is_err());
    }

    #[test]
    fn a_repeated_frame_is_replaced_by_the_later_line_and_counted() {
        let a = p("0.1: 0, 0, 1, 1\n0.099999: 5, 5, 6, 6\n").unwrap();
        assert_eq!(a.replaced, 1);
        assert_eq!(a.tracks[0].frames.len(), 1);
        assert_eq!(a.tracks[0].frames[0].bbox.x1, 5.0);
        assert_eq!(a.tracks[0].frames[0].k, 3);
    }

    #[test]
    fn a_bad_line_names_its_line_number_or_is_counted_when_skipping() {
        let text = "0.0: 0, 0, 1, 1\n\n0.033333: 0, zero, 1, 1\n";
        let err = p(text).unwrap_err().to_string();
        assert!(err.starts_with("t.txt:3: y1 \"zero\" is not a number"), "{err}");
        let a = parse(text, Path::new("t.txt"), ParseOptions { skip_bad_lines: true }).unwrap();
        assert_eq!(a.skipped.len(), 1);
        assert_eq!(a.skipped[0].0, 3);
        assert_eq!(a.frame_count(), 1);
        assert!(p("0.0 0, 0, 1, 1\n").is_err());
        assert!(p("0.0: 0, 0, 1\n").is_err());
        assert!(p("0.0: 3, 0, 1, 1\n").is_err());
        assert!(p("nan: 0, 0, 1, 1\n").is_err());
    }

    #[test]
    fn segments_split_at_missing_frames() {
        let a = p("0.0: 0,0,1,1\n0.033333: 0,0,1,1\n0.099999: 0,0,1,1\n0.133332: 0,0,1,1\n0.166665: 0,0,1,1\n").unwrap();
        let segs = a.tracks[0].segments();
        let lens: Vec<usize> = segs.iter().map(|s| s.len()).collect();
        assert_eq!(lens, vec![2, 3]);
        assert_eq!(segs[1][0].k, 3);
    }
}
