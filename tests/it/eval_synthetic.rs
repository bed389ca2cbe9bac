//! `eval` on a small synthetic sequence end to end: RPM is estimated from the events (paper
//! estimator), the true RPM feeds `oracle-rpm`, and every method is scored on the same windows.

use std::process::Command;

#[test]
fn every_method_runs_on_a_synthetic_sequence_on_the_same_windows() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_rotorcast");
    let root = tmp.path().join("syn");
    let out = Command::new(bin)
        .args([
            "--quiet",
            "synth",
            "--sequences",
            "1",
            "--duration",
            "3",
            "--drones",
            "1",
            "--seed",
            "5",
            "--out",
        ])
        .arg(&root)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json = tmp.path().join("e.json");
    let out = Command::new(bin)
        .args(["--quiet", "eval", "--methods", "all", "--fred"])
        .arg(&root)
        .args(["--split", "all", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let w = |m: &str, h: &str| v["methods"][m][h]["windows"].as_u64().unwrap();
    // 3 s = 90 or 91 frames of one drone (fewer if it leaves the view): windows exist.
    assert!(w("kalman", "0.8") > 0);
    for m in ["linear", "kalman-rpm", "imm", "adaptive", "kalman-rpm-rotor", "oracle-rpm"] {
        for h in ["0.4", "0.8"] {
            assert_eq!(w(m, h), w("kalman", h), "{m} {h}");
            let ade = v["methods"][m][h]["ade"].as_f64().unwrap();
            assert!(ade.is_finite() && ade > 0.0, "{m} {h} {ade}");
        }
        assert!(v["methods"][m]["unavailable"].as_array().unwrap().is_empty(), "{m}");
    }
    assert!(v["timings_s"]["rpm"].as_f64().is_some());
    // Without --quiet, eval reports each sequence's events and rate as it reads them; the
    // count must be the file's (decoded independently here).
    let mut src =
        rotorcast::formats::open(&root.join("0/Event/events.raw"), &Default::default()).unwrap();
    let n = rotorcast::events::read_all(&mut *src).unwrap().0.len();
    let out = Command::new(bin)
        .args(["eval", "--methods", "kalman-rpm", "--fred"])
        .arg(&root)
        .args(["--split", "all"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("sequence 0: {n} events read (recorded at "))
            && err.contains(" M events/s)"),
        "{err}"
    );
}
