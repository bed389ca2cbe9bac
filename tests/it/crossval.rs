//! `rotorcast crossval`: folds, held-out isolation (a held-out file altered after tuning changes
//! nothing in the tuned config), block-bootstrap intervals, errors naming file and line.

use crate::common;

use rotorcast::eval::crossval::{loo, parse_folds};
use rotorcast::eval::tune::{self, objective_of, Objective, Settings};
use rotorcast::eval::SequenceInput;
use rotorcast::fred::annotations::{read, ParseOptions};
use rotorcast::track::{Method, TrackConfig};
use std::path::Path;
use std::process::Command;

fn root() -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    for s in [0u32, 60, 132, 230] {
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

fn crossval(root: &Path, folds: &Path, json: &Path) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorcast"))
        .args([
            "--quiet",
            "crossval",
            "--rounds",
            "1",
            "--bootstrap",
            "100",
            "--methods",
            "linear,kalman,imm-ct",
            "--fred",
        ])
        .arg(root)
        .arg("--folds")
        .arg(folds)
        .arg("--json")
        .arg(json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("Held-out figures") && table.contains("tuned on 0, 132; held out 60, 230"),
        "{table}"
    );
    serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap()
}

#[test]
fn a_held_out_file_altered_after_tuning_changes_nothing_in_the_tuned_config() {
    let tmp = root();
    let folds = tmp.path().join("folds.txt");
    std::fs::write(&folds, "# canonical split\n0 132 -> 60/ 230/\n").unwrap();
    let before = crossval(tmp.path(), &folds, &tmp.path().join("a.json"));
    // Move every box of held-out sequence 60 by a growing offset: its figures must change.
    let p = tmp.path().join("60/coordinates.txt");
    let text = std::fs::read_to_string(&p).unwrap();
    let altered: String = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let (t, rest) = l.split_once(':').unwrap();
            let v: Vec<f64> = rest.split(',').take(4).map(|x| x.trim().parse().unwrap()).collect();
            let d = (i % 50) as f64;
            format!("{t}: {}, {}, {}, {}\n", v[0] + d, v[1], v[2] + d, v[3])
        })
        .collect();
    std::fs::write(&p, altered).unwrap();
    let after = crossval(tmp.path(), &folds, &tmp.path().join("b.json"));
    let fold = |v: &serde_json::Value| v["folds"][0].clone();
    assert_eq!(
        fold(&before)["tuned_config"],
        fold(&after)["tuned_config"],
        "tuning saw a held-out sequence"
    );
    assert_ne!(
        fold(&before)["held_out"],
        fold(&after)["held_out"],
        "the held-out figures must see the change"
    );
    assert_eq!(before["held_out"], true);
    // Intervals bracket their estimate; linear's relative difference to itself is not reported.
    for m in ["linear", "kalman", "imm-ct"] {
        let f = &before["pooled"]["methods"][m]["figures"]["ade_0.4"];
        let (e, lo, hi) =
            (f["estimate"].as_f64().unwrap(), f["lo"].as_f64().unwrap(), f["hi"].as_f64().unwrap());
        assert!(lo < e && e < hi, "{m}: {lo} {e} {hi}");
    }
    assert!(before["pooled"]["methods"]["linear"].get("vs_linear_relative").is_none());
    // linear, untuned, is the figure on 60 + 230.
    let lin =
        before["pooled"]["methods"]["linear"]["figures"]["ade_0.4"]["estimate"].as_f64().unwrap();
    assert!((lin - 9.58).abs() < 0.005, "{lin}");
}

#[test]
fn leave_one_out_holds_out_each_sequence_once() {
    let ids: Vec<String> = ["0", "60", "132"].map(String::from).to_vec();
    let folds = loo(&ids).unwrap();
    assert_eq!(folds.len(), 3);
    for (f, id) in folds.iter().zip(&ids) {
        assert_eq!(f.test, vec![id.clone()]);
        assert!(!f.train.contains(id) && f.train.len() == 2);
    }
    assert!(loo(&ids[..1]).is_err());
}

#[test]
fn bad_fold_files_are_errors_naming_file_and_line() {
    let p = Path::new("folds.txt");
    let e = parse_folds("0 132 -> 60\n0 60 -> 60\n", p).unwrap_err().to_string();
    assert!(e.contains("folds.txt") && e.contains('2') && e.contains("both"), "{e}");
    let e = parse_folds("0 132 60\n", p).unwrap_err().to_string();
    assert!(e.contains("TRAIN ids -> TEST ids"), "{e}");
    let e = parse_folds("0 x -> 60\n", p).unwrap_err().to_string();
    assert!(e.contains("\"x\""), "{e}");
    assert!(parse_folds("# nothing\n", p).is_err());
    let tmp = root();
    let bad = tmp.path().join("bad.txt");
    std::fs::write(&bad, "0 -> 60\n0 -> 999\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rotorcast"))
        .args(["--quiet", "crossval", "--rounds", "0", "--fred"])
        .arg(tmp.path())
        .arg("--folds")
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("999"));
}

fn input(s: u32) -> SequenceInput {
    let annotations =
        read(&common::vendored(&format!("seq{s}_coordinates.txt")), ParseOptions::default())
            .unwrap();
    SequenceInput { id: s.to_string(), annotations, ..Default::default() }
}

#[test]
fn tuning_never_raises_any_tuned_methods_objective() {
    // imm's objective once rose 39.2721 → 39.2806 because the kalman stage moved the noise
    // the IMM shared. The IMMs now own a pinned copy.
    let inputs = [input(0), input(132)];
    let start = TrackConfig::default();
    for goal in [Objective::Windows, Objective::RelativeToLinear] {
        let tuned = tune::run(
            &inputs,
            start,
            &Settings { rounds: 2, objective: goal, ..Settings::default() },
            |_| {},
        )
        .config;
        for m in [Method::Kalman, Method::Imm, Method::ImmCt, Method::KalmanDamped] {
            let (b, a) = (
                objective_of(&inputs, m, &start, goal).unwrap(),
                objective_of(&inputs, m, &tuned, goal).unwrap(),
            );
            assert!(a <= b, "{goal:?} {}: {b} → {a}", m.name());
        }
        assert!(tuned.imm.noise.is_some() && tuned.imm_ct.noise.is_some());
    }
}

#[test]
fn bootstrap_blocks_are_cut_at_track_changes_gaps_and_block_length() {
    use rotorcast::eval::bootstrap::DEFAULT_SEED;
    use rotorcast::eval::crossval::{block_bootstrap, Options};
    use rotorcast::eval::score::score_sequence;
    use rotorcast::fred::annotations::parse;
    // Track 1: 60 frames; track 2: 30 frames, a gap, 40 frames. Windows per segment: len − 4 − H.
    let line = |id: u32, k: i64| {
        let x = 100.0 + 3.0 * k as f64 + ((k * 7) % 3) as f64;
        format!("{:.6}: {x}, 50, {}, 70, {id}, drone\n", k as f64 * 0.033333, x + 20.0)
    };
    let text: String =
        (0..60).map(|k| line(1, k)).chain((0..30).chain(40..80).map(|k| line(2, k))).collect();
    let ann = parse(&text, Path::new("b.txt"), ParseOptions::default()).unwrap();
    let r = score_sequence(
        &SequenceInput { id: "b".into(), annotations: ann, ..Default::default() },
        &[Method::Linear, Method::Kalman],
        &TrackConfig::default(),
    )
    .unwrap();
    let opts =
        Options { tuning: Settings::default(), block: 10, resamples: 200, seed: DEFAULT_SEED };
    let f = block_bootstrap(&[r], &[Method::Linear, Method::Kalman], &opts).unwrap();
    // H = 12: 44 → 5 blocks, 14 → 2, 24 → 3. H = 24: 32 → 4, 2 → 1, 12 → 2.
    assert_eq!(f.blocks, [10, 7]);
    assert_eq!(f.methods[0].windows, [44 + 14 + 24, 32 + 2 + 12]);
    let k = &f.methods[1];
    assert_eq!(k.method, Method::Kalman);
    let rel = k.vs_linear.unwrap()[0];
    let expect = k.figures[0].estimate / f.methods[0].figures[0].estimate - 1.0;
    assert!(
        (rel.estimate - expect).abs() < 1e-12
            && rel.lo.unwrap() <= rel.estimate
            && rel.estimate <= rel.hi.unwrap(),
        "{rel:?}"
    );
}
