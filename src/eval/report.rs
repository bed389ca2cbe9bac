//! Reports of an [`Evaluation`]: the paper-style table, the JSON (schema in docs/method.md),
//! per-sequence and per-window CSV, and the figures ([`super::plots`]). Files are written atomically
//! ([`crate::eval::output_path`]).

use crate::csvio;
use crate::error::{Error, Result};
use crate::eval::output_path::Staged;
use crate::eval::summary::HorizonSummary;
use crate::eval::{Evaluation, Outcome};
use crate::track::{Method, DT_S, HORIZONS};
use serde_json::{json, Map, Value};
use std::fmt::Write as _;
use std::path::Path;

pub use super::plots::write_plots;

/// The paper's table (FRED test split, pixels): ADE 0.4, ADE 0.8, FDE 0.4, FDE 0.8.
pub fn paper_row(m: Method) -> Option<[f64; 4]> {
    match m {
        Method::Linear => Some([16.45, 37.93, 32.90, 83.32]),
        Method::Kalman => Some([16.40, 37.08, 32.80, 81.54]),
        Method::KalmanRpm => Some([15.35, 34.85, 31.16, 77.76]),
        _ => None,
    }
}

/// Horizon label in seconds as docs/method.md §6 writes it ("0.4", "0.8").
pub fn horizon_label(h: usize) -> String {
    format!("{:.1}", h as f64 * DT_S)
}

/// `1 sequence`, `2 sequences`.
fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

fn cell(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.2}"))
}

/// The table laid out like the paper's: one row per method, ADE and FDE at 0.4 s and 0.8 s
/// (ours, then the paper's in brackets), window counts; then per-sequence medians \[quartiles\]
/// and the difference to `kalman` with its bootstrap interval.
pub fn table(ev: &Evaluation) -> String {
    let mut s = String::new();
    let n_seq = ev.sequences.len();
    let _ = writeln!(
        s,
        "Forecasting on {} ({}), pixels; mean over windows [paper, FRED test]",
        ev.split,
        plural(n_seq, "sequence", "sequences")
    );
    if matches!(ev.config.rpm_norm.range, crate::track::rpm_norm::RangeMode::Track { .. }) {
        let _ = writeln!(s, "note: rpm_norm.range = track (whole-track percentiles, look-ahead): RPM figures are OFFLINE, not forecasts");
    }
    let header = format!(
        "{:<17} {:>16} {:>16} {:>16} {:>16} {:>15}",
        "method", "ADE 0.4 s", "ADE 0.8 s", "FDE 0.4 s", "FDE 0.8 s", "windows 0.4/0.8"
    );
    let _ = writeln!(s, "{header}");
    let partial = ev.methods.iter().any(|m| m.shared.is_some());
    let nowhere: Vec<&crate::eval::MethodSummary> =
        ev.methods.iter().filter(|m| n_seq > 0 && m.unavailable.len() == n_seq).collect();
    for m in ev.methods.iter().filter(|m| !nowhere.iter().any(|x| x.method == m.method)) {
        let hs = m.shared.as_ref().unwrap_or(&m.horizons);
        let _ = writeln!(s, "{}", row(m.method, hs, true));
    }
    for m in &nowhere {
        let _ = writeln!(
            s,
            "{:<17} ran on no sequence ({}), left out of the comparison",
            m.method.name(),
            m.unavailable[0].1
        );
    }
    if partial {
        let common =
            ev.methods.iter().find_map(|m| m.shared.as_ref()).map_or(0, |h| h[0].sequences);
        let others = if nowhere.is_empty() { "all methods" } else { "all the other methods" };
        let _ = writeln!(s, "Compared on the windows every method shares: the {common} of {n_seq} sequences where {others} ran.");
        let _ = writeln!(
            s,
            "\nPer-method totals (each over the sequences where it ran; not comparable row to row)"
        );
        let _ = writeln!(s, "{header}");
        for m in &ev.methods {
            let mut r = row(m.method, &m.horizons, false);
            if !m.unavailable.is_empty() {
                let _ = write!(
                    r,
                    "  unavailable in {} of {}: {}",
                    m.unavailable.len(),
                    n_seq,
                    m.unavailable[0].1
                );
            }
            let _ = writeln!(s, "{r}");
        }
    }
    if !ev.failed.is_empty() {
        s.push('\n');
        s.push_str(&failure_list(ev));
    }
    if !ev.damage.is_empty() {
        let _ =
            writeln!(s, "\nDamaged event files ({}); RPM from them not scored:", ev.damage.len());
        for (id, d) in &ev.damage {
            let _ = writeln!(s, "  {id}: {}: {}", d.file.display(), d.description);
        }
    }
    if !ev.coverage.is_empty() {
        let _ = writeln!(s, "\nRPM coverage (annotated frames with an RPM):");
        for (id, c) in &ev.coverage {
            let tracks: Vec<String> =
                c.tracks.iter().map(|(t, (w, n))| format!("track {t} {w}/{n}")).collect();
            let _ = writeln!(s, "  {id}: {}; {}", c.describe(), tracks.join(", "));
        }
    }
    let _ = writeln!(s, "\nPer-sequence means: median [q1, q3]");
    for m in &ev.methods {
        let q = |h: &HorizonSummary, fde: bool| {
            let q = if fde { h.fde_per_sequence } else { h.ade_per_sequence };
            q.map_or("—".into(), |q| format!("{:.2} [{:.2}, {:.2}]", q.median, q.q1, q.q3))
        };
        let [h4, h8] = [&m.horizons[0], &m.horizons[1]];
        let _ = writeln!(
            s,
            "{:<17} ADE {} / {}   FDE {} / {}   ({})",
            m.method.name(),
            q(h4, false),
            q(h8, false),
            q(h4, true),
            q(h8, true),
            plural(h4.sequences, "sequence", "sequences")
        );
    }
    if ev.methods.iter().any(|m| m.vs_kalman.iter().any(Option::is_some)) {
        let _ = writeln!(s, "\nDifference to kalman (window mean, negative = better), 95% paired bootstrap interval over sequences");
        for m in &ev.methods {
            // Same column order as the table: ADE 0.4, ADE 0.8, FDE 0.4, FDE 0.8.
            let mut parts = Vec::new();
            for fde in [false, true] {
                for (hi, d) in m.vs_kalman.iter().enumerate() {
                    if let Some((a, f)) = d {
                        let (name, x) = if fde { ("FDE", f) } else { ("ADE", a) };
                        let l = horizon_label(HORIZONS[hi]);
                        parts.push(format!(
                            "{name} {l}: {:+.2} {}",
                            x.window_mean.estimate,
                            x.window_mean.bounds(|v| format!("{v:+.2}"))
                        ));
                    }
                }
            }
            if !parts.is_empty() {
                let n = m.vs_kalman.iter().flatten().next().map_or(0, |d| d.0.sequences);
                let _ = writeln!(
                    s,
                    "{:<17} {}  ({})",
                    m.method.name(),
                    parts.join("  "),
                    plural(n, "sequence", "sequences")
                );
            }
        }
    }
    s
}

/// `Failed sequences (N), not scored:` and one line per failure.
pub fn failure_list(ev: &Evaluation) -> String {
    let mut s = format!("Failed sequences ({}), not scored:\n", ev.failed.len());
    for f in &ev.failed {
        let _ = writeln!(s, "  {}: {}", f.id, f.error);
    }
    s
}

/// One table row: the four figures (with the paper's in brackets when `paper`), window counts.
fn row(m: Method, hs: &[HorizonSummary], paper: bool) -> String {
    let p = if paper { paper_row(m) } else { None };
    let [h4, h8] = [&hs[0], &hs[1]];
    let vals = [h4.ade, h8.ade, h4.fde, h8.fde];
    let mut row = format!("{:<17}", m.name());
    for (i, v) in vals.iter().enumerate() {
        let p = p.map_or(String::new(), |p| format!(" [{:.2}]", p[i]));
        let _ = write!(row, " {:>16}", format!("{}{}", cell(*v), p));
    }
    let _ = write!(row, " {:>15}", format!("{}/{}", h4.windows, h8.windows));
    row
}

fn horizon_json(h: &HorizonSummary) -> Value {
    json!({
        "ade": h.ade, "fde": h.fde, "windows": h.windows, "sequences": h.sequences,
        "ade_per_sequence": h.ade_per_sequence, "fde_per_sequence": h.fde_per_sequence,
        "step_mean": h.step_mean.iter().map(|v| if v.is_finite() { json!(v) } else { Value::Null }).collect::<Vec<_>>(),
    })
}

/// JSON per docs/method.md §6, plus quartiles, the bootstrap, unavailability, timings and config.
pub fn json(ev: &Evaluation) -> Value {
    let mut methods = Map::new();
    for m in &ev.methods {
        let mut o = Map::new();
        for h in &m.horizons {
            o.insert(horizon_label(h.horizon), horizon_json(h));
        }
        let mut vs = Map::new();
        for (hi, d) in m.vs_kalman.iter().enumerate() {
            if let Some((a, f)) = d {
                vs.insert(horizon_label(HORIZONS[hi]), json!({"ade": a, "fde": f}));
            }
        }
        if !vs.is_empty() {
            o.insert("vs_kalman".into(), Value::Object(vs));
        }
        o.insert(
            "unavailable".into(),
            json!(m
                .unavailable
                .iter()
                .map(|(id, why)| json!({"id": id, "reason": why}))
                .collect::<Vec<_>>()),
        );
        if let Some(shared) = &m.shared {
            let sh: Map<String, Value> =
                shared.iter().map(|h| (horizon_label(h.horizon), horizon_json(h))).collect();
            o.insert("shared".into(), Value::Object(sh));
        }
        if let Some(p) = paper_row(m.method) {
            o.insert(
                "paper".into(),
                json!({"0.4": {"ade": p[0], "fde": p[2]}, "0.8": {"ade": p[1], "fde": p[3]}}),
            );
        }
        methods.insert(m.method.name().into(), Value::Object(o));
    }
    let sequences: Vec<Value> = ev
        .sequences
        .iter()
        .map(|r| {
            let mut ms = Map::new();
            let mut unavailable = Map::new();
            for (m, o) in &r.methods {
                match o {
                    Outcome::Scored(hs) => {
                        let mut hm = Map::new();
                        for (hi, s) in hs.iter().enumerate() {
                            let (ade, fde) = s.mean().map_or((None, None), |(a, f)| (Some(a), Some(f)));
                            hm.insert(horizon_label(HORIZONS[hi]), json!({"ade": ade, "fde": fde, "windows": s.windows.len()}));
                        }
                        ms.insert(m.name().into(), Value::Object(hm));
                    }
                    Outcome::Unavailable(u) => {
                        unavailable.insert(m.name().into(), json!(u.to_string()));
                    }
                }
            }
            json!({"id": r.id, "tracks": r.tracks, "frames": r.frames, "replaced": r.replaced, "methods": ms, "unavailable": unavailable, "damage": ev.damage.get(&r.id), "rpm_coverage": ev.coverage.get(&r.id)})
        })
        .collect();
    let timings: Map<String, Value> =
        ev.timings.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
    let failed: Vec<Value> = ev.failed.iter().map(|f| json!({"id": f.id, "error": f.error, "file": f.file, "at": f.at, "damage": ev.damage.get(&f.id)})).collect();
    json!({"split": ev.split, "methods": methods, "sequences": sequences, "failed": failed, "timings_s": timings, "config": ev.config, "provenance": ev.provenance})
}

pub fn json_bytes(ev: &Evaluation) -> Result<Vec<u8>> {
    let mut text =
        serde_json::to_vec_pretty(&json(ev)).map_err(|e| Error::Runtime(format!("JSON: {e}")))?;
    text.push(b'\n');
    Ok(text)
}

pub fn write_json(ev: &Evaluation, path: &Path) -> Result<()> {
    let mut set = Staged::default();
    set.add(path, &json_bytes(ev)?)?;
    set.commit()
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v:.6}"))
}

/// `sequence,method,horizon_s,windows,ade,fde,available,error,rpm_frames,annotated_frames`; unavailable methods get a row
/// with `available=false` and empty errors; failed sequences get such rows for every method,
/// with the error. `rpm_frames`/`annotated_frames`: the sequence's RPM coverage when the run
/// needed RPM (empty otherwise).
pub fn sequence_csv(ev: &Evaluation, path: &Path) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "sequence",
        "method",
        "horizon_s",
        "windows",
        "ade",
        "fde",
        "available",
        "error",
        "rpm_frames",
        "annotated_frames",
    ])
    .map_err(csvio::write_err(path))?;
    for r in &ev.sequences {
        let cov = ev.coverage.get(&r.id);
        let coverage = [
            cov.map_or(String::new(), |c| c.with_rpm.to_string()),
            cov.map_or(String::new(), |c| c.frames.to_string()),
        ];
        for (m, o) in &r.methods {
            for (hi, &h) in HORIZONS.iter().enumerate() {
                let rec = match o {
                    Outcome::Scored(hs) => {
                        let s = &hs[hi];
                        let mean = s.mean();
                        [
                            r.id.clone(),
                            m.name().into(),
                            horizon_label(h),
                            s.windows.len().to_string(),
                            opt(mean.map(|x| x.0)),
                            opt(mean.map(|x| x.1)),
                            "true".into(),
                            String::new(),
                            coverage[0].clone(),
                            coverage[1].clone(),
                        ]
                    }
                    Outcome::Unavailable(_) => [
                        r.id.clone(),
                        m.name().into(),
                        horizon_label(h),
                        "0".into(),
                        String::new(),
                        String::new(),
                        "false".into(),
                        String::new(),
                        coverage[0].clone(),
                        coverage[1].clone(),
                    ],
                };
                w.write_record(&rec).map_err(csvio::write_err(path))?;
            }
        }
    }
    for f in &ev.failed {
        for m in &ev.methods {
            for &h in &HORIZONS {
                let rec = [
                    f.id.clone(),
                    m.method.name().into(),
                    horizon_label(h),
                    "0".into(),
                    String::new(),
                    String::new(),
                    "false".into(),
                    f.error.clone(),
                    String::new(),
                    String::new(),
                ];
                w.write_record(&rec).map_err(csvio::write_err(path))?;
            }
        }
    }
    w.into_inner().map_err(|e| Error::write(path, e.into_error()))
}

/// `sequence,track,k,time_s,method,horizon_s,ade,fde`: one row per window, method and horizon.
pub fn window_csv(ev: &Evaluation, path: &Path) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["sequence", "track", "k", "time_s", "method", "horizon_s", "ade", "fde"])
        .map_err(csvio::write_err(path))?;
    for r in &ev.sequences {
        for (m, o) in &r.methods {
            let Outcome::Scored(hs) = o else { continue };
            for (hi, s) in hs.iter().enumerate() {
                let hl = horizon_label(HORIZONS[hi]);
                for win in &s.windows {
                    let t = crate::fred::annotations::frame_time_us(win.k) as f64 * 1e-6;
                    w.write_record([
                        r.id.as_str(),
                        &win.track.to_string(),
                        &win.k.to_string(),
                        &format!("{t:.6}"),
                        m.name(),
                        &hl,
                        &format!("{:.6}", win.ade),
                        &format!("{:.6}", win.fde),
                    ])
                    .map_err(csvio::write_err(path))?;
                }
            }
        }
    }
    w.into_inner().map_err(|e| Error::write(path, e.into_error()))
}

/// Both CSVs (`path` and its `.windows.csv`), staged into `set`.
pub fn stage_csv(ev: &Evaluation, path: &Path, windows: &Path, set: &mut Staged) -> Result<()> {
    set.add(path, &sequence_csv(ev, path)?)?;
    set.add(windows, &window_csv(ev, windows)?)
}
