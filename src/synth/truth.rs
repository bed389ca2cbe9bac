//! Reading the ground truth a synthetic sequence was written with (`truth_rpm.csv`,
//! `truth_track.csv`, `distractors.csv`), for tools that compare estimates against it without the scene in memory.

use crate::csvio;
use crate::error::{Error, Result};
use crate::fred::annotations::BBox;
use std::collections::BTreeMap;
use std::path::Path;

/// The columns of `truth_rpm.csv`.
pub const RPM_COLUMNS: [&str; 7] =
    ["k", "time_s", "track_id", "rotor", "blades", "rpm", "mean_rpm"];
/// The columns of `truth_track.csv`.
pub const TRACK_COLUMNS: [&str; 5] = ["k", "time_s", "track_id", "cx", "cy"];
/// The columns of `distractors.csv`.
pub const DISTRACTOR_COLUMNS: [&str; 9] =
    ["kind", "id", "k", "time_s", "frequency_hz", "x1", "y1", "x2", "y2"];

/// The drone's RPM truth at one frame: mean over its rotors, and each rotor's.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameRpm {
    pub time_s: f64,
    pub blades: u32,
    pub mean_rpm: f64,
    pub rotor_rpm: Vec<f64>,
}

/// Call `row(fields, bad)` for each data line of a CSV whose first line must be the `columns`
/// and whose lines have as many fields (blank lines skipped, fields trimmed); `bad(msg)` makes an
/// error naming the file and line.
fn for_each_row(
    path: &Path,
    columns: &[&str],
    mut row: impl FnMut(&[&str], &dyn Fn(&str) -> Error) -> Result<()>,
) -> Result<()> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    let header = columns.join(",");
    let mut rows = csvio::records(&text, path);
    match rows.next().transpose()? {
        Some(h) if h.line == 1 && h.text.trim() == header => {}
        _ => return Err(Error::parse(path, 1, format!("expected header {header}"))),
    }
    let fields = columns.len();
    for r in rows {
        let r = r?;
        let bad = |m: &str| Error::parse(path, r.line, format!("{m}: {:?}", r.text));
        let f = r.fields();
        if f.len() != fields {
            return Err(bad(&format!("expected {fields} fields")));
        }
        row(&f, &bad)?;
    }
    Ok(())
}

/// `truth_rpm.csv` keyed by (track id, frame k). Errors name the file and line.
pub fn read_rpm(path: &Path) -> Result<BTreeMap<(u32, i64), FrameRpm>> {
    let mut out: BTreeMap<(u32, i64), FrameRpm> = BTreeMap::new();
    for_each_row(path, &RPM_COLUMNS, |f, bad| {
        let k: i64 = f[0].parse().map_err(|_| bad("bad frame index"))?;
        let time_s: f64 = f[1].parse().map_err(|_| bad("bad time"))?;
        let track: u32 = f[2].parse().map_err(|_| bad("bad track id"))?;
        let rotor: usize = f[3].parse().map_err(|_| bad("bad rotor index"))?;
        let blades: u32 = f[4].parse().map_err(|_| bad("bad blade count"))?;
        let rpm: f64 = f[5].parse().map_err(|_| bad("bad rpm"))?;
        let mean_rpm: f64 = f[6].parse().map_err(|_| bad("bad mean rpm"))?;
        let e = out.entry((track, k)).or_insert(FrameRpm {
            time_s,
            blades,
            mean_rpm,
            rotor_rpm: Vec::new(),
        });
        if rotor != e.rotor_rpm.len() {
            return Err(bad("rotor rows out of order"));
        }
        e.rotor_rpm.push(rpm);
        Ok(())
    })?;
    Ok(out)
}

/// `truth_track.csv` keyed by (track id, frame k): the true centre (x, y) in pixels.
pub fn read_track(path: &Path) -> Result<BTreeMap<(u32, i64), (f64, f64)>> {
    let mut out = BTreeMap::new();
    for_each_row(path, &TRACK_COLUMNS, |f, bad| {
        let k: i64 = f[0].parse().map_err(|_| bad("bad frame index"))?;
        let track: u32 = f[2].parse().map_err(|_| bad("bad track id"))?;
        let cx: f64 = f[3].parse().map_err(|_| bad("bad cx"))?;
        let cy: f64 = f[4].parse().map_err(|_| bad("bad cy"))?;
        out.insert((track, k), (cx, cy));
        Ok(())
    })?;
    Ok(out)
}

/// One row of `distractors.csv`: a lamp (static, `k` None, `frequency_hz` its flicker) or a
/// mover (`bird`, `branch`) at frame `k`.
#[derive(Clone, Debug, PartialEq)]
pub struct DistractorBox {
    pub kind: String,
    pub id: u32,
    pub k: Option<i64>,
    pub time_s: Option<f64>,
    pub frequency_hz: Option<f64>,
    pub bbox: BBox,
}

/// `distractors.csv`, in file order. Errors name the file and line.
pub fn read_distractors(path: &Path) -> Result<Vec<DistractorBox>> {
    let mut out = Vec::new();
    for_each_row(path, &DISTRACTOR_COLUMNS, |f, bad| {
        fn opt<T: std::str::FromStr>(
            v: &str,
            bad: &dyn Fn(&str) -> Error,
            what: &str,
        ) -> Result<Option<T>> {
            if v.is_empty() {
                return Ok(None);
            }
            v.parse().map(Some).map_err(|_| bad(&format!("bad {what}")))
        }
        let c = |i: usize| f[i].parse::<f64>().map_err(|_| bad("bad box coordinate"));
        out.push(DistractorBox {
            kind: f[0].to_string(),
            id: f[1].parse().map_err(|_| bad("bad id"))?,
            k: opt(f[2], bad, "frame index")?,
            time_s: opt(f[3], bad, "time")?,
            frequency_hz: opt(f[4], bad, "frequency")?,
            bbox: BBox { x1: c(5)?, y1: c(6)?, x2: c(7)?, y2: c(8)? },
        });
        Ok(())
    })?;
    Ok(out)
}
