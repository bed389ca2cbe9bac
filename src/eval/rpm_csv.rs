//! Reading RPM series from CSV: the output of `rotorcast rpm` (`k,time_s,track_id,rpm,samples`,
//! rpm empty when there is no estimate), so `eval` can score `kalman-rpm` from RPM computed
//! earlier or elsewhere. Columns are found by header name; extra columns are ignored. Blank lines
//! are skipped; fields are split at every comma (no quoting) and trimmed.

use crate::csvio;
use crate::error::{Error, Result};
use crate::fred::annotations::frame_index;
use crate::track::methods::{RotorRpmSeries, RpmSeries};
use std::path::Path;

/// Read an RPM CSV. Rows with an empty `rpm` are frames without an estimate (absent from the
/// series). A repeated (track, frame) keeps the later row, as annotations do.
pub fn read(path: &Path) -> Result<RpmSeries> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    parse(&text, path)
}

/// Read an RPM CSV and, when it has `rotor{i}_rpm` columns (`rotorcast rpm --per-rotor`), the
/// per-rotor RPM (empty cells are rotors without an estimate).
pub fn read_with_rotors(path: &Path) -> Result<(RpmSeries, Option<RotorRpmSeries>)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    let rpm = parse(&text, path)?;
    Ok((rpm, parse_rotors(&text, path)?))
}

/// The per-rotor columns of an RPM CSV, `None` when it has none.
pub fn parse_rotors(text: &str, path: &Path) -> Result<Option<RotorRpmSeries>> {
    let mut rows = csvio::records(text, path);
    let Some(header) = rows.next().transpose()? else { return Ok(None) };
    let cols = header.fields();
    let rotor_cols: Vec<usize> =
        (1..).map_while(|i| cols.iter().position(|c| *c == format!("rotor{i}_rpm"))).collect();
    if rotor_cols.is_empty() {
        return Ok(None);
    }
    let pos = |n: &str| {
        cols.iter()
            .position(|c| *c == n)
            .ok_or_else(|| Error::parse(path, 1, format!("header has no `{n}` column")))
    };
    let (ct, ci) = (pos("time_s")?, pos("track_id")?);
    let mut out = RotorRpmSeries::new();
    for row in rows {
        let row = row?;
        let f = row.fields();
        let bad = |m: String| Error::parse(path, row.line, m);
        let t: f64 =
            f.get(ct).and_then(|s| s.parse().ok()).ok_or_else(|| bad("bad time_s".into()))?;
        let id: u32 =
            f.get(ci).and_then(|s| s.parse().ok()).ok_or_else(|| bad("bad track_id".into()))?;
        let mut v = Vec::new();
        for &c in &rotor_cols {
            match f.get(c).copied().unwrap_or("") {
                "" => {}
                s => v.push(
                    s.parse::<f64>().ok().filter(|x| x.is_finite() && *x >= 0.0).ok_or_else(
                        || bad(format!("rotor rpm {s:?} is not a non-negative number")),
                    )?,
                ),
            }
        }
        out.insert((id, frame_index(t)), v);
    }
    Ok(Some(out))
}

pub fn parse(text: &str, path: &Path) -> Result<RpmSeries> {
    parse_column(text, path, "rpm")
}

/// Read the synthetic ground truth `truth_rpm.csv` (`k,time_s,track_id,rotor,blades,rpm,mean_rpm`):
/// the mean over the drone's rotors per (track, frame).
pub fn read_truth(path: &Path) -> Result<RpmSeries> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    parse_column(&text, path, "mean_rpm")
}

/// Parse a CSV with `time_s`, `track_id` and an RPM column named `rpm_col`.
pub fn parse_column(text: &str, path: &Path, rpm_col: &str) -> Result<RpmSeries> {
    let mut rows = csvio::records(text, path);
    let header = rows.next().transpose()?.ok_or_else(|| {
        Error::parse(path, 1, "empty file: expected a header `time_s,track_id,rpm`")
    })?;
    let cols = header.fields();
    let col = |name: &str| {
        cols.iter().position(|c| *c == name).ok_or_else(|| {
            Error::parse(path, 1, format!("header {:?} has no `{name}` column", header.text))
        })
    };
    let (ct, ci, cr) = (col("time_s")?, col("track_id")?, col(rpm_col)?);
    let mut out = RpmSeries::new();
    for row in rows {
        let row = row?;
        let line_no = row.line;
        let f = row.fields();
        let get = |c: usize| {
            f.get(c).copied().ok_or_else(|| {
                Error::parse(
                    path,
                    line_no,
                    format!("expected {} fields, got {}", cols.len(), f.len()),
                )
            })
        };
        let t: f64 = get(ct)?.parse().map_err(|_| {
            Error::parse(path, line_no, format!("time_s {:?} is not a number", f[ct]))
        })?;
        let id: u32 = get(ci)?.parse().map_err(|_| {
            Error::parse(path, line_no, format!("track_id {:?} is not an integer", f[ci]))
        })?;
        let rpm = get(cr)?;
        if !t.is_finite() || t < 0.0 {
            return Err(Error::parse(
                path,
                line_no,
                format!("time_s {t} is not a non-negative number"),
            ));
        }
        if rpm.is_empty() {
            out.remove(&(id, frame_index(t)));
            continue;
        }
        let v: f64 = rpm.parse().map_err(|_| {
            Error::parse(path, line_no, format!("{rpm_col} {rpm:?} is not a number"))
        })?;
        if !v.is_finite() || v < 0.0 {
            return Err(Error::parse(
                path,
                line_no,
                format!("{rpm_col} {v} is not a non-negative number"),
            ));
        }
        out.insert((id, frame_index(t)), v);
    }
    Ok(out)
}
