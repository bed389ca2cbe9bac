//! `rotorcast rpm` end to end on a synthetic FRED-layout sequence written to a temp folder.

use rotorcast::events::VecSource;
use rotorcast::fred::annotations::{read, ParseOptions};
use rotorcast::rpm::{estimate_sequence, RpmConfig, RpmMethod};
use rotorcast::synth::dataset::write_sequence;
use rotorcast::synth::{Scene, SceneConfig};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotorcast"))
}

fn scene() -> Scene {
    let cfg = SceneConfig { duration_s: 1.0, drones: 2, blades: Some(2), ..SceneConfig::default() };
    Scene::new(cfg, 7)
}

#[test]
fn rpm_on_a_sequence_folder_prints_one_row_per_box_matching_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene();
    let summary = write_sequence(dir.path(), 5, &scene, &mut |_| {}).unwrap();
    let seq = dir.path().join("5");
    let out = bin().args(["--quiet", "rpm", "--sequence"]).arg(&seq).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "k,time_s,track_id,rpm,samples");
    assert_eq!(lines.len() - 1, summary.boxes);
    // The library on the in-memory events and the parsed boxes gives the same numbers.
    let ann = read(&seq.join("coordinates.txt"), ParseOptions::default()).unwrap();
    let mut src =
        VecSource::new(scene.config.geometry, scene.events(0, scene.duration_us() + 1), vec![]);
    let rows = estimate_sequence(&mut src, &ann, &RpmConfig::default(), RpmMethod::Paper).unwrap();
    assert_eq!(rows.len(), summary.boxes);
    for (line, r) in lines[1..].iter().zip(&rows) {
        let rpm = r.rpm.map(|v| format!("{v:.3}")).unwrap_or_default();
        assert_eq!(*line, format!("{},{:.6},{},{},{}", r.k, r.time_s, r.track_id, rpm, r.samples));
        // The frame index is the annotation time's (t_k = k × 33 333 µs).
        assert_eq!(r.k, rotorcast::fred::annotations::frame_index(r.time_s));
    }
    let with = rows.iter().filter(|r| r.rpm.is_some()).count();
    assert!(with * 10 >= rows.len() * 9, "{with} of {}", rows.len());
}

#[test]
fn refined_and_per_rotor_add_their_columns_and_write_to_a_file() {
    let dir = tempfile::tempdir().unwrap();
    write_sequence(dir.path(), 1, &scene(), &mut |_| {}).unwrap();
    let seq = dir.path().join("1");
    let csv = dir.path().join("rpm.csv");
    let out = bin()
        .args(["--quiet", "--threads", "1", "rpm", "--events"])
        .arg(seq.join("Event/events.raw"))
        .arg("--boxes")
        .arg(seq.join("coordinates.txt"))
        .args(["--rpm-method", "refined", "--per-rotor", "--rotors", "2", "--out"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "k,time_s,track_id,rpm,samples,confidence,rotors,rotor1_x,rotor1_y,rotor1_rpm,rotor1_samples,rotor2_x,rotor2_y,rotor2_rpm,rotor2_samples"
    );
    let row: Vec<&str> = lines.nth(10).unwrap().split(',').collect();
    assert_eq!(row.len(), 15);
    assert_eq!(
        row[0].parse::<i64>().unwrap(),
        rotorcast::fred::annotations::frame_index(row[1].parse().unwrap())
    );
    assert!(row[0] != "0");
    assert_eq!(row[6], "2");
    let c: f64 = row[5].parse().unwrap();
    assert!((0.0..=1.0).contains(&c));
}

#[test]
fn a_missing_event_file_or_bad_option_exits_with_2_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let boxes = dir.path().join("coordinates.txt");
    std::fs::write(&boxes, "0.0: 1, 1, 5, 5\n").unwrap();
    let missing = dir.path().join("nope.raw");
    let out =
        bin().args(["rpm", "--events"]).arg(&missing).arg("--boxes").arg(&boxes).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.raw"));
    let out = bin().args(["rpm", "--sequence"]).arg(dir.path().join("absent")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("absent"));
    let out = bin()
        .args(["rpm", "--events", "x.raw", "--boxes"])
        .arg(&boxes)
        .args(["--class-blades", "three"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("CLASS=N"));
}

/// The AVX-512 job-building loops (where the CPU has them) and the scalar ones
/// (`ROTORCAST_SCALAR_LOOPS=1`) give byte-identical rows, with both estimators' columns, on 1
/// and 2 threads; stderr names the loops that ran.
#[test]
fn scalar_and_vector_job_building_loops_give_identical_rows() {
    let dir = tempfile::tempdir().unwrap();
    write_sequence(dir.path(), 3, &scene(), &mut |_| {}).unwrap();
    let seq = dir.path().join("3");
    let run = |scalar: bool, threads: &str| {
        let mut cmd = bin();
        cmd.env_remove("ROTORCAST_SCALAR_LOOPS");
        if scalar {
            cmd.env("ROTORCAST_SCALAR_LOOPS", "1");
        }
        let out = cmd
            .args(["--backend", "cpu", "--threads", threads, "rpm", "--sequence"])
            .arg(&seq)
            .args(["--rpm-method", "refined", "--per-rotor", "--rotors", "2"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        (String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
    };
    let (scalar_rows, scalar_err) = run(true, "1");
    assert!(scalar_err.contains("rpm: job building on the CPU, scalar loops"), "{scalar_err}");
    assert!(scalar_rows.lines().count() > 50, "{scalar_rows}");
    let vector = rotorcast::rpm::jobs::box_filter::vector_loops_available();
    eprintln!("vector loops on this CPU: {vector}");
    for threads in ["1", "2"] {
        let (rows, err) = run(false, threads);
        let said = if vector { "AVX-512 loops" } else { "scalar loops" };
        assert!(err.contains(&format!("rpm: job building on the CPU, {said}")), "{err}");
        assert_eq!(rows, scalar_rows, "threads {threads}");
        if threads != "1" {
            // (The scalar loops on 1 thread are the reference itself.)
            let (rows, _) = run(true, threads);
            assert_eq!(rows, scalar_rows, "scalar, threads {threads}");
        }
    }
}

#[test]
fn frames_that_are_not_annotated_fail_before_the_rpm_pass() {
    let dir = tempfile::tempdir().unwrap();
    write_sequence(dir.path(), 5, &scene(), &mut |_| {}).unwrap();
    let out = bin()
        .args(["--backend", "cpu", "rpm", "--sequence"])
        .arg(dir.path().join("5"))
        .arg("--plots")
        .arg(dir.path().join("plots"))
        .args(["--frames", "3,99999"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--frames: no track is annotated at frame 99999"), "{err}");
    // Nothing was estimated: the stages never opened and no job line was printed.
    assert!(!err.contains("CPU stages") && !err.contains("jobs from"), "{err}");
}
