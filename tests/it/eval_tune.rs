//! `rotorcast tune` on the real FRED training annotations (seq 0 and 132 are in the canonical
//! train split): the objective never gets worse, the shipped defaults are what it writes, they
//! hold on the canonical test annotations (60, 230), parameters on a search bound are warned
//! about, `crossval` tunes exactly as `tune` does, the config reads back into `eval --config`,
//! and test-split ids are refused.

use crate::common;

use rotorcast::eval::score::score_sequence;
use rotorcast::eval::tune::{self, objective_of, tune, Objective, Settings, TuneEvent};
use rotorcast::eval::SequenceInput;
use rotorcast::fred::annotations::{read, ParseOptions};
use rotorcast::track::{Method, TrackConfig};
use std::process::Command;

fn input(s: u32) -> SequenceInput {
    let annotations =
        read(&common::vendored(&format!("seq{s}_coordinates.txt")), ParseOptions::default())
            .unwrap();
    SequenceInput { id: s.to_string(), annotations, ..Default::default() }
}

#[test]
fn coordinate_search_improves_kalman_on_training_annotations_and_skips_rpm_stages() {
    let inputs = [input(0), input(132)];
    // From the previous shipped noise (tuned for a 4-frame velocity measurement).
    let mut start = TrackConfig::default();
    start.noise.q_p = 1e-4;
    start.noise.r_v = 32000.0;
    let goal = Objective::RelativeToLinear;
    let before = objective_of(&inputs, Method::Kalman, &start, goal).unwrap();
    let mut events = Vec::new();
    let tuned = tune(&inputs, start, 2, |e| events.push(e.clone()));
    let after = objective_of(&inputs, Method::Kalman, &tuned, goal).unwrap();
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
        std::fs::copy(
            common::vendored(&format!("seq{s}_coordinates.txt")),
            d.join("coordinates.txt"),
        )
        .unwrap();
    }
    let ids = tmp.path().join("ids.txt");
    std::fs::write(&ids, "0/\n132/\n").unwrap();
    let cfg = tmp.path().join("tuned.json");
    let bin = env!("CARGO_BIN_EXE_rotorcast");
    let out = Command::new(bin)
        .args(["--quiet", "tune", "--rounds", "1", "--fred"])
        .arg(tmp.path())
        .arg("--split")
        .arg(&ids)
        .arg("--out")
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The shipped defaults are the search's fixed point on these files: the command writes them.
    let tuned = TrackConfig::read(&cfg).unwrap();
    assert_eq!(tuned, TrackConfig::default());
    let out = Command::new(bin)
        .args(["--quiet", "eval", "--methods", "kalman", "--sequence"])
        .arg(tmp.path().join("0"))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Sequence 60 is in the canonical test split.
    std::fs::write(&ids, "0/\n60/\n").unwrap();
    let out = Command::new(bin)
        .args(["--quiet", "tune", "--fred"])
        .arg(tmp.path())
        .arg("--split")
        .arg(&ids)
        .arg("--out")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sequence 60 is in a FRED test split"));
    let out = Command::new(bin)
        .args(["--quiet", "tune", "--split", "all", "--fred"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "all without --synthetic");
}

fn test_dir(ids: &[u32]) -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    for s in ids {
        let d = tmp.path().join(s.to_string());
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy(
            common::vendored(&format!("seq{s}_coordinates.txt")),
            d.join("coordinates.txt"),
        )
        .unwrap();
    }
    tmp
}

#[test]
fn shipped_defaults_are_what_tune_writes_on_the_training_annotations() {
    // A user who runs `tune` on these files gets what ships: the search from the defaults
    // accepts no change, and no parameter ends on a bound of its search range.
    let inputs = [input(0), input(132)];
    let mut events = Vec::new();
    let tuned = tune::run(&inputs, TrackConfig::default(), &Settings::default(), |e| {
        events.push(e.clone())
    });
    assert_eq!(tuned.config, TrackConfig::default());
    assert!(!events.iter().any(|e| matches!(e, TuneEvent::Accepted { .. })), "{events:?}");
    assert_eq!(tuned.on_bound, vec![]);
    // Only the stages that need RPM were skipped (annotation-only data).
    let skipped: Vec<Method> = events
        .iter()
        .filter_map(
            |e| if let TuneEvent::StageSkipped { method } = e { Some(*method) } else { None },
        )
        .collect();
    assert_eq!(skipped, [Method::KalmanRpm, Method::KalmanRpmRotor, Method::ImmRpm]);
}

/// Window-mean [ADE 0.4, ADE 0.8, FDE 0.4, FDE 0.8] of `m` pooled over `inputs`.
fn pooled(inputs: &[SequenceInput], m: Method, cfg: &TrackConfig) -> [f64; 4] {
    let mut sums = [0.0; 6];
    for s in inputs {
        let r = score_sequence(s, &[m], cfg).unwrap();
        for hi in 0..2 {
            let h = r.scores(m, hi).unwrap();
            sums[hi * 3] += h.ade_sum();
            sums[hi * 3 + 1] += h.fde_sum();
            sums[hi * 3 + 2] += h.windows.len() as f64;
        }
    }
    [sums[0] / sums[2], sums[3] / sums[5], sums[1] / sums[2], sums[4] / sums[5]]
}

#[test]
fn defaults_tuned_on_train_hold_on_the_canonical_test_annotations() {
    // Tuned on 0 + 132 (the defaults, as the test above shows), scored on 60 + 230.
    let test = [input(60), input(230)];
    let cfg = TrackConfig::default();
    let linear = pooled(&test, Method::Linear, &cfg);
    assert!((linear[0] - 9.58).abs() < 0.005, "{linear:?}");
    let best = pooled(&test, Method::ImmCt, &cfg);
    for f in 0..4 {
        assert!(
            best[f] <= 0.9 * linear[f],
            "imm-ct figure {f}: {} vs linear {}",
            best[f],
            linear[f]
        );
    }
    // The paper's kalman: better than linear on three figures, 0.2 % behind on ADE 0.4 s
    // (9.60 vs 9.58 px), better on average over the four.
    let kalman = pooled(&test, Method::Kalman, &cfg);
    assert!(
        kalman[1] < linear[1] && kalman[2] < linear[2] && kalman[3] < linear[3],
        "{kalman:?} vs {linear:?}"
    );
    assert!(kalman[0] < 1.003 * linear[0], "{kalman:?} vs {linear:?}");
    let rel: f64 = (0..4).map(|f| kalman[f] / linear[f]).sum::<f64>() / 4.0;
    assert!(rel < 1.0, "{rel}");
}

#[test]
fn a_parameter_left_on_a_search_bound_is_warned_about_in_the_log_and_the_provenance() {
    let tmp = test_dir(&[0, 132]);
    // Starting at the lower bound of q_p, where the objective keeps falling: it stays there.
    let start = tmp.path().join("start.json");
    std::fs::write(&start, r#"{"noise": {"q_p": 1e-8}}"#).unwrap();
    let ids = tmp.path().join("ids.txt");
    std::fs::write(&ids, "0/\n132/\n").unwrap();
    let out_cfg = tmp.path().join("tuned.json");
    let tune = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_rotorcast"))
            .args(["--quiet", "tune"])
            .args(args)
            .arg("--fred")
            .arg(tmp.path())
            .arg("--split")
            .arg(&ids)
            .arg("--config")
            .arg(&start)
            .arg("--out")
            .arg(&out_cfg)
            .output()
            .unwrap()
    };
    let out = tune(&["--rounds", "2", "--stages", "kalman"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rotorcast: warning: noise.q_p (kalman) ended on the lower bound of its search range [0.00000001, 10000]"), "{err}");
    let prov: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("tuned.provenance.json")).unwrap())
            .unwrap();
    assert_eq!(prov["on_bound"][0]["param"], "noise.q_p");
    assert_eq!(prov["on_bound"][0]["value"], 1e-8);
    assert_eq!(prov["objective"], "relative");
    // A parameter at an end of its domain (no damping) is no search limit: no warning.
    std::fs::write(&start, r#"{"damped": {"decay_per_s": 0.0}}"#).unwrap();
    let out = tune(&["--rounds", "1", "--stages", "kalman-damped", "--objective", "worst"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn crossval_holds_out_the_configuration_tune_writes() {
    let tmp = test_dir(&[0, 132]);
    let bin = env!("CARGO_BIN_EXE_rotorcast");
    let ids = tmp.path().join("ids.txt");
    std::fs::write(&ids, "0/\n").unwrap();
    let tuned = tmp.path().join("tuned.json");
    let out = Command::new(bin)
        .args(["--quiet", "tune", "--rounds", "2", "--fred"])
        .arg(tmp.path())
        .arg("--split")
        .arg(&ids)
        .arg("--out")
        .arg(&tuned)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let folds = tmp.path().join("folds.txt");
    std::fs::write(&folds, "0 -> 132\n").unwrap();
    let out = Command::new(bin)
        .args([
            "--quiet",
            "crossval",
            "--rounds",
            "2",
            "--bootstrap",
            "10",
            "--methods",
            "kalman,imm-ct",
            "--json",
            "-",
            "--fred",
        ])
        .arg(tmp.path())
        .arg("--folds")
        .arg(&folds)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let json_start = stdout.find("\n{").map_or(0, |i| i + 1);
    let cv: serde_json::Value = serde_json::from_str(&stdout[json_start..]).unwrap();
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&tuned).unwrap()).unwrap();
    assert_eq!(cv["folds"][0]["tuned_config"], written);
    assert_eq!(cv["objective"], "relative");
    assert_eq!(cv["stages"].as_array().unwrap().len(), 8);
    assert!(
        stdout.contains(
            "Each fold tuned as `rotorcast tune` does: objective relative, 2 rounds, all stages"
        ),
        "{stdout}"
    );
}

#[test]
fn docs_list_every_shipped_parameter_with_its_value() {
    // docs/method.md's table of shipped parameters: one row per leaf of the default config.
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/method.md")).unwrap();
    let rows: std::collections::BTreeMap<String, String> = doc
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let name = cells.get(1)?.strip_prefix('`')?.strip_suffix('`')?;
            Some((name.to_string(), cells.get(2)?.trim_matches('`').to_string()))
        })
        .collect();
    let cfg = serde_json::to_value(TrackConfig::default()).unwrap();
    let mut leaves = Vec::new();
    fn walk(v: &serde_json::Value, path: String, out: &mut Vec<(String, serde_json::Value)>) {
        match v {
            serde_json::Value::Object(m) if !m.contains_key("mode") => {
                for (k, v) in m {
                    walk(v, if path.is_empty() { k.clone() } else { format!("{path}.{k}") }, out);
                }
            }
            _ => out.push((path, v.clone())),
        }
    }
    walk(&cfg, String::new(), &mut leaves);
    assert!(leaves.len() > 40, "{}", leaves.len());
    for (name, value) in leaves {
        let doc_value =
            rows.get(&name).unwrap_or_else(|| panic!("docs/method.md has no row for {name}"));
        let parsed: serde_json::Value = serde_json::from_str(doc_value)
            .unwrap_or_else(|_| panic!("{name}: {doc_value:?} is not a value"));
        match (&parsed, &value) {
            (serde_json::Value::Number(a), serde_json::Value::Number(b)) => {
                assert_eq!(a.as_f64(), b.as_f64(), "{name}")
            }
            _ => assert_eq!(parsed, value, "{name}"),
        }
    }
}
