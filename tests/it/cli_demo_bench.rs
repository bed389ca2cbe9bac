//! The README's main job (`rotorcast demo`) and `rotorcast bench`, run as a user runs them.

use std::process::Command;

fn rotorcast() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotorcast"))
}

#[test]
fn demo_generates_estimates_and_evaluates_every_method_on_the_same_windows() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = rotorcast()
        .args(["--quiet", "demo", "--sequences", "2", "--duration", "2.5", "--seed", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "demo failed: {}{}", stdout, String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("RPM against the generator's truth"), "{stdout}");
    let coverage: Vec<f64> = stdout
        .lines()
        .filter(|l| l.starts_with("paper (docs/method.md §2)") || l.starts_with("refined"))
        .map(|l| l.split('%').nth(2).unwrap().trim().parse().unwrap())
        .collect();
    assert_eq!(coverage.len(), 2, "{stdout}");
    assert!(coverage.iter().all(|&c| c > 80.0), "RPM coverage {coverage:?}");
    // eval.json: every method scored on the same windows, RPM methods available.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    let m = &json["methods"];
    let windows = m["kalman"]["0.4"]["windows"].as_u64().unwrap();
    assert!(windows > 50, "{windows} windows");
    for name in ["linear", "kalman-rpm", "imm", "oracle-rpm"] {
        assert_eq!(m[name]["0.4"]["windows"].as_u64(), Some(windows), "{name}");
        assert!(m[name]["0.8"]["ade"].as_f64().unwrap() > 0.0, "{name}");
    }
    assert!(out.join("0/rpm.csv").is_file() && out.join("plots").is_dir());
    // The same seed gives the same numbers.
    let out2 = dir.path().join("again");
    let o2 = rotorcast()
        .args(["--quiet", "demo", "--sequences", "2", "--duration", "2.5", "--seed", "3", "--out"])
        .arg(&out2)
        .output()
        .unwrap();
    assert!(o2.status.success());
    let json2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("eval.json")).unwrap()).unwrap();
    assert_eq!(json["methods"], json2["methods"]);
}

#[test]
fn demo_refuses_a_folder_that_is_not_empty() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("precious.txt"), "x").unwrap();
    let o = rotorcast().args(["demo", "--out"]).arg(dir.path()).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not empty") && err.contains(&*dir.path().to_string_lossy()), "{err}");
}

#[test]
fn bench_prints_each_stage_beside_its_baseline() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let o = rotorcast()
        .env_remove("ROTORCAST_SCALAR_LOOPS")
        .args([
            "--quiet",
            "bench",
            "--decode-millions",
            "0.3",
            "--rpm-seconds",
            "0.6",
            "--repeats",
            "1",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    // The evt3 crate's row (the EVT 3.0 baseline) is in builds with `--features bench-baselines`.
    let crate_row = cfg!(feature = "bench-baselines").then_some("evt3 crate 0.4");
    for row in crate_row.into_iter().chain([
        "rotorcast reader",
        "rotorcast ECF reader",
        "paper (1 thread)",
        "refined",
        "evt3 parallel reader",
        "decode alone",
        "host side",
        "machine check",
    ]) {
        assert!(stdout.contains(row), "missing {row}: {stdout}");
    }
    // Where the vector job-building loops run, the host side is also measured with the scalar
    // ones, in the same run.
    assert_eq!(
        stdout.contains("scalar loops"),
        rotorcast::rpm::jobs::box_filter::vector_loops_available(),
        "{stdout}"
    );
    let figs: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let stages: std::collections::BTreeSet<&str> =
        figs.iter().map(|f| f["stage"].as_str().unwrap()).collect();
    for stage in &stages {
        let baselines =
            figs.iter().filter(|f| f["stage"] == *stage && f["baseline"] == true).count();
        let want = usize::from(*stage != "decode evt3" || crate_row.is_some());
        assert_eq!(
            baselines, want,
            "stage {stage} has one baseline (decode evt3: the crate's row)"
        );
    }
    assert!(figs
        .iter()
        .all(|f| f["events"].as_u64().unwrap() > 0 && f["seconds"].as_f64().unwrap() > 0.0));
    let o = rotorcast().args(["bench", "--only", "gpus"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn bench_without_the_baselines_feature_says_the_crate_row_is_left_out() {
    let o = rotorcast()
        .args(["bench", "--only", "decode", "--decode-millions", "0.05", "--repeats", "1"])
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{stdout}{stderr}");
    let built_with = cfg!(feature = "bench-baselines");
    assert_eq!(stdout.contains("evt3 crate"), built_with, "{stdout}");
    assert_eq!(
        stderr.contains("left out") && stderr.contains("--features bench-baselines"),
        !built_with,
        "{stderr}"
    );
}

#[test]
fn backend_gpu_without_an_adapter_fails_with_exit_1_for_every_rpm_command_and_info_ignores_it() {
    // No adapter's name contains this, so `--backend gpu` finds none (as on a machine without
    // a Vulkan driver); each command that computes RPM says what it looked for and exits 1.
    let none = ("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere");
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    let o = rotorcast()
        .args(["--quiet", "synth", "--sequences", "1", "--duration", "0.5", "--out"])
        .arg(&ds)
        .output()
        .unwrap();
    assert!(o.status.success());
    let seq = ds.join("0");
    let seq = seq.to_str().unwrap();
    let cmds: [&[&str]; 4] = [
        &["demo", "--sequences", "1", "--duration", "0.5"],
        &["bench", "--only", "gpu", "--rpm-seconds", "0.2"],
        &["rpm", "--sequence", seq],
        &["eval", "--sequence", seq, "--methods", "kalman-rpm"],
    ];
    for cmd in cmds {
        let o =
            rotorcast().env(none.0, none.1).arg("--backend").arg("gpu").args(cmd).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{cmd:?}: {err}");
        assert!(
            err.contains("no GPU adapter found") && err.contains("no-such-adapter-anywhere"),
            "{cmd:?}: {err}"
        );
    }
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/gen41_street_evt3.raw");
    let o = rotorcast().args(["--backend", "gpu", "info", data]).output().unwrap();
    assert!(o.status.success());
}

#[test]
fn demo_does_not_warn_about_the_rpm_it_wrote_itself() {
    let dir = tempfile::tempdir().unwrap();
    let out = rotorcast()
        .args([
            "--backend",
            "cpu",
            "demo",
            "--sequences",
            "1",
            "--duration",
            "1.0",
            "--seed",
            "2",
            "--out",
        ])
        .arg(dir.path().join("d"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("demo: eval forecasts with the RPM estimated above"), "{err}");
    assert!(!err.contains("using cached RPM"), "{err}");
}
