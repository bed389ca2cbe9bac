//! `rotorcast tune` on the real FRED training annotations (seq 0 and 132 are in the canonical
//! train split): the objective never gets worse, the config reads back into `eval --config`,
//! and test-split ids are refused.

mod common;

use rotorcast::eval::tune::{objective, tune, TuneEvent};
use rotorcast::eval::SequenceInput;
use rotorcast::fred::annotations::{read, ParseOptions};
use rotorcast::track::{Method, TrackConfig};
use std::process::Command;

fn input(s: u32) -> SequenceInput {
    let annotations = read(&common::vendored(&format!("seq{s}_coordinates.txt")), ParseOptions::default()).unwrap();
    SequenceInput { id: s.to_string(), annotations, ..Default::default() }
}

#[test]
fn coordinate_search_improves_kalman_on_training_annotations_and_skips_rpm_stages() {
    let inputs = [input(0), input(132)];
    let start = TrackConfig::default();
    let before = objective(&inputs, Method::Kalman, &start).unwrap();
    let mut events = Vec::new();
    let tuned = tune(&inputs, start, 2, |e| events.push(e.clone()));
    let after = objective(&inputs, Method::Kalman, &tuned).unwrap();
    assert!(after < before, "{after} !< {before}");
    assert!(tuned.validate().is_ok());
    // No RPM in annotation-only sequences: those stages are skipped, not tuned on nothing.
    assert!(events.contains(&TuneEvent::StageSkipped { method: Method::KalmanRpm }));
    assert!(events.contains(&TuneEvent::StageSkipped { method: Method::KalmanRpmRotor }));
    // Each accepted step lowered the objective.
    let mut last = f64::INFINITY;
    for e in &events {
        match e {
            TuneEvent::StageStart { objective, .. } => last = *objective,
            TuneEvent::Accepted { objective, .. } => {
                assert!(*objective < last);
                last = *objective;
            }
            _ => {}
        }
    }
}

#[test]
fn tune_writes_a_config_that_eval_reads_and_refuses_test_sequences() {
    let tmp = tempfile::tempdir().unwrap();
    for s in [0u32, 60, 132] {
        let d = tmp.path().join(s.to_string());
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy(common::vendored(&format!("seq{s}_coordinates.txt")), d.join("coordinates.txt")).unwrap();
    }
    let ids = tmp.path().join("ids.txt");
    std::fs::write(&ids, "0/\n132/\n").unwrap();
    let cfg = tmp.path().join("tuned.json");
    let bin = env!("CARGO_BIN_EXE_rotorcast");
    let out = Command::new(bin).args(["--quiet", "tune", "--rounds", "1", "--fred"]).arg(tmp.path()).arg("--split").arg(&ids).arg("--out").arg(&cfg).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let tuned = TrackConfig::read(&cfg).unwrap();
    assert_ne!(tuned, TrackConfig::default());
    let out = Command::new(bin).args(["--quiet", "eval", "--methods", "kalman", "--sequence"]).arg(tmp.path().join("0")).arg("--config").arg(&cfg).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Sequence 60 is in the canonical test split.
    std::fs::write(&ids, "0/\n60/\n").unwrap();
    let out = Command::new(bin).args(["--quiet", "tune", "--fred"]).arg(tmp.path()).arg("--split").arg(&ids).arg("--out").arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sequence 60 is in a FRED test split"));
    let out = Command::new(bin).args(["--quiet", "tune", "--split", "all", "--fred"]).arg(tmp.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "all without --synthetic");
}
