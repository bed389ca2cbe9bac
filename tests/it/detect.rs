//! `rotorcast detect` and `detect-score` end to end: drones found from the events alone on
//! synthetic scenes, scored against the scenes' ground truth; lamps rejected by their phase;
//! the output readable by the annotation reader and by `eval`; bad input refused with exit 2.

use rotorcast::events::{Event, EventBatch, Geometry};
use rotorcast::formats::{self, Format};
use rotorcast::fred::annotations::{self, ParseOptions};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_rotorcast")
}

fn run(args: &[&str], paths: &[&Path]) -> Output {
    let mut c = Command::new(bin());
    c.args(args);
    for p in paths {
        c.arg(p);
    }
    c.output().unwrap()
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "exit {:?}\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `rotorcast synth` of one sequence; returns the sequence folder.
fn synth(root: &Path, drones: &str, seed: &str, extra: &[&str]) -> PathBuf {
    let mut args = vec![
        "--quiet",
        "synth",
        "--sequences",
        "1",
        "--duration",
        "3",
        "--drones",
        drones,
        "--seed",
        seed,
    ];
    args.extend_from_slice(extra);
    args.push("--out");
    ok(&run(&args, &[root]));
    root.join("0")
}

/// `detect-score --json` of a sequence from 0.1 s (after the first window).
fn score(seq: &Path, dir: &Path) -> serde_json::Value {
    let json = dir.join("score.json");
    ok(&run(
        &["--quiet", "detect-score", "--from-s", "0.1", "--sequence"],
        &[seq, Path::new("--json"), &json],
    ));
    serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap()
}

fn at(v: &serde_json::Value, iou: f64) -> &serde_json::Value {
    v["pooled"]["thresholds"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["iou"].as_f64() == Some(iou))
        .unwrap()
}

#[test]
fn one_drone_is_found_tracked_and_the_file_reads_back_everywhere() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = synth(&tmp.path().join("syn"), "1", "5", &[]);
    let out = run(&["detect", "--sequence"], &[&seq]);
    ok(&out);
    // Progress and the throughput line go to stderr.
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("M events/s") && err.contains("× real time") && err.contains("ms per frame"),
        "{err}"
    );
    let det = annotations::read(&seq.join("detections.txt"), ParseOptions::default()).unwrap();
    let truth = annotations::read(&seq.join("coordinates.txt"), ParseOptions::default()).unwrap();
    assert_eq!(det.tracks.len(), 1, "{det:?}");
    // Boxes only at frames of the recording (0..=90 for 3 s).
    assert!(det.tracks[0].frames.iter().all(|f| (0..=90).contains(&f.k)));
    let v = score(&seq, tmp.path());
    let s = at(&v, 0.5);
    assert!(s["f1"].as_f64().unwrap() >= 0.95, "{v}");
    assert!(s["mean_iou"].as_f64().unwrap() >= 0.7, "{v}");
    assert!(s["max_id_switches_per_track"].as_u64().unwrap() <= 1, "{v}");
    assert_eq!(
        v["pooled"]["gt_boxes"].as_u64(),
        Some(truth.tracks[0].frames.iter().filter(|f| f.k >= 4).count() as u64)
    );
    // `eval` reads the detections as a sequence's annotations (without events: linear, kalman).
    let as_seq = tmp.path().join("as_annotations");
    std::fs::create_dir(&as_seq).unwrap();
    std::fs::copy(seq.join("detections.txt"), as_seq.join("coordinates.txt")).unwrap();
    let json = tmp.path().join("eval.json");
    ok(&run(
        &["--quiet", "eval", "--methods", "linear,kalman", "--bootstrap", "0", "--sequence"],
        &[&as_seq, Path::new("--json"), &json],
    ));
    let e: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert!(e["methods"]["kalman"]["0.4"]["windows"].as_u64().unwrap() > 40, "{e}");
    // `--events FILE --out -` prints the same lines.
    let out =
        run(&["--quiet", "detect", "--out", "-", "--events"], &[&seq.join("Event/events.raw")]);
    ok(&out);
    assert_eq!(out.stdout, std::fs::read(seq.join("detections.txt")).unwrap());
    assert!(out.stderr.is_empty(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn two_drones_get_two_tracks() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = synth(&tmp.path().join("syn"), "2", "1", &[]);
    ok(&run(&["--quiet", "detect", "--sequence"], &[&seq]));
    let v = score(&seq, tmp.path());
    let s = at(&v, 0.5);
    assert!(s["f1"].as_f64().unwrap() >= 0.95, "{v}");
    assert!(s["max_id_switches_per_track"].as_u64().unwrap() <= 1, "{v}");
    assert_eq!(v["pooled"]["detected_tracks"].as_u64(), Some(2), "{v}");
}

#[test]
fn noise_and_hot_pixels_alone_give_no_drone() {
    let tmp = tempfile::tempdir().unwrap();
    // Ten times the default hot pixels and noise, no drone.
    let seq = synth(
        &tmp.path().join("syn"),
        "0",
        "3",
        &["--hot-pixels", "160", "--noise-rate", "500000"],
    );
    let out = run(&["detect", "--out", "-", "--sequence"], &[&seq]);
    ok(&out);
    assert!(out.stdout.is_empty(), "{}", String::from_utf8_lossy(&out.stdout));
    let err = String::from_utf8_lossy(&out.stderr);
    // The hot pixels were seen as steady pixels and rejected, not missed.
    let hot: u64 = err
        .split("rejected ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(hot > 0, "{err}");
}

/// Write a 1 s EVT 3.0 file of one 32×32 patch switching at 100 Hz: ON at `offset(x, y) +
/// m·10 ms`, OFF 5 ms later, with a little noise elsewhere.
fn patch_file(path: &Path, offset: impl Fn(f64, f64) -> f64) {
    let batch = patch_events(offset);
    let mut sink = formats::create(path, Format::Evt3, Geometry::GEN41).unwrap();
    sink.write_batch(&batch).unwrap();
    sink.finish().unwrap();
}

/// The events of [`patch_file`], in time order.
fn patch_events(offset: impl Fn(f64, f64) -> f64) -> EventBatch {
    let mut ev = Vec::new();
    for y in 0..32 {
        for x in 0..32 {
            let o = offset(x as f64 - 15.5, y as f64 - 15.5).rem_euclid(10_000.0) as i64;
            let mut t = o;
            while t < 1_000_000 {
                ev.push(Event { t, x: 300 + x, y: 200 + y, p: 1 });
                ev.push(Event { t: t + 5000, x: 300 + x, y: 200 + y, p: 0 });
                t += 10_000;
            }
        }
    }
    ev.sort_by_key(|e| (e.t, e.y, e.x));
    ev.into_iter().filter(|e| e.t < 1_000_000).collect()
}

#[test]
fn a_flickering_lamp_is_rejected_and_the_same_patch_turning_like_a_rotor_is_found() {
    let tmp = tempfile::tempdir().unwrap();
    // A lamp: every pixel in phase (a few µs of skew across the patch).
    let lamp = tmp.path().join("lamp.raw");
    patch_file(&lamp, |x, y| 2.0 * (x + y));
    let out = run(&["detect", "--out", "-", "--events"], &[&lamp]);
    ok(&out);
    assert!(out.stdout.is_empty(), "a lamp was reported: {}", String::from_utf8_lossy(&out.stdout));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains(" 0 flicker discs"), "{err}");
    // A 2-blade rotor at 3000 RPM: the phase turns twice around the circle per turn.
    let rotor = tmp.path().join("rotor.raw");
    patch_file(&rotor, |x, y| {
        y.atan2(x).rem_euclid(std::f64::consts::PI) / std::f64::consts::PI * 10_000.0
    });
    let out = run(&["--quiet", "detect", "--out", "-", "--events"], &[&rotor]);
    ok(&out);
    let det = annotations::parse(
        &String::from_utf8_lossy(&out.stdout),
        Path::new("-"),
        ParseOptions::default(),
    )
    .unwrap();
    assert_eq!(det.tracks.len(), 1);
    // Found in most frames once the window has filled, with the patch's box.
    let frames = &det.tracks[0].frames;
    assert!(frames.len() >= 25, "{}", frames.len());
    let b = frames[frames.len() / 2].bbox;
    assert_eq!((b.x1, b.y1, b.x2, b.y2), (300.0, 200.0, 332.0, 232.0));
}

#[test]
fn a_recording_without_frames_prints_no_time_per_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty.raw");
    formats::create(&empty, Format::Evt3, Geometry::GEN41).unwrap().finish().unwrap();
    let out = run(&["detect", "--out", "-", "--events"], &[&empty]);
    ok(&out);
    assert!(out.stdout.is_empty(), "{}", String::from_utf8_lossy(&out.stdout));
    let err = String::from_utf8_lossy(&out.stderr);
    // Not the whole run's time as the time of one frame.
    assert!(err.contains(" - ms per frame (0 frames)"), "{err}");
}

#[test]
fn bad_input_is_refused_with_exit_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nope");
    let out = run(&["--quiet", "detect", "--sequence"], &[&missing]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope"));
    // A sequence folder without an event file.
    std::fs::create_dir(&missing).unwrap();
    let out = run(&["--quiet", "detect", "--sequence"], &[&missing]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("events.hdf5 or events.raw"));
    // A configuration with a typo.
    let cfg = tmp.path().join("c.json");
    std::fs::write(&cfg, r#"{"min_hz_typo": 80}"#).unwrap();
    let out = run(&["--quiet", "detect", "--events", "x.raw", "--config"], &[&cfg]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("c.json"));
    // Scoring without detections.
    std::fs::write(missing.join("coordinates.txt"), "0.0: 1, 1, 5, 5, 1\n").unwrap();
    let out = run(&["--quiet", "detect-score", "--sequence"], &[&missing]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("detections.txt"));
}

#[test]
fn a_whole_split_keeps_going_past_a_failing_sequence() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("syn");
    ok(&run(
        &[
            "--quiet",
            "synth",
            "--sequences",
            "2",
            "--duration",
            "1",
            "--drones",
            "1",
            "--seed",
            "9",
            "--out",
        ],
        &[&root],
    ));
    // Sequence 1 loses its event file.
    std::fs::remove_file(root.join("1/Event/events.raw")).unwrap();
    let out_dir = tmp.path().join("det");
    let out = run(
        &["--quiet", "detect", "--split", "all", "--fred"],
        &[&root, Path::new("--out"), &out_dir],
    );
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sequence 1"));
    assert!(
        out_dir.join("0/detections.txt").is_file() && !out_dir.join("1/detections.txt").exists()
    );
    // Scoring the split: sequence 1 has no detections (listed, exit 3); the CSV has the rest.
    let csv = tmp.path().join("s.csv");
    let out = run(
        &["--quiet", "detect-score", "--fred"],
        &[&root, Path::new("--detections-root"), &out_dir, Path::new("--csv"), &csv],
    );
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert!(rows[0].starts_with("sequence,iou,frames,"));
    assert_eq!(rows.iter().filter(|r| r.starts_with("0,")).count(), 2);
    assert_eq!(rows.iter().filter(|r| r.starts_with("pooled,")).count(), 2);
    assert!(String::from_utf8_lossy(&out.stdout).contains("IoU≥0.5"));
}

#[test]
fn shards_cover_the_split_once_and_resume_keeps_only_matching_detections() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("syn");
    ok(&run(
        &[
            "--quiet",
            "synth",
            "--sequences",
            "3",
            "--duration",
            "0.5",
            "--drones",
            "1",
            "--seed",
            "4",
            "--out",
        ],
        &[&root],
    ));
    let det = tmp.path().join("det");
    let mut covered = Vec::new();
    for shard in ["0/2", "1/2"] {
        let out = run(
            &["detect", "--split", "all", "--shard", shard, "--fred"],
            &[&root, Path::new("--out"), &det],
        );
        ok(&out);
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(err.contains(&format!("(shard {shard} of 3 sequences)")), "{err}");
        for id in ["0", "1", "2"] {
            if err.contains(&format!("sequence {id}: ")) {
                covered.push(id.to_string());
            }
        }
    }
    covered.sort();
    assert_eq!(covered, ["0", "1", "2"], "each sequence in exactly one shard");
    let whole = tmp.path().join("whole");
    ok(&run(
        &["--quiet", "detect", "--split", "all", "--fred"],
        &[&root, Path::new("--out"), &whole],
    ));
    for id in ["0", "1", "2"] {
        let a = std::fs::read(det.join(id).join("detections.txt")).unwrap();
        assert_eq!(
            a,
            std::fs::read(whole.join(id).join("detections.txt")).unwrap(),
            "sequence {id}: shards == one run"
        );
        let prov: serde_json::Value = serde_json::from_slice(
            &std::fs::read(det.join(id).join("detections.provenance.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            prov["events"]["bytes"].as_u64(),
            Some(std::fs::metadata(root.join(id).join("Event/events.raw")).unwrap().len())
        );
    }
    // Resume: all three kept; a changed configuration, a changed event file or a missing
    // provenance file makes that sequence run again.
    let resume = |extra: &[&str]| {
        let mut a = vec!["detect", "--resume", "--split", "all"];
        a.extend_from_slice(extra);
        a.push("--fred");
        let out = run(&a, &[&root, Path::new("--out"), &det]);
        ok(&out);
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    assert!(resume(&[]).contains("0 detected, 3 reused"));
    let cfg = tmp.path().join("cfg.json");
    std::fs::write(&cfg, r#"{"min_disc_pixels": 7}"#).unwrap();
    let cfg_arg = cfg.to_str().unwrap();
    assert!(resume(&["--config", cfg_arg]).contains("3 detected, 0 reused"));
    assert!(resume(&["--config", cfg_arg]).contains("0 detected, 3 reused"));
    std::fs::remove_file(det.join("1/detections.provenance.json")).unwrap();
    let mut raw = std::fs::read(root.join("2/Event/events.raw")).unwrap();
    raw.truncate(raw.len() - 64);
    std::fs::write(root.join("2/Event/events.raw"), raw).unwrap();
    let err = resume(&["--config", cfg_arg]);
    assert!(err.contains("2 detected, 1 reused") && err.contains("sequence 0: reused"), "{err}");
}

/// Detect on a synthetic sequence with distractors; returns the score JSON and `detect`'s
/// stderr (its summary line).
fn detect_with(
    extra: &[&str],
    seed: &str,
) -> (tempfile::TempDir, PathBuf, serde_json::Value, String) {
    let tmp = tempfile::tempdir().unwrap();
    let seq = synth(&tmp.path().join("syn"), "1-2", seed, extra);
    let out = run(&["detect", "--sequence"], &[&seq]);
    ok(&out);
    let v = score(&seq, tmp.path());
    (tmp, seq, v, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The number in `rejected N hot pixels, M flicker discs` of the summary line.
fn rejected(err: &str, what: &str) -> u64 {
    let line = err.lines().find(|l| l.contains("rejected ")).unwrap();
    let tail = line.split("rejected ").nth(1).unwrap();
    let part = tail.split(", ").find(|p| p.ends_with(what)).unwrap();
    part.split(' ').next().unwrap().parse().unwrap()
}

/// Every detected box with the largest IoU it has with a distractor box of `kind` (lamps are
/// static: their rows have no frame and apply to every frame).
fn overlap_with(seq: &Path, kind: &str) -> (usize, f64) {
    let ds = rotorcast::synth::truth::read_distractors(&seq.join("distractors.csv")).unwrap();
    let ds: Vec<_> = ds.into_iter().filter(|d| d.kind == kind).collect();
    let det = annotations::read(&seq.join("detections.txt"), ParseOptions::default()).unwrap();
    let mut worst = 0.0f64;
    for t in &det.tracks {
        for f in &t.frames {
            for d in ds.iter().filter(|d| d.k.is_none_or(|k| k == f.k)) {
                worst = worst.max(rotorcast::detect::score::iou(&d.bbox, &f.bbox));
            }
        }
    }
    (ds.len(), worst)
}

#[test]
fn flickering_lamps_are_never_reported_as_drones() {
    let (_tmp, seq, v, err) = detect_with(&["--lamps", "3"], "21");
    let (lamps, worst) = overlap_with(&seq, "lamp");
    assert_eq!(lamps, 3);
    assert_eq!(worst, 0.0, "a detection overlaps a lamp");
    // The lamps were seen as steady discs and rejected by their phase, not missed.
    assert!(rejected(&err, "flicker discs") > 0, "{err}");
    assert!(at(&v, 0.5)["f1"].as_f64().unwrap() >= 0.95, "{v}");
    assert!(at(&v, 0.5)["max_id_switches_per_track"].as_u64().unwrap() <= 1, "{v}");
}

#[test]
fn movers_without_rotors_are_not_drones() {
    let (_tmp, seq, v, _) = detect_with(&["--movers", "3"], "22");
    let ds = rotorcast::synth::truth::read_distractors(&seq.join("distractors.csv")).unwrap();
    assert!(!ds.is_empty());
    let det = annotations::read(&seq.join("detections.txt"), ParseOptions::default()).unwrap();
    // No detection is a mover: none matches a mover's box at its frame (IoU ≥ 0.3).
    for t in &det.tracks {
        for f in &t.frames {
            for d in ds.iter().filter(|d| d.k == Some(f.k)) {
                assert!(
                    rotorcast::detect::score::iou(&d.bbox, &f.bbox) < 0.3,
                    "frame {}: {d:?} against {:?}",
                    f.k,
                    f.bbox
                );
            }
        }
    }
    assert!(at(&v, 0.5)["f1"].as_f64().unwrap() >= 0.95, "{v}");
    assert!(at(&v, 0.5)["max_id_switches_per_track"].as_u64().unwrap() <= 1, "{v}");
}

#[test]
fn dense_fast_hot_pixels_are_rejected() {
    // 200 hot pixels at 2–20 kHz (random polarity: their periods are neither steady nor mostly
    // in band; the neighbour test catches the ones that look steady).
    let (_tmp, _seq, v, _) =
        detect_with(&["--hot-pixels", "200", "--hot-rate", "2000-20000"], "23");
    assert_eq!(v["pooled"]["detected_tracks"], v["pooled"]["gt_tracks"], "{v}");
    assert!(at(&v, 0.5)["f1"].as_f64().unwrap() >= 0.95, "{v}");
    assert!(at(&v, 0.5)["max_id_switches_per_track"].as_u64().unwrap() <= 1, "{v}");
}

#[test]
fn drones_entering_and_leaving_the_view_are_found_while_in_view() {
    let (_tmp, _seq, v, _) = detect_with(&["--enter-leave"], "24");
    assert!(at(&v, 0.5)["f1"].as_f64().unwrap() >= 0.95, "{v}");
    assert!(at(&v, 0.5)["max_id_switches_per_track"].as_u64().unwrap() <= 1, "{v}");
}

/// The two measuring scripts run end to end on tiny datasets and print their tables (they need
/// `python3`, as the Python module's tests do).
#[test]
fn the_measuring_scripts_print_their_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("syn");
    ok(&run(
        &[
            "--quiet",
            "synth",
            "--sequences",
            "1",
            "--duration",
            "2",
            "--drones",
            "1",
            "--lamps",
            "1",
            "--seed",
            "2",
            "--out",
        ],
        &[&root],
    ));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts");
    let py = |args: &[&std::ffi::OsStr]| {
        let out = Command::new("python3")
            .args(args)
            .output()
            .expect("python3 is needed to run scripts/*.py");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap()
    };
    let bin = std::ffi::OsStr::new(bin());
    let table = py(&[
        script.join("detect-vs-annotated.py").as_os_str(),
        root.as_os_str(),
        "--bin".as_ref(),
        bin,
    ]);
    assert!(table.starts_with("1 sequences of "), "{table}");
    for boxes in ["annotated", "detected"] {
        for m in ["linear", "kalman", "kalman-rpm", "imm-ct"] {
            let row = table
                .lines()
                .find(|l| l.starts_with(&format!("| {boxes} |")) && l.contains(&format!("| {m} |")))
                .unwrap_or_else(|| panic!("{boxes} {m}: {table}"));
            let frames: usize = row.split('|').nth(2).unwrap().trim().parse().unwrap();
            assert!(frames > 30, "{row}");
        }
    }
    let work = tmp.path().join("sweep");
    let sweep = py(&[
        script.join("detect-sweep.py").as_os_str(),
        "--bin".as_ref(),
        bin,
        "--work".as_ref(),
        work.as_os_str(),
        "--sequences".as_ref(),
        "1".as_ref(),
        "--duration".as_ref(),
        "1".as_ref(),
    ]);
    let rows: Vec<&str> =
        sweep.lines().filter(|l| l.starts_with("| ") && !l.starts_with("| distractors")).collect();
    assert_eq!(rows.len(), 6, "{sweep}");
    assert!(
        rows[1].starts_with("| lamps 1-3 |") && rows[1].split('|').nth(9).unwrap().trim() == "0",
        "no box on a lamp: {sweep}"
    );
}

/// Frame → ids of the boxes of an annotation file at that frame.
fn boxes_per_frame(path: &Path) -> std::collections::BTreeMap<i64, Vec<u32>> {
    let mut per_k = std::collections::BTreeMap::<i64, Vec<u32>>::new();
    for t in annotations::read(path, ParseOptions::default()).unwrap().tracks {
        for f in &t.frames {
            per_k.entry(f.k).or_default().push(t.id);
        }
    }
    per_k
}

/// The frame with the most boxes at or after `from`, ties to the earliest, with its ids.
fn most_boxes(per_k: &std::collections::BTreeMap<i64, Vec<u32>>, from: i64) -> (i64, Vec<u32>) {
    let mut best = (i64::MIN, Vec::new());
    for (&k, ids) in per_k.range(from..) {
        if best.0 == i64::MIN || ids.len() > best.1.len() {
            best = (k, ids.clone());
        }
    }
    best
}

/// `<polyline>` elements of an SVG drawn in `colour`.
fn polylines_in(svg: &str, colour: plotters::style::RGBColor) -> usize {
    let stroke = format!("stroke=\"#{:02X}{:02X}{:02X}\"", colour.0, colour.1, colour.2);
    svg.split("<polyline")
        .skip(1)
        .filter(|e| e[..e.find('>').unwrap_or(e.len())].contains(&stroke))
        .count()
}

#[test]
fn the_figure_shows_the_frame_with_the_most_boxes_and_its_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("syn");
    ok(&run(
        &[
            "--quiet",
            "synth",
            "--sequences",
            "1",
            "--duration",
            "1",
            "--drones",
            "2",
            "--seed",
            "1",
            "--out",
        ],
        &[&root],
    ));
    let seq = root.join("0");
    // A folder that does not exist yet is created.
    let plots = tmp.path().join("plots");
    let out = run(&["detect", "--sequence"], &[&seq, Path::new("--plots"), &plots]);
    ok(&out);
    // After the first window: 3 frames after the one that holds the first event.
    let events = seq.join("Event/events.raw");
    let mut src = formats::open(&events, &formats::OpenOptions::default()).unwrap();
    let mut batch = EventBatch::default();
    assert!(src.next_batch(&mut batch, 1).unwrap());
    let from = rotorcast::detect::frame_of(batch.t[0]) + 3;
    let (k, ids) = most_boxes(&boxes_per_frame(&seq.join("detections.txt")), from);
    assert_eq!(ids.len(), 2, "frame {k}: {ids:?}");
    let svg_path = plots.join(format!("detect_0_k{k}.svg"));
    assert!(
        svg_path.is_file() && plots.join(format!("detect_0_k{k}.png")).is_file(),
        "{:?}",
        std::fs::read_dir(&plots).unwrap().collect::<Vec<_>>()
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains(&format!("figure {}", svg_path.display()))
    );
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    let truth_at_k = boxes_per_frame(&seq.join("coordinates.txt")).get(&k).map_or(0, |v| v.len());
    assert!(truth_at_k > 0);
    let title = format!(
        "Sequence 0, frame {k} (t = {:.3} s): 2 detected boxes, {truth_at_k} ground-truth box",
        (k * 33_333) as f64 * 1e-6
    );
    assert!(svg.contains(&title), "no title {title:?}");
    // One outline per reported box, in its track's colour.
    let drawn: usize = ids
        .iter()
        .map(|&id| polylines_in(&svg, rotorcast::eval::plots::detections::track_colour(id)))
        .sum();
    assert_eq!(drawn, ids.len());
    for id in &ids {
        assert!(svg.contains(&format!("track {id}: ")), "no legend entry for track {id}");
    }
    assert!(svg.contains("ground truth") && svg.contains("coordinates.txt"));
    assert!(svg.contains("blade-pass frequency (Hz)"));
    // The two maps are embedded images (typed for SVG readers), not one element per pixel.
    assert_eq!(svg.matches("<image").count(), 2);
    assert_eq!(svg.matches("href=\"data:image/png;base64,").count(), 2);
    assert!(svg.len() < 2_000_000, "{} bytes", svg.len());

    // The event file alone, its ground truth given: the same frame, named after the sequence
    // folder; the detections on stdout as without --plots.
    let plots2 = tmp.path().join("plots2");
    let out = run(
        &["--quiet", "detect", "--out", "-", "--events"],
        &[
            &events,
            Path::new("--truth"),
            &seq.join("coordinates.txt"),
            Path::new("--plots"),
            &plots2,
        ],
    );
    ok(&out);
    assert_eq!(out.stdout, std::fs::read(seq.join("detections.txt")).unwrap());
    assert!(out.stderr.is_empty(), "{}", String::from_utf8_lossy(&out.stderr));
    let svg2 = std::fs::read_to_string(plots2.join(format!("detect_0_k{k}.svg"))).unwrap();
    assert!(svg2.contains(&title));
}

#[test]
fn plots_options_are_checked_before_detecting() {
    let tmp = tempfile::tempdir().unwrap();
    let not_a_dir = tmp.path().join("file");
    std::fs::write(&not_a_dir, "x").unwrap();
    // --truth needs --plots, and a --fred run reads each sequence's own.
    let out = run(&["--quiet", "detect", "--events", "x.raw", "--truth", "t.txt"], &[]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let out =
        run(&["--quiet", "detect", "--fred", "r", "--truth", "t.txt", "--plots"], &[tmp.path()]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    // A --plots that is not a folder fails, naming it, before anything is read or written.
    let seq = tmp.path().join("seq");
    std::fs::create_dir_all(seq.join("Event")).unwrap();
    std::fs::write(seq.join("Event/events.raw"), "").unwrap();
    let out = run(&["--quiet", "detect", "--sequence"], &[&seq, Path::new("--plots"), &not_a_dir]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--plots"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!seq.join("detections.txt").exists());
    // An explicit ground truth that does not read is an input error (exit 2, naming it).
    let out = run(
        &["--quiet", "detect", "--sequence"],
        &[
            &seq,
            Path::new("--plots"),
            &tmp.path().join("p"),
            Path::new("--truth"),
            &tmp.path().join("missing.txt"),
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.txt"));
}

#[test]
fn the_snapshot_changes_no_result_and_picks_the_frame_with_the_most_boxes() {
    use rotorcast::detect::{snapshot::ChosenBy, DetectConfig, Detector};
    // The rotor patch of the lamp test, fed in batches that split frames.
    let ev = patch_events(|x, y| {
        y.atan2(x).rem_euclid(std::f64::consts::PI) / std::f64::consts::PI * 10_000.0
    });
    let feed = |snapshot: bool| {
        let mut d =
            Detector::new(Geometry::GEN41, &DetectConfig::default()).with_snapshot(snapshot);
        for c in (0..ev.len()).step_by(7_777) {
            let part: EventBatch = ev.iter().skip(c).take(7_777).collect();
            d.push(&part);
        }
        let copies = d.snapshot_copies();
        let (boxes, stats, _, snap) = d.finish_with_snapshot();
        (boxes, stats, snap, copies)
    };
    let (boxes, stats, none, no_copies) = feed(false);
    assert!(none.is_none() && no_copies == 0);
    let (boxes_s, stats_s, snap, copies) = feed(true);
    assert_eq!((boxes_s, stats_s), (boxes.clone(), stats));
    let snap = snap.unwrap();
    let mut per_k = std::collections::BTreeMap::<i64, Vec<u32>>::new();
    for b in &boxes {
        per_k.entry(b.k).or_default().push(b.id);
    }
    let from = rotorcast::detect::frame_of(stats.first_t.unwrap()) + 3;
    let (k, ids) = most_boxes(&per_k, from);
    assert_eq!((snap.k, snap.chosen_by, snap.boxes.len()), (k, ChosenBy::Boxes, ids.len()));
    // The frame's drone is the patch, its discs and candidates inside it, its events those of
    // its block.
    assert_eq!(snap.drones.len(), 1);
    assert!(snap
        .candidates
        .iter()
        .all(|&(x, y)| (300..332).contains(&x) && (200..232).contains(&y)));
    let t_k = snap.k * 33_333;
    let in_block = ev.iter().filter(|e| e.t > t_k - 33_333 && e.t <= t_k).count() as u64;
    assert_eq!(snap.block_events, in_block);
    assert!(
        snap.frequency_hz(316, 216).is_some_and(|f| (f - 100.0).abs() < 5.0),
        "{:?}",
        snap.frequency_hz(316, 216)
    );
    // Copies are rare: a few among the 30 frames.
    assert!(copies <= 4, "{copies} copies");
}
