//! `rotorcast eval` end to end on the real FRED annotation files (tests/data), laid out as
//! sequence folders with annotations only: linear and kalman are scored, kalman-rpm is marked
//! unavailable; with an rpm.csv it is scored; bad input exits with code 2 naming the file.

use crate::common;

use rotorcast::eval::windows::count;
use rotorcast::fred::annotations::{read, ParseOptions};
use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotorcast"))
}

fn layout(dir: &Path, seqs: &[u32]) {
    for s in seqs {
        let d = dir.join(s.to_string());
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy(
            common::vendored(&format!("seq{s}_coordinates.txt")),
            d.join("coordinates.txt"),
        )
        .unwrap();
    }
}

#[test]
fn eval_scores_linear_and_kalman_on_each_real_annotation_file() {
    let tmp = tempfile::tempdir().unwrap();
    layout(tmp.path(), &[0, 60, 132, 230]);
    for s in [0u32, 60, 132, 230] {
        let ann =
            read(&common::vendored(&format!("seq{s}_coordinates.txt")), ParseOptions::default())
                .unwrap();
        let json = tmp.path().join(format!("{s}.json"));
        let out = bin()
            .args(["--quiet", "eval", "--sequence"])
            .arg(tmp.path().join(s.to_string()))
            .args(["--methods", "linear,kalman,kalman-rpm", "--json"])
            .arg(&json)
            .output()
            .unwrap();
        assert!(out.status.success(), "seq {s}: {}", String::from_utf8_lossy(&out.stderr));
        let table = String::from_utf8_lossy(&out.stdout);
        assert!(
            table.contains("linear")
                && table.contains("[16.45]")
                && table.contains("Time per stage"),
            "{table}"
        );
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        for m in ["linear", "kalman"] {
            for (h, hz) in [("0.4", 12), ("0.8", 24)] {
                let r = &v["methods"][m][h];
                assert_eq!(
                    r["windows"].as_u64().unwrap() as usize,
                    count(&ann, hz),
                    "seq {s} {m} {h}"
                );
                let (ade, fde) = (r["ade"].as_f64().unwrap(), r["fde"].as_f64().unwrap());
                // Real drones move: errors are positive, FDE exceeds ADE, 0.8 s exceeds 0.4 s.
                assert!(ade > 0.5 && fde > ade, "seq {s} {m} {h}: {ade} {fde}");
                assert_eq!(v["sequences"][0]["methods"][m][h]["windows"], r["windows"]);
            }
            assert!(
                v["methods"][m]["0.8"]["ade"].as_f64() > v["methods"][m]["0.4"]["ade"].as_f64()
            );
        }
        assert_eq!(v["methods"]["kalman-rpm"]["0.4"]["windows"], 0);
        assert!(v["methods"]["kalman-rpm"]["0.4"]["ade"].is_null());
        assert_eq!(v["methods"]["kalman-rpm"]["unavailable"][0]["id"], s.to_string());
        assert!(v["sequences"][0]["unavailable"]["kalman-rpm"].is_string());
        assert_eq!(v["sequences"][0]["replaced"].as_u64().unwrap() as usize, ann.replaced);
    }
}

#[test]
fn a_split_file_over_a_fred_root_gives_csv_plots_and_a_bootstrap_against_kalman() {
    let tmp = tempfile::tempdir().unwrap();
    layout(tmp.path(), &[0, 132]);
    // An rpm.csv for seq 0 (as `rotorcast rpm` writes it): kalman-rpm is scored there only.
    let ann = read(&common::vendored("seq0_coordinates.txt"), ParseOptions::default()).unwrap();
    let mut rpm = String::from("time_s,track_id,rpm,samples\n");
    for f in &ann.tracks[0].frames {
        let v = 9000.0 + 3000.0 * (f.k as f64 * 0.05).sin();
        rpm.push_str(&format!("{:.6},0,{v:.1},100\n", f.k as f64 * 0.033333));
    }
    std::fs::write(tmp.path().join("0/rpm.csv"), rpm).unwrap();
    let split = tmp.path().join("ids.txt");
    std::fs::write(&split, "0/\n132/\n").unwrap();
    let csv = tmp.path().join("out.csv");
    let plots = tmp.path().join("plots");
    let json = tmp.path().join("out.json");
    let out = bin()
        .args(["--quiet", "eval", "--fred"])
        .arg(tmp.path())
        .arg("--split")
        .arg(&split)
        .args(["--methods", "paper,imm,adaptive", "--csv"])
        .arg(&csv)
        .arg("--plots")
        .arg(&plots)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let per_seq = std::fs::read_to_string(&csv).unwrap();
    // 2 sequences × 5 methods × 2 horizons + header.
    assert_eq!(per_seq.lines().count(), 21);
    assert!(per_seq.contains("132,kalman-rpm,0.4,0,,,false"), "{per_seq}");
    let windows = std::fs::read_to_string(tmp.path().join("out.windows.csv")).unwrap();
    let n0 = count(&ann, 12) + count(&ann, 24);
    let seq0_rows = windows.lines().filter(|l| l.starts_with("0,")).count();
    assert_eq!(seq0_rows, 5 * n0, "seq 0 windows × 5 methods");
    for f in ["boxplot.svg", "error_vs_horizon.svg"] {
        let svg = std::fs::read_to_string(plots.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("kalman"), "{f}");
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(
        v["methods"]["kalman-rpm"]["0.4"]["windows"].as_u64().unwrap() as usize,
        count(&ann, 12)
    );
    let b = &v["methods"]["imm"]["vs_kalman"]["0.4"]["ade"];
    assert_eq!(b["sequences"], 2);
    let (lo, est, hi) = (
        b["window_mean"]["lo"].as_f64().unwrap(),
        b["window_mean"]["estimate"].as_f64().unwrap(),
        b["window_mean"]["hi"].as_f64().unwrap(),
    );
    assert!(lo <= est && est <= hi, "{lo} {est} {hi}");
    assert_eq!(v["methods"]["kalman-rpm"]["vs_kalman"]["0.4"]["ade"]["sequences"], 1);
    // kalman-rpm ran on one sequence: resampling it gives itself, so there is no interval (JSON
    // null, table n/a) rather than a zero-width one that looks measured.
    let k = &v["methods"]["kalman-rpm"]["vs_kalman"]["0.4"]["ade"]["window_mean"];
    assert!(k["estimate"].is_f64() && k["lo"].is_null() && k["hi"].is_null(), "{k}");
    let table = String::from_utf8_lossy(&out.stdout).to_string();
    let diff_line = |t: &str, m: &str| {
        t.lines()
            .skip_while(|l| !l.starts_with("Difference to kalman"))
            .find(|l| l.starts_with(&format!("{m} ")))
            .unwrap_or_else(|| panic!("no {m} line: {t}"))
            .to_string()
    };
    let kr = diff_line(&table, "kalman-rpm");
    assert!(kr.contains("ADE 0.4: ") && kr.contains(" [n/a]") && !kr.contains("n/a,"), "{kr}");
    assert!(kr.ends_with("(1 sequence)"), "{kr}");
    let imm = diff_line(&table, "imm");
    assert!(!imm.contains("n/a") && imm.ends_with("(2 sequences)"), "{imm}");
    // --bootstrap 0: no resample, so no interval for any method.
    let out = bin()
        .args([
            "--quiet",
            "eval",
            "--bootstrap",
            "0",
            "--methods",
            "linear,kalman,imm",
            "--json",
            "-",
            "--fred",
        ])
        .arg(tmp.path())
        .arg("--split")
        .arg(&split)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let w = &v["methods"]["imm"]["vs_kalman"]["0.8"]["fde"]["window_mean"];
    assert!(w["estimate"].is_f64() && w["lo"].is_null() && w["hi"].is_null(), "{w}");
    let table = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(diff_line(&table, "imm").matches("[n/a]").count(), 4, "{table}");
}

#[test]
fn bad_input_exits_with_code_two_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = bin()
        .args(["--quiet", "eval", "--sequence"])
        .arg(tmp.path().join("nope"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope"));

    let d = tmp.path().join("7");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("coordinates.txt"), "0.0: 1, 2, 3, 4\n0.033333: 1, 2, x, 4\n").unwrap();
    let out = bin().args(["--quiet", "eval", "--sequence"]).arg(&d).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("coordinates.txt:2:"), "{err}");

    std::fs::write(d.join("coordinates.txt"), "0.0: 1, 2, 3, 4\n").unwrap();
    std::fs::write(d.join("rpm.csv"), "time_s,track_id,rpm\n0.0,0,fast\n").unwrap();
    let out = bin().args(["--quiet", "eval", "--sequence"]).arg(&d).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("rpm.csv:2:"));

    let cfg = tmp.path().join("cfg.json");
    std::fs::write(&cfg, "{\"noise\": {\"q_p\": 1.0, \"qv\": 2.0}}").unwrap();
    let out = bin()
        .args(["--quiet", "eval", "--sequence"])
        .arg(&d)
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cfg.json:1:"));

    let out = bin()
        .args(["--quiet", "eval", "--sequence"])
        .arg(&d)
        .args(["--methods", "kalman,magic"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown method \"magic\""));

    let out = bin()
        .args(["--quiet", "eval", "--fred"])
        .arg(tmp.path())
        .args(["--split", "canonical"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "canonical test sequences are not in this folder");
}

#[test]
fn a_split_with_absent_sequences_names_the_first_or_skips_them_when_asked() {
    let tmp = tempfile::tempdir().unwrap();
    layout(tmp.path(), &[60, 230]); // both in the canonical test split; the other 45 are absent
    let out = bin().args(["eval", "--fred"]).arg(tmp.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sequence 8 of split `canonical test`") && err.contains("--skip-missing"),
        "{err}"
    );
    let json = tmp.path().join("e.json");
    let out = bin()
        .args(["--quiet", "eval", "--skip-missing", "--methods", "linear,kalman", "--json"])
        .arg(&json)
        .arg("--fred")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let ids: Vec<&str> =
        v["sequences"].as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap()).collect();
    assert_eq!(ids, vec!["60", "230"]);
    // Windows of the two files together: the sum of their own (docs/method.md §4).
    assert_eq!(v["methods"]["kalman"]["0.4"]["windows"].as_u64(), Some(3283 + 3467));
}

#[test]
fn methods_that_ran_nowhere_leave_the_headline_table_its_rows() {
    let dir = tempfile::tempdir().unwrap();
    layout(dir.path(), &[0, 60]);
    let out = bin()
        .args(["--quiet", "eval", "--split", "all", "--methods", "all", "--fred"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let headline: Vec<&str> = text.lines().skip(2).take_while(|l| !l.is_empty()).collect();
    for m in ["linear", "kalman", "imm", "adaptive", "kalman-damped", "imm-ct"] {
        let row = headline
            .iter()
            .find(|l| l.split_whitespace().next() == Some(m))
            .unwrap_or_else(|| panic!("{m} not in\n{text}"));
        assert!(!row.contains('—') && row.ends_with("4714/4311"), "{row}");
    }
    for m in ["kalman-rpm", "kalman-rpm-rotor", "oracle-rpm", "imm-rpm"] {
        assert!(
            headline.iter().any(|l| l.starts_with(m)
                && l.contains("ran on no sequence")
                && l.contains("left out of the comparison")),
            "{m}:\n{text}"
        );
    }
    assert!(!text.contains("the 0 of 2 sequences"), "{text}");
}

#[test]
fn eval_boxes_forecasts_from_other_boxes_and_scores_against_the_annotations() {
    // Sequence 60's two drones (float ids 1.0, 2.0) written as 5-field lines with ids 11, 12:
    // the same boxes, so the same figures as the annotations' own.
    let tmp = tempfile::tempdir().unwrap();
    layout(tmp.path(), &[60]);
    let d = tmp.path().join("60");
    let ann = read(&d.join("coordinates.txt"), ParseOptions::default()).unwrap();
    let mut text = String::new();
    for t in &ann.tracks {
        for f in &t.frames {
            text.push_str(&format!(
                "{:.6}: {}, {}, {}, {}, {}\n",
                f.k as f64 * 0.033333,
                f.bbox.x1,
                f.bbox.y1,
                f.bbox.x2,
                f.bbox.y2,
                t.id + 10
            ));
        }
    }
    std::fs::write(d.join("detections.txt"), text).unwrap();
    let run = |extra: &[&str], json: &str| {
        let out = bin()
            .args([
                "--quiet",
                "eval",
                "--methods",
                "linear,kalman,imm-ct",
                "--json",
                json,
                "--sequence",
            ])
            .arg(&d)
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap();
        v
    };
    let a = run(&[], tmp.path().join("a.json").to_str().unwrap());
    let b = run(&["--boxes", "detections.txt"], tmp.path().join("b.json").to_str().unwrap());
    for m in ["linear", "kalman", "imm-ct"] {
        for h in ["0.4", "0.8"] {
            assert_eq!(a["methods"][m][h]["ade"], b["methods"][m][h]["ade"], "{m} {h}");
            assert_eq!(a["methods"][m][h]["fde"], b["methods"][m][h]["fde"], "{m} {h}");
        }
    }
    assert!(a["methods"]["linear"]["0.4"]["ade"].as_f64().unwrap() > 1.0);
    // Boxes 40 px off every drone overlap none: no window is scored.
    let shifted: String = std::fs::read_to_string(d.join("detections.txt"))
        .unwrap()
        .lines()
        .map(|l| {
            let (t, rest) = l.split_once(": ").unwrap();
            let v: Vec<f64> = rest.split(", ").map(|x| x.parse().unwrap()).collect();
            format!(
                "{t}: {}, {}, {}, {}, {}\n",
                v[0] + 40.0,
                v[1] + 40.0,
                v[2] + 40.0,
                v[3] + 40.0,
                v[4]
            )
        })
        .collect();
    std::fs::write(d.join("far.txt"), shifted).unwrap();
    let c = run(&["--boxes", "far.txt"], tmp.path().join("c.json").to_str().unwrap());
    assert_eq!(c["methods"]["linear"]["0.4"]["windows"], 0, "{}", c["methods"]["linear"]);
    // A missing file names itself, exit 2.
    let out = bin()
        .args(["--quiet", "eval", "--boxes", "absent.txt", "--sequence"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("absent.txt"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
