//! The FRED-layout writer: files decode back to exactly the generated events, annotations parse
//! back to the truth, and the output is a pure function of the seed (any thread count).

use rotorcast::events::read_all;
use rotorcast::formats::{self, OpenOptions};
use rotorcast::fred::annotations::{self, ParseOptions};
use rotorcast::synth::{truth, write_dataset, DatasetConfig, SceneConfig};
use std::path::Path;

fn small(seed: u64) -> DatasetConfig {
    DatasetConfig {
        sequences: 3,
        seed,
        drones: (1, 2),
        scene: SceneConfig { duration_s: 0.4, ..SceneConfig::default() },
        test_fraction: 0.34,
        ..DatasetConfig::default()
    }
}

fn files(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn written_evt3_decodes_to_exactly_the_generated_events() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small(5);
    let summary = write_dataset(dir.path(), &cfg).unwrap();
    assert_eq!(summary.sequences.len(), 3);
    for s in &summary.sequences {
        let scene = cfg.scene(s.id);
        let want = scene.events(0, scene.duration_us());
        assert_eq!(want.len() as u64, s.stats.events);
        assert!(want.len() > 100_000, "sequence {}: {} events", s.id, want.len());
        let raw = s.dir.join("Event/events.raw");
        let no_shift = OpenOptions { time_shift: false, ..Default::default() };
        let (got, _) = read_all(&mut *formats::open(&raw, &no_shift).unwrap()).unwrap();
        assert_eq!(got, want, "sequence {}", s.id);
        // The first event is within the first TIME_HIGH period, so OpenEB's default shift is
        // zero and times line up with the annotations as decoded by default too.
        let (shifted, _) =
            read_all(&mut *formats::open(&raw, &OpenOptions::default()).unwrap()).unwrap();
        assert_eq!(shifted.t, want.t);
    }
}

#[test]
fn coordinates_and_truth_files_match_the_in_memory_truth() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small(6);
    let summary = write_dataset(dir.path(), &cfg).unwrap();
    for s in &summary.sequences {
        let scene = cfg.scene(s.id);
        let ann =
            annotations::read(&s.dir.join("coordinates.txt"), ParseOptions::default()).unwrap();
        assert_eq!(ann.tracks.len(), scene.drones.len());
        assert_eq!(ann.replaced, 0);
        for (track, drone) in ann.tracks.iter().zip(&scene.drones) {
            assert_eq!(track.id, drone.track_id);
            assert_eq!(track.class.as_deref(), Some(drone.class.name()));
            assert_eq!(track.frames.len() as i64, scene.frames());
            for f in &track.frames {
                let truth = &scene.truth_at(f.k)[drone.track_id as usize - 1];
                assert_eq!(Some(f.bbox), truth.bbox, "k {}", f.k);
            }
        }
        let rpm = std::fs::read_to_string(s.dir.join("truth_rpm.csv")).unwrap();
        let rows: Vec<&str> = rpm.lines().collect();
        assert_eq!(rows[0], "k,time_s,track_id,rotor,blades,rpm,mean_rpm");
        assert_eq!(rows.len() - 1, scene.frames() as usize * scene.drones.len() * 4);
        // Row for frame 3, first drone, rotor 2.
        let r: Vec<&str> = rows[1 + 3 * scene.drones.len() * 4 + 2].split(',').collect();
        let truth = &scene.truth_at(3)[0];
        assert_eq!(r[..5], ["3", "0.099999", "1", "2", &truth.blades.to_string()]);
        assert!((r[5].parse::<f64>().unwrap() - truth.rotor_rpm[2]).abs() < 1e-3);
        assert!((r[6].parse::<f64>().unwrap() - truth.mean_rpm()).abs() < 1e-3);
        let track = std::fs::read_to_string(s.dir.join("truth_track.csv")).unwrap();
        assert_eq!(track.lines().count() - 1, scene.frames() as usize * scene.drones.len());
        // The readers give back the same truth.
        let rpm = truth::read_rpm(&s.dir.join("truth_rpm.csv")).unwrap();
        let centres = truth::read_track(&s.dir.join("truth_track.csv")).unwrap();
        assert_eq!(rpm.len(), scene.frames() as usize * scene.drones.len());
        for k in [0, 5, scene.frames() - 1] {
            for t in scene.truth_at(k) {
                let r = &rpm[&(t.track_id, k)];
                assert_eq!(r.blades, t.blades);
                assert!((r.mean_rpm - t.mean_rpm()).abs() < 1e-3);
                assert!(r.rotor_rpm.iter().zip(&t.rotor_rpm).all(|(a, b)| (a - b).abs() < 1e-3));
                let c = centres[&(t.track_id, k)];
                assert!((c.0 - t.center.0).abs() < 1e-4 && (c.1 - t.center.1).abs() < 1e-4);
            }
        }
        let bad = s.dir.join("bad.csv");
        std::fs::write(&bad, "k,time_s,track_id,rotor,blades,rpm,mean_rpm\n0,0.0,1,0,2,5000.0\n")
            .unwrap();
        let e = truth::read_rpm(&bad).unwrap_err();
        assert!(e.to_string().contains("bad.csv:2"), "{e}");
    }
    assert_eq!(std::fs::read_to_string(dir.path().join("train_split.txt")).unwrap(), "0/\n1/\n");
    assert_eq!(std::fs::read_to_string(dir.path().join("test_split.txt")).unwrap(), "2/\n");
}

#[test]
fn same_seed_gives_identical_files_for_any_thread_count_and_another_seed_differs() {
    let run = |seed: u64, threads: usize| {
        let dir = tempfile::tempdir().unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| write_dataset(dir.path(), &small(seed)).unwrap());
        files(dir.path())
    };
    let a = run(7, 1);
    let b = run(7, 3);
    assert_eq!(a.len(), 3 * 5 + 2);
    assert!(a == b, "same seed, different files");
    let c = run(8, 2);
    let raw = |f: &[(String, Vec<u8>)]| {
        f.iter().find(|(n, _)| n.ends_with("events.raw")).unwrap().1.clone()
    };
    assert_ne!(raw(&a), raw(&c));
    let coords = |f: &[(String, Vec<u8>)]| {
        f.iter().find(|(n, _)| n.ends_with("coordinates.txt")).unwrap().1.clone()
    };
    assert_ne!(coords(&a), coords(&c));
}

#[test]
fn bad_configurations_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = small(1);
    cfg.drones = (3, 1);
    let e = write_dataset(dir.path(), &cfg).unwrap_err();
    assert_eq!(e.exit_code(), 2, "{e}");
    let mut cfg = small(1);
    cfg.scene.duration_s = -1.0;
    assert_eq!(write_dataset(dir.path(), &cfg).unwrap_err().exit_code(), 2);
    let mut cfg = small(1);
    cfg.scene.geometry.width = 4096;
    assert_eq!(write_dataset(dir.path(), &cfg).unwrap_err().exit_code(), 2);
}

#[test]
fn cli_writes_a_dataset_and_rejects_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let bin = env!("CARGO_BIN_EXE_rotorcast");
    let st = std::process::Command::new(bin)
        .args(["--quiet", "synth", "--out"])
        .arg(&out)
        .args([
            "--sequences",
            "2",
            "--duration",
            "0.3",
            "--drones",
            "2",
            "--blades",
            "3",
            "--seed",
            "4",
        ])
        .status()
        .unwrap();
    assert!(st.success());
    let ann = annotations::read(&out.join("1/coordinates.txt"), ParseOptions::default()).unwrap();
    assert_eq!(ann.tracks.len(), 2);
    assert!(out.join("1/Event/events.raw").is_file() && out.join("test_split.txt").is_file());
    let rpm = std::fs::read_to_string(out.join("0/truth_rpm.csv")).unwrap();
    assert!(rpm.lines().skip(1).all(|l| l.split(',').nth(4) == Some("3")));
    for bad in [["--drones", "3-1"], ["--blades", "0"], ["--classes", "zeppelin"]] {
        let fresh = dir.path().join(format!("bad{}", bad[1]));
        let o = std::process::Command::new(bin)
            .args(["--quiet", "synth", "--out"])
            .arg(&fresh)
            .args(bad)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(!String::from_utf8_lossy(&o.stderr).contains("not empty"), "{bad:?}");
    }
    // Never overwrite an existing dataset: a folder that is not empty is refused untouched.
    let before = std::fs::read(out.join("1/coordinates.txt")).unwrap();
    let o = std::process::Command::new(bin)
        .args(["--quiet", "synth", "--seed", "9", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not empty"));
    assert_eq!(std::fs::read(out.join("1/coordinates.txt")).unwrap(), before);
}

/// FNV-1a over every file's relative path, a zero byte and its bytes, in path order.
fn digest(files: &[(String, Vec<u8>)]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (name, bytes) in files {
        for &b in name.as_bytes().iter().chain([0u8].iter()).chain(bytes) {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

fn synth_cli(out: &Path, args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_rotorcast"))
        .args(["--quiet", "synth", "--out"])
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn default_options_write_the_same_bytes_as_before_distractors_existed() {
    // The digest of this command's output as written before lamps, movers, --enter-leave and
    // --hot-rate existed: all off by default (or at the old fixed rates), they change no byte.
    const BEFORE: u64 = 0x6545_1f6d_d616_efeb;
    let dir = tempfile::tempdir().unwrap();
    let base = ["--sequences", "2", "--duration", "0.3", "--seed", "11"];
    for (name, extra) in [
        ("plain", &[][..]),
        ("explicit", &["--lamps", "0", "--movers", "0-0", "--hot-rate", "100-1000"][..]),
    ] {
        let out = dir.path().join(name);
        let o = synth_cli(&out, &[&base[..], extra].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let f = files(&out);
        assert_eq!(f.len(), 2 * 5 + 2, "{name}: {:?}", f.iter().map(|x| &x.0).collect::<Vec<_>>());
        assert_eq!(digest(&f), BEFORE, "{name}: the default output changed");
    }
}

fn with_distractors(seed: u64) -> DatasetConfig {
    DatasetConfig {
        sequences: 2,
        seed,
        drones: (1, 2),
        lamps: (1, 3),
        movers: (1, 2),
        scene: SceneConfig {
            geometry: rotorcast::events::Geometry { width: 640, height: 360 },
            duration_s: 0.4,
            enter_leave: true,
            ..SceneConfig::default()
        },
        test_fraction: 0.5,
    }
}

#[test]
fn distractor_truth_matches_the_scene_and_the_files_are_a_function_of_the_seed() {
    let run = |cfg: &DatasetConfig, threads: usize| {
        let dir = tempfile::tempdir().unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| write_dataset(dir.path(), cfg).unwrap());
        (files(dir.path()), dir)
    };
    let cfg = with_distractors(3);
    let (a, dir) = run(&cfg, 1);
    let (b, _) = run(&cfg, 2);
    assert_eq!(a.len(), 2 * 6 + 2);
    assert!(a == b, "same seed, different files");
    let plain = DatasetConfig { lamps: (0, 0), movers: (0, 0), ..with_distractors(3) };
    let (c, _) = run(&plain, 2);
    let raw = |f: &[(String, Vec<u8>)]| {
        f.iter().find(|(n, _)| n.ends_with("events.raw")).unwrap().1.clone()
    };
    assert_ne!(raw(&a), raw(&c), "the distractors add events");
    for id in 0..2u32 {
        let scene = cfg.scene(id);
        let g = scene.config.geometry;
        assert!(!scene.lamps.is_empty() && !scene.movers.is_empty());
        let seq = dir.path().join(id.to_string());
        let rows = truth::read_distractors(&seq.join("distractors.csv")).unwrap();
        let lamps: Vec<_> = rows.iter().filter(|r| r.kind == "lamp").collect();
        assert_eq!(lamps.len(), scene.lamps.len());
        for (row, lamp) in lamps.iter().zip(&scene.lamps) {
            assert_eq!((row.id, row.k, row.time_s), (lamp.id, None, None));
            assert_eq!(row.frequency_hz, Some(lamp.flicker_hz()));
            assert!(lamp.flicker_hz() == 100.0 || lamp.flicker_hz() == 120.0);
            assert_eq!(Some(row.bbox), lamp.bbox(g));
            // Clear of every drone's box at every frame (this scene leaves room for that).
            let ann =
                annotations::read(&seq.join("coordinates.txt"), ParseOptions::default()).unwrap();
            for f in ann.tracks.iter().flat_map(|t| &t.frames) {
                let (p, q) = (row.bbox, f.bbox);
                assert!(
                    p.x2 <= q.x1 || q.x2 <= p.x1 || p.y2 <= q.y1 || q.y2 <= p.y1,
                    "lamp {p:?} meets drone box {q:?} at k {}",
                    f.k
                );
            }
        }
        let mut movers = 0;
        for row in rows.iter().filter(|r| r.kind != "lamp") {
            let m = scene.movers.iter().find(|m| m.id == row.id).expect("a mover of the scene");
            assert_eq!(row.kind, m.kind());
            let k = row.k.expect("movers have a row per frame");
            assert!((row.time_s.unwrap() - k as f64 * 0.033333).abs() < 1e-6);
            assert_eq!(
                Some(row.bbox),
                m.bbox((k * 33_333) as f64 * 1e-6, g),
                "mover {} k {k}",
                m.id
            );
            movers += 1;
        }
        let in_view: usize = scene
            .movers
            .iter()
            .map(|m| {
                (0..scene.frames())
                    .filter(|&k| m.bbox((k * 33_333) as f64 * 1e-6, g).is_some())
                    .count()
            })
            .sum();
        assert_eq!(movers, in_view);
        let json = std::fs::read_to_string(seq.join("scene.json")).unwrap();
        assert!(
            json.contains("\"lamps\"")
                && json.contains("\"movers\"")
                && json.contains("\"enter_leave\": true")
        );
    }
}

#[test]
fn drones_entering_and_leaving_are_annotated_only_in_view_with_clipped_boxes() {
    let cfg = DatasetConfig {
        sequences: 6,
        drones: (1, 3),
        scene: SceneConfig {
            geometry: rotorcast::events::Geometry { width: 640, height: 360 },
            duration_s: 5.0,
            enter_leave: true,
            ..SceneConfig::default()
        },
        ..DatasetConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let (mut clipped, mut out_of_view) = (0, 0);
    for id in 0..cfg.sequences as u32 {
        let scene = cfg.scene(id);
        let (w, h) = (scene.config.geometry.width as f64, scene.config.geometry.height as f64);
        let seq = dir.path().join(id.to_string());
        std::fs::create_dir_all(&seq).unwrap();
        let boxes = rotorcast::synth::dataset::write_truth(&seq, &scene).unwrap();
        let ann = annotations::read(&seq.join("coordinates.txt"), ParseOptions::default()).unwrap();
        assert_eq!(ann.tracks.iter().map(|t| t.frames.len()).sum::<usize>(), boxes);
        let rpm = truth::read_rpm(&seq.join("truth_rpm.csv")).unwrap();
        let centres = truth::read_track(&seq.join("truth_track.csv")).unwrap();
        let mut annotated = std::collections::BTreeSet::new();
        for t in &ann.tracks {
            let i = t.id as usize - 1;
            let drone = &scene.drones[i];
            for f in &t.frames {
                let b = f.bbox;
                assert!(
                    b.x1 >= 0.0
                        && b.y1 >= 0.0
                        && b.x2 <= w
                        && b.y2 <= h
                        && b.x2 > b.x1
                        && b.y2 > b.y1,
                    "{b:?}"
                );
                assert_eq!(Some(b), scene.truth_at(f.k)[i].bbox);
                let (x1, y1, x2, y2) = drone.extent(&drone.pose((f.k * 33_333) as f64 * 1e-6));
                if x1 < 0.0 || y1 < 0.0 || x2 > w || y2 > h {
                    // Partly out of view: clipped at the sensor's edge, as FRED's x2 at 1280.
                    assert!(b.x1 == 0.0 || b.y1 == 0.0 || b.x2 == w || b.y2 == h, "{b:?}");
                    clipped += 1;
                }
                annotated.insert((t.id, f.k));
            }
        }
        // Every frame a drone is in view is annotated, and only those have truth rows.
        for k in 0..scene.frames() {
            for t in scene.truth_at(k) {
                assert_eq!(
                    t.bbox.is_some(),
                    annotated.contains(&(t.track_id, k)),
                    "track {} k {k}",
                    t.track_id
                );
                out_of_view += t.bbox.is_none() as usize;
            }
        }
        assert!(
            rpm.keys().copied().eq(annotated.iter().copied())
                && centres.keys().copied().eq(annotated.iter().copied())
        );
        // The first drone always starts or ends out of view.
        let first = &ann
            .tracks
            .iter()
            .find(|t| t.id == 1)
            .expect("drone 1 is in view at some frame")
            .frames;
        assert!(
            first[0].k > 0 || first[first.len() - 1].k < scene.frames() - 1,
            "sequence {id}: drone 1 never leaves the view"
        );
    }
    assert!(
        clipped > 20 && out_of_view > 50,
        "{clipped} clipped boxes, {out_of_view} drone-frames out of view"
    );
}

#[test]
fn cli_distractor_options_and_their_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let args = [
        "--sequences",
        "1",
        "--duration",
        "0.3",
        "--geometry",
        "320x240",
        "--lamps",
        "2",
        "--movers",
        "1",
        "--hot-pixels",
        "5",
    ];
    let o = synth_cli(
        &out,
        &[&args[..], &["--hot-rate", "5000", "--enter-leave", "--seed", "3"]].concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = truth::read_distractors(&out.join("0/distractors.csv")).unwrap();
    assert_eq!(rows.iter().filter(|r| r.kind == "lamp").count(), 2);
    assert!(rows.iter().any(|r| r.kind == "bird" || r.kind == "branch"));
    let scene: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("0/scene.json")).unwrap()).unwrap();
    let hot = scene["hot_pixels"].as_array().unwrap();
    assert_eq!(hot.len(), 5);
    assert!(hot.iter().all(|h| h[2].as_f64() == Some(5000.0)), "{hot:?}");
    for (bad, flag) in [
        (&["--lamps", "21"][..], "--lamps"),
        (&["--lamps", "3-1"], "--lamps"),
        (&["--movers", "many"], "--movers"),
        (&["--hot-rate", "900-100"], "--hot-rate"),
        (&["--hot-rate=-5"], "--hot-rate"),
        (&["--enter-leave", "--steady"], "--enter-leave"),
    ] {
        let o = synth_cli(&dir.path().join(format!("bad{}", bad.join(""))), bad);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {err}");
        assert!(err.contains(flag), "{bad:?}: {err}");
    }
}
