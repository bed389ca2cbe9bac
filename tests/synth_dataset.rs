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
        let (shifted, _) = read_all(&mut *formats::open(&raw, &OpenOptions::default()).unwrap()).unwrap();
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
        let ann = annotations::read(&s.dir.join("coordinates.txt"), ParseOptions::default()).unwrap();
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
        std::fs::write(&bad, "k,time_s,track_id,rotor,blades,rpm,mean_rpm\n0,0.0,1,0,2,5000.0\n").unwrap();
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
    let raw = |f: &[(String, Vec<u8>)]| f.iter().find(|(n, _)| n.ends_with("events.raw")).unwrap().1.clone();
    assert_ne!(raw(&a), raw(&c));
    let coords = |f: &[(String, Vec<u8>)]| f.iter().find(|(n, _)| n.ends_with("coordinates.txt")).unwrap().1.clone();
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
        .args(["--sequences", "2", "--duration", "0.3", "--drones", "2", "--blades", "3", "--seed", "4"])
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
