//! docs/host.md's `rpm` memory bound ("Memory bounds") holds on a dense many-drone scene: the
//! peak RSS that `rpm` reports is under the formula evaluated at the data-dependent terms it
//! reports (K, D, J), and the track buffers' slots are within `9/8 × K + 2 × 9216 × D`.
#![cfg(target_os = "linux")]

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotorcast"))
}

/// The number after `word` in `line` (digits and a decimal point).
fn after(line: &str, word: &str) -> f64 {
    let rest =
        &line[line.find(word).unwrap_or_else(|| panic!("{word:?} not in {line:?}")) + word.len()..];
    let num: String =
        rest.trim_start().chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
    num.parse().unwrap_or_else(|_| panic!("no number after {word:?} in {line:?}"))
}

/// The number before `word` in `line`.
fn before(line: &str, word: &str) -> f64 {
    let head = &line[..line.find(word).unwrap_or_else(|| panic!("{word:?} not in {line:?}"))];
    let num: String =
        head.trim_end().chars().rev().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
    num.chars()
        .rev()
        .collect::<String>()
        .parse()
        .unwrap_or_else(|_| panic!("no number before {word:?} in {line:?}"))
}

#[test]
fn rpm_peak_rss_is_under_the_readme_bound_on_thirty_drones() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d30");
    let synth = bin()
        .args([
            "--quiet",
            "synth",
            "--sequences",
            "1",
            "--duration",
            "0.6",
            "--drones",
            "30",
            "--seed",
            "5",
            "--out",
        ])
        .arg(&data)
        .output()
        .unwrap();
    assert!(synth.status.success(), "synth: {}", String::from_utf8_lossy(&synth.stderr));
    let out = bin()
        .args(["--backend", "cpu", "--threads", "2", "rpm", "--sequence"])
        .arg(data.join("0"))
        .arg("--out")
        .arg(dir.path().join("rpm.csv"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "rpm: {stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("rpm: memory:"))
        .unwrap_or_else(|| panic!("no memory line in {stderr}"));
    let events = before(stderr.lines().find(|l| l.contains(" events, ")).unwrap(), "events,");
    let jobs = before(stderr.lines().find(|l| l.contains(" jobs, ")).unwrap(), "jobs, ");
    let kept = after(line, "kept at most");
    let slots = after(line, "events in");
    let drones = after(line, "for at most");
    let largest_job = after(line, "largest job");
    let rss_mb = after(line, "peak RSS");
    println!("{line}");
    // A dense scene: the track buffers are most of the memory, so the bound is tested where
    // it matters (30 drones: ≈ 1 M events/s each inside their boxes).
    assert!(events > 15e6, "{events} events");
    assert!(kept > 2e6, "{kept} events kept");
    assert_eq!(drones, 30.0);
    // Slots: each track's kept events in 8192-event chunks of 9216 slots, a partly filled
    // last chunk and one spare.
    assert!(slots <= 9.0 / 8.0 * kept + 2.0 * 9216.0 * drones, "{slots} slots for {kept} kept");
    // docs/host.md's formula, in bytes, with T = 2, B = 131 072, C = 16, and E the events of one
    // chunk (`CHUNK_BYTES`, 32 KiB) of this file (from its bytes per event, doubled for uneven
    // chunks).
    let file_bytes = std::fs::metadata(data.join("0/Event/events.raw")).unwrap().len() as f64;
    let chunk = rotorcast::formats::parallel::CHUNK_BYTES as f64;
    let e = 2.0 * chunk / (file_bytes / events);
    let (t, b, c, n) = (2.0, 131_072.0, 16.0, 1_048_576.0);
    let p0 = 32e6;
    let reading = 2.0 * c * (chunk + e * 13.0);
    let double_buffer = 2.0 * b * 13.0;
    let tracks = 12.0 * (9.0 / 8.0 * kept + 2.0 * 9216.0 * drones);
    let batches = 2.0 * 8.0 * (n + largest_job);
    // Boxes of the synthetic drones are under 200 × 200 pixels.
    let scratch = t * 20.0 * 200.0 * 200.0;
    let rows = 300.0 * jobs;
    let bound_mb = (p0 + reading + double_buffer + tracks + batches + scratch + rows) / 1e6;
    println!("peak RSS {rss_mb} MB, docs/host.md bound {bound_mb:.1} MB (E = {e:.0})");
    assert!(
        rss_mb <= bound_mb,
        "peak RSS {rss_mb} MB over the docs/host.md bound {bound_mb:.1} MB: {line}"
    );
    // And the bound is not loose by orders of magnitude: the track buffers are resident.
    assert!(
        rss_mb >= 12.0 * kept / 1e6,
        "peak RSS {rss_mb} MB below the kept events' {} MB",
        12.0 * kept / 1e6
    );
}
