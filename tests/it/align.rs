//! `rotorcast align` finds the event-time offset of sequences written with known offsets, and
//! commands that pair events with annotations refuse times that do not overlap.

use rotorcast::events::{EventBatch, DEFAULT_BATCH};
use rotorcast::formats::{self, Format, OpenOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotorcast"))
}

fn synth(dir: &Path, seed: u64) -> PathBuf {
    let out = bin()
        .args([
            "--quiet",
            "synth",
            "--sequences",
            "1",
            "--duration",
            "6",
            "--drones",
            "1",
            "--noise-rate",
            "20000",
            "--seed",
        ])
        .arg(seed.to_string())
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "synth: {}", String::from_utf8_lossy(&out.stderr));
    dir.join("0")
}

/// A copy of sequence `seq` whose events are stored `offset_us` later, as HDF5 (which keeps
/// absolute 64-bit times); events that would fall before 0 are left out.
fn shifted_copy(seq: &Path, offset_us: i64, to: &Path) -> PathBuf {
    std::fs::create_dir_all(to.join("Event")).unwrap();
    std::fs::copy(seq.join("coordinates.txt"), to.join("coordinates.txt")).unwrap();
    let mut src = formats::open(&seq.join("Event/events.raw"), &OpenOptions::default()).unwrap();
    let mut sink =
        formats::create(&to.join("Event/events.hdf5"), Format::Hdf5, src.geometry()).unwrap();
    let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
    while src.next_batch(&mut b, DEFAULT_BATCH).unwrap() {
        let mut out = EventBatch::with_capacity(b.len());
        for e in b.iter().filter(|e| e.t + offset_us >= 0) {
            out.push(rotorcast::events::Event { t: e.t + offset_us, ..e });
        }
        sink.write_batch(&out).unwrap();
    }
    sink.finish().unwrap();
    to.to_path_buf()
}

fn align(seq: &Path) -> serde_json::Value {
    let out = bin().args(["align", "--json", "--sequence"]).arg(seq).output().unwrap();
    assert!(out.status.success(), "align: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn align_recovers_known_offsets_within_one_frame() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(&dir.path().join("synth"), 4);
    // 0, a clock 5000 s ahead (as the HDF5 fixture's), 2 s behind, and a non-multiple of a frame.
    for offset in [0i64, 5_000_000_000, -2_000_000, 1_234_567] {
        let copy = shifted_copy(&seq, offset, &dir.path().join(format!("off{offset}")));
        let a = align(&copy);
        let found = a["offset_us"].as_i64().unwrap();
        assert!((found - offset).abs() <= 33_333, "offset {offset}: found {found} ({a})");
        assert_eq!(a["confident"], true, "offset {offset}: {a}");
        assert!(a["contrast"].as_f64().unwrap() > 0.3, "{a}");
        let text = bin().args(["align", "--sequence"]).arg(&copy).output().unwrap();
        let text = String::from_utf8(text.stdout).unwrap();
        assert!(text.contains(&format!("--event-time-offset-us {found}")), "{text}");
    }
}

fn run(args: &[&str], seq: &Path) -> std::process::Output {
    bin().args(["--backend", "cpu"]).args(args).arg("--sequence").arg(seq).output().unwrap()
}

#[test]
fn times_that_do_not_overlap_are_an_error_naming_both_ranges_and_coverage_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(&dir.path().join("synth"), 6);
    let far = shifted_copy(&seq, 5_000_000_000, &dir.path().join("far"));
    let want = "event times and annotation times do not overlap (events 5000.0";
    for args in [&["rpm", "--out", "-"][..], &["eval", "--methods", "linear,kalman,kalman-rpm"][..]]
    {
        let out = run(args, &far);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(want)
                && err.contains("annotations 0.000 .. ")
                && err.contains("rotorcast align"),
            "{args:?}: {err}"
        );
        assert!(err.contains("events.hdf5"), "{err}");
    }
    // With the offset align finds, the same sequence is scored and its coverage reported.
    let offset = align(&far)["offset_us"].as_i64().unwrap().to_string();
    let json = dir.path().join("eval.json");
    let csv = dir.path().join("eval.csv");
    let out = bin()
        .args([
            "--backend",
            "cpu",
            "eval",
            "--methods",
            "linear,kalman,kalman-rpm",
            "--event-time-offset-us",
            &offset,
            "--sequence",
        ])
        .arg(&far)
        .arg("--json")
        .arg(&json)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("RPM coverage (annotated frames with an RPM):"), "{stdout}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let cov = &v["sequences"][0]["rpm_coverage"];
    let (with, frames) = (cov["with_rpm"].as_u64().unwrap(), cov["frames"].as_u64().unwrap());
    assert!(frames > 150 && with > frames / 2 && with <= frames, "{cov}");
    assert!(stdout.contains(&format!("{with}/{frames} frames")), "{stdout}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("sequence,method,horizon_s,windows,ade,fde,available,error,rpm_frames,annotated_frames\n"), "{text}");
    assert!(text.lines().nth(1).unwrap().ends_with(&format!(",{with},{frames}")), "{text}");
}

#[test]
fn times_that_partly_overlap_warn_with_both_ranges() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synth(&dir.path().join("synth"), 8);
    // Stored 2 s early: the first 2 s of events are gone, and the annotations' last 2 s have none.
    let early = shifted_copy(&seq, -2_000_000, &dir.path().join("early"));
    let out = run(&["rpm", "--out", "-"], &early);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("annotated frames lie outside the events' times (events 0.0")
            && err.contains("annotations 0.000 .. "),
        "{err}"
    );
}
