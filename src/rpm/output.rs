//! The `rpm` command's CSV: `k,time_s,track_id,rpm,samples` (docs/method.md §6; `k` the frame
//! index, `t_k = k × 33 333 µs`), `rpm` empty when a job
//! has no estimate. Extra columns appear only for extra options: `confidence` with the refined
//! method, and with per-rotor output `rotors` then `rotor{i}_x,rotor{i}_y,rotor{i}_rpm,
//! rotor{i}_samples` for i = 1..=k (empty where a job found fewer rotors).

use super::{RpmEstimate, RpmMethod};
use std::io::Write;

/// Which columns to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Columns {
    pub method: RpmMethod,
    /// `Some(k)`: per-rotor columns for k rotors.
    pub rotors: Option<u32>,
}

pub fn header(c: &Columns) -> String {
    let mut h = String::from("k,time_s,track_id,rpm,samples");
    if c.method == RpmMethod::Refined {
        h.push_str(",confidence");
    }
    if let Some(k) = c.rotors {
        h.push_str(",rotors");
        for i in 1..=k {
            h.push_str(&format!(",rotor{i}_x,rotor{i}_y,rotor{i}_rpm,rotor{i}_samples"));
        }
    }
    h
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map(|v| format!("{v:.decimals$}")).unwrap_or_default()
}

pub fn row(r: &RpmEstimate, c: &Columns) -> String {
    let mut s = format!("{},{:.6},{},{},{}", r.k, r.time_s, r.track_id, opt(r.rpm, 3), r.samples);
    if c.method == RpmMethod::Refined {
        s.push(',');
        s.push_str(&opt(r.confidence, 4));
    }
    if let Some(k) = c.rotors {
        s.push_str(&format!(",{}", r.rotors.len()));
        for i in 0..k as usize {
            match r.rotors.get(i) {
                Some(q) => s.push_str(&format!(",{:.2},{:.2},{},{}", q.cx, q.cy, opt(q.rpm, 3), q.samples)),
                None => s.push_str(",,,,"),
            }
        }
    }
    s
}

/// Write the header and one line per estimate.
pub fn write_csv(out: &mut dyn Write, rows: &[RpmEstimate], c: &Columns) -> std::io::Result<()> {
    writeln!(out, "{}", header(c))?;
    for r in rows {
        writeln!(out, "{}", row(r, c))?;
    }
    out.flush()
}
