//! The `rpm` command's CSV: `k,time_s,track_id,rpm,samples` (docs/method.md §6; `k` the frame
//! index, `t_k = k × 33 333 µs`), `rpm` empty when a job
//! has no estimate. Extra columns appear only for extra options: `confidence` with the refined
//! method, and with per-rotor output `rotors` then `rotor{i}_x,rotor{i}_y,rotor{i}_rpm,
//! rotor{i}_samples` for i = 1..=k (empty where a job found fewer rotors).

use super::{RpmEstimate, RpmMethod};
use crate::csvio;
use serde::Serialize;
use std::io::Write;

/// Which columns to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Columns {
    pub method: RpmMethod,
    /// `Some(k)`: per-rotor columns for k rotors.
    pub rotors: Option<u32>,
}

/// The column names.
pub fn header(c: &Columns) -> Vec<String> {
    let mut h: Vec<String> = ["k", "time_s", "track_id", "rpm", "samples"].map(String::from).into();
    if c.method == RpmMethod::Refined {
        h.push("confidence".into());
    }
    if let Some(k) = c.rotors {
        h.push("rotors".into());
        for i in 1..=k {
            h.extend(["x", "y", "rpm", "samples"].map(|f| format!("rotor{i}_{f}")));
        }
    }
    h
}

/// The cells of one row: the first five always, `confidence` and the per-rotor cells where
/// `Columns` asks for them.
#[derive(Serialize)]
struct Row {
    k: i64,
    #[serde(serialize_with = "csvio::fixed::<6, _>")]
    time_s: f64,
    track_id: u32,
    #[serde(serialize_with = "csvio::fixed_opt::<3, _>")]
    rpm: Option<f64>,
    samples: u32,
    /// `Some(confidence)` with the refined method.
    #[serde(skip_serializing_if = "Option::is_none", serialize_with = "confidence")]
    confidence: Option<Option<f64>>,
    /// With per-rotor output: the number of rotors found, then one entry per column group.
    #[serde(skip_serializing_if = "Option::is_none")]
    rotors: Option<(usize, Vec<RotorCells>)>,
}

fn confidence<S: serde::Serializer>(v: &Option<Option<f64>>, s: S) -> Result<S::Ok, S::Error> {
    csvio::fixed_opt::<4, S>(&v.flatten(), s)
}

/// `rotor{i}_x,rotor{i}_y,rotor{i}_rpm,rotor{i}_samples`, all empty for a rotor not found.
#[derive(Serialize, Default)]
struct RotorCells {
    #[serde(serialize_with = "csvio::fixed_opt::<2, _>")]
    x: Option<f64>,
    #[serde(serialize_with = "csvio::fixed_opt::<2, _>")]
    y: Option<f64>,
    /// Empty for a rotor not found and for one found without an estimate.
    #[serde(serialize_with = "csvio::fixed_opt::<3, _>")]
    rpm: Option<f64>,
    samples: Option<u32>,
}

fn row(r: &RpmEstimate, c: &Columns) -> Row {
    let rotors = c.rotors.map(|k| {
        let cells = (0..k as usize)
            .map(|i| match r.rotors.get(i) {
                Some(q) => RotorCells {
                    x: Some(q.cx),
                    y: Some(q.cy),
                    rpm: q.rpm,
                    samples: Some(q.samples),
                },
                None => RotorCells::default(),
            })
            .collect();
        (r.rotors.len(), cells)
    });
    let confidence = (c.method == RpmMethod::Refined).then_some(r.confidence);
    Row {
        k: r.k,
        time_s: r.time_s,
        track_id: r.track_id,
        rpm: r.rpm,
        samples: r.samples,
        confidence,
        rotors,
    }
}

/// Write the header and one line per estimate.
pub fn write_csv(out: &mut dyn Write, rows: &[RpmEstimate], c: &Columns) -> std::io::Result<()> {
    let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(out);
    w.write_record(header(c)).map_err(csvio::io_error)?;
    for r in rows {
        w.serialize(row(r, c)).map_err(csvio::io_error)?;
    }
    w.flush()
}
