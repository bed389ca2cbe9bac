//! Reading RPM series from CSV: the output of `rotorcast rpm` (`time_s,track_id,rpm,samples`,
//! rpm empty when there is no estimate), so `eval` can score `kalman-rpm` from RPM computed
//! earlier or elsewhere. Columns are found by header name; extra columns are ignored.

use crate::error::{Error, Result};
use crate::fred::annotations::frame_index;
use crate::track::methods::RpmSeries;
use std::path::Path;

/// Read an RPM CSV. Rows with an empty `rpm` are frames without an estimate (absent from the
/// series). A repeated (track, frame) keeps the later row, as annotations do.
pub fn read(path: &Path) -> Result<RpmSeries> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    parse(&text, path)
}

pub fn parse(text: &str, path: &Path) -> Result<RpmSeries> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| Error::parse(path, 1, "empty file: expected a header `time_s,track_id,rpm`"))?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| {
        cols.iter()
            .position(|c| *c == name)
            .ok_or_else(|| Error::parse(path, 1, format!("header {header:?} has no `{name}` column")))
    };
    let (ct, ci, cr) = (col("time_s")?, col("track_id")?, col("rpm")?);
    let mut out = RpmSeries::new();
    for (i, line) in lines {
        let line_no = i + 1;
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |c: usize| f.get(c).copied().ok_or_else(|| Error::parse(path, line_no, format!("expected {} fields, got {}", cols.len(), f.len())));
        let t: f64 = get(ct)?.parse().map_err(|_| Error::parse(path, line_no, format!("time_s {:?} is not a number", f[ct])))?;
        let id: u32 = get(ci)?.parse().map_err(|_| Error::parse(path, line_no, format!("track_id {:?} is not an integer", f[ci])))?;
        let rpm = get(cr)?;
        if !t.is_finite() || t < 0.0 {
            return Err(Error::parse(path, line_no, format!("time_s {t} is not a non-negative number")));
        }
        if rpm.is_empty() {
            out.remove(&(id, frame_index(t)));
            continue;
        }
        let v: f64 = rpm.parse().map_err(|_| Error::parse(path, line_no, format!("rpm {rpm:?} is not a number")))?;
        if !v.is_finite() || v < 0.0 {
            return Err(Error::parse(path, line_no, format!("rpm {v} is not a non-negative number")));
        }
        out.insert((id, frame_index(t)), v);
    }
    Ok(out)
}
