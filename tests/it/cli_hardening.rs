//! Hardening through the real binary: bounded options (exit 2 naming the option), damaged data
//! reported with one `rotorcast: warning:` line (an error with `--strict`), honest `refined` help, and
//! `synth` bounded by what a camera produces, leaving no partial folder.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn rotorcast(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorcast")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The vendored street recording with 64 KiB of seeded random bytes written into its middle.
fn damaged_copy(dir: &Path) -> PathBuf {
    let mut bytes = std::fs::read(common::vendored("gen41_street_evt3.raw")).unwrap();
    let mut x = 12u64;
    for b in &mut bytes[300_000..300_000 + (1 << 16)] {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        *b = (x >> 56) as u8;
    }
    let p = dir.join("damaged.raw");
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn damaged_evt3_warns_once_naming_file_offset_and_counts() {
    let dir = tempfile::tempdir().unwrap();
    let p = damaged_copy(dir.path());
    let (code, out, err) = rotorcast(&["info", s(&p)]);
    assert_eq!(code, 0, "{err}");
    let warnings: Vec<&str> =
        err.lines().filter(|l| l.starts_with("rotorcast: warning:")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    let w = warnings[0];
    assert!(w.contains("damaged.raw") && w.contains("first sign in bytes"), "{w}");
    assert!(w.contains("undefined words") && w.contains("outside the sensor"), "{w}");
    assert!(out.contains("damage          first sign in bytes"), "{out}");
    let (code, out, _) = rotorcast(&["info", "--json", s(&p)]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["damaged"], true);
    assert!(v["damage"]["invalid_words"].as_u64().unwrap() > 1000, "{v}");
    // The first damaged block starts at or before the damage (offset 300 000).
    let first = v["damage"]["first_bytes"][0].as_u64().unwrap();
    assert!(first <= 300_000 && v["damage"]["first_bytes"][1].as_u64().unwrap() > 300_000, "{v}");
    let (code, out, err) = rotorcast(&["decode", s(&p)]);
    assert_eq!(code, 0, "{err}");
    assert!(out.len() > 1000);
    assert_eq!(err.lines().filter(|l| l.starts_with("rotorcast: warning:")).count(), 1, "{err}");
    // --quiet hides progress and notes, never a warning about the data.
    let (code, _, quiet) = rotorcast(&["--quiet", "info", s(&p)]);
    assert_eq!(code, 0);
    assert_eq!(
        quiet
            .lines()
            .filter(|l| l.starts_with("rotorcast: warning:") && l.contains("data looks damaged"))
            .count(),
        1,
        "{quiet}"
    );
}

#[test]
fn strict_makes_damage_an_error_on_every_command_that_reads_events() {
    let dir = tempfile::tempdir().unwrap();
    let p = damaged_copy(dir.path());
    let boxes = dir.path().join("coordinates.txt");
    std::fs::write(&boxes, "0.0: 600, 300, 700, 400, 1\r\n0.033333: 600, 300, 700, 400, 1\r\n")
        .unwrap();
    for args in [
        vec!["info", "--strict", s(&p)],
        vec!["decode", "--strict", s(&p)],
        vec!["rpm", "--strict", "--events", s(&p), "--boxes", s(&boxes)],
    ] {
        let (code, _, err) = rotorcast(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains("damaged.raw: corrupt data at byte offset") && err.contains("--strict"),
            "{args:?}: {err}"
        );
    }
    // Clean data passes --strict.
    let clean = common::vendored("gen41_street_evt3.raw");
    let (code, _, err) = rotorcast(&["info", "--strict", s(&clean)]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn clean_real_fixtures_give_no_warning() {
    let mut files = vec![
        common::vendored("gen41_street_evt3.raw"),
        common::vendored("hdf5/a_small_50k/events.hdf5"),
    ];
    for f in [
        "events/evk4_evt3.raw",
        "events/evk4_same_as_evt3.dat",
        "events/gen3_sparklers_evt2.raw",
        "events/gen3_spinner_evt2.raw",
        "events/gen41_street_evt3.raw",
        "hdf5/a_small_50k/events.hdf5",
        "hdf5/b_multichunk_2M/events.hdf5",
        "hdf5/c_empty/events.hdf5",
        "hdf5/d_deep_btree_chunk16/events.hdf5",
    ] {
        // Shared fixtures where present (the vendored ones always).
        if cfg!(shared_fixtures) {
            files.push(common::shared_fixture(f));
        }
    }
    for f in &files {
        let (code, out, err) = rotorcast(&["info", "--strict", "--json", s(f)]);
        assert_eq!(code, 0, "{}: {err}", f.display());
        assert!(!err.contains("warning:"), "{}: {err}", f.display());
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["damaged"], false, "{}: {v}", f.display());
    }
}

#[test]
fn clean_synthetic_recordings_give_no_warning() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let (code, _, err) = rotorcast(&[
        "--quiet",
        "synth",
        "--out",
        s(&out),
        "--sequences",
        "2",
        "--duration",
        "1.5",
        "--drones",
        "1-3",
        "--seed",
        "5",
    ]);
    assert_eq!(code, 0, "{err}");
    for id in ["0", "1"] {
        let ev = out.join(id).join("Event/events.raw");
        let (code, _, err) = rotorcast(&["info", "--strict", s(&ev)]);
        assert_eq!(code, 0, "{err}");
        assert!(!err.contains("warning:"), "{err}");
    }
}

#[test]
fn out_of_range_options_exit_2_naming_the_option() {
    let v = common::vendored("gen41_street_evt3.raw");
    // 2·w·h must stay below 2^31 (pixel indices): a 65535² sensor asked for a 17 GB map. The
    // file's header gives no geometry, so --geometry is taken and checked.
    let dir = tempfile::tempdir().unwrap();
    let nogeo = dir.path().join("nogeo.raw");
    std::fs::write(&nogeo, b"% evt 3.0\n\x00\x80\x03\x00\x05\x20").unwrap();
    for g in ["65535x65535", "16385x16", "8192x8192"] {
        let (code, _, err) = rotorcast(&["info", "--geometry", g, s(&nogeo)]);
        assert_eq!(code, 2, "{g}: {err}");
        assert!(err.contains("--geometry") && err.contains("2^31"), "{err}");
    }
    let (code, _, err) = rotorcast(&["info", "--event-time-offset-us", "2000000000000", s(&v)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--event-time-offset-us"), "{err}");
    // In range but larger than the file's times: refused, not negative times with exit 0.
    for cmd in [vec!["info"], vec!["decode", "--limit", "3"]] {
        let mut args = cmd.clone();
        args.extend(["--event-time-offset-us", "99999999999", s(&v)]);
        let (code, out, err) = rotorcast(&args);
        assert_eq!(code, 2, "{args:?}: {out} {err}");
        assert!(err.contains("--event-time-offset-us") && err.contains("before time 0"), "{err}");
    }
    // A sane offset still works.
    let (code, out, err) =
        rotorcast(&["info", "--json", "--event-time-offset-us", "11000000", s(&v)]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["t_min_us"], 718_656);
}

#[test]
fn rpm_exits_2_naming_the_line_of_an_out_of_range_annotation_time() {
    let dir = tempfile::tempdir().unwrap();
    let boxes = dir.path().join("coordinates.txt");
    std::fs::write(&boxes, "0.0: 600, 300, 700, 400, 1\n1e13: 600, 300, 700, 400, 1\n").unwrap();
    let v = common::vendored("gen41_street_evt3.raw");
    let (code, out, err) = rotorcast(&["--quiet", "rpm", "--events", s(&v), "--boxes", s(&boxes)]);
    assert_eq!(code, 2, "{out} {err}");
    assert!(err.contains("coordinates.txt:2: time"), "{err}");
}

#[test]
fn refined_help_describes_the_fixed_25_ms_line_fit() {
    let (code, out, _) = rotorcast(&["rpm", "--help"]);
    assert_eq!(code, 0);
    assert!(!out.contains("period-adaptive"), "{out}");
    assert!(out.contains("fixed 25 ms"), "{out}");
}

#[test]
fn synth_refuses_more_than_a_camera_produces_and_leaves_no_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    for (opt, v, says) in [
        ("--drones", "1000", "camera"),
        ("--hot-pixels", "1000000000", "hot pixels"),
        ("--sequences", "1000000", "sequences"),
    ] {
        let (code, _, err) =
            rotorcast(&["--quiet", "synth", "--out", s(&out), opt, v, "--duration", "1"]);
        assert_eq!(code, 2, "{opt} {v}: {err}");
        assert!(err.contains(says), "{opt} {v}: {err}");
        assert!(!out.exists(), "{opt} {v} left {}", out.display());
    }
    // A run that fails while writing leaves nothing either: the out folder's parent is a file.
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    let (code, _, err) = rotorcast(&[
        "--quiet",
        "synth",
        "--out",
        s(&blocker.join("set")),
        "--sequences",
        "1",
        "--duration",
        "0.2",
    ]);
    assert_ne!(code, 0, "{err}");
    // A successful run renames its temporary folder: only the dataset is left.
    let (code, _, err) = rotorcast(&[
        "--quiet",
        "synth",
        "--out",
        s(&out),
        "--sequences",
        "1",
        "--duration",
        "0.3",
        "--drones",
        "1",
    ]);
    assert_eq!(code, 0, "{err}");
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with(".rotorcast-synth-")), "{names:?}");
    assert!(out.join("0/Event/events.raw").exists() && out.join("train_split.txt").exists());
}

/// A folder with one annotation-only FRED sequence `seq/` (linear and kalman score on it) and
/// boxes for `rpm` on the vendored street recording.
fn outputs_fixture(dir: &Path) -> (PathBuf, PathBuf) {
    let seq = dir.join("seq");
    std::fs::create_dir_all(&seq).unwrap();
    std::fs::copy(common::vendored("seq60_coordinates.txt"), seq.join("coordinates.txt")).unwrap();
    let boxes = dir.join("boxes.txt");
    std::fs::write(&boxes, "0.0: 600, 300, 700, 400, 1\r\n0.033333: 600, 300, 700, 400, 1\r\n")
        .unwrap();
    (seq, boxes)
}

/// Outputs are written through what their path names: a symlink's target (the link stays),
/// a FIFO or device in place (`/dev/full` is a write error, exit 1); only regular files are
/// replaced by a renamed temporary, created beside the resolved target.
#[test]
fn outputs_are_written_through_symlinks_fifos_and_devices() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let (seq, boxes) = outputs_fixture(dir.path());
    let street = common::vendored("gen41_street_evt3.raw");
    let elsewhere = dir.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let temporaries = |d: &Path| {
        std::fs::read_dir(d)
            .unwrap()
            .filter(|e| {
                e.as_ref().unwrap().file_name().to_string_lossy().starts_with(".rotorcast-")
            })
            .count()
    };
    // A symlink to an existing file and one to a file not yet there, for each command.
    for (name, args) in [
        ("decode.csv", vec!["decode", "--limit", "10", s(&street), "--csv"]),
        ("rpm.csv", vec!["rpm", "--events", s(&street), "--boxes", s(&boxes), "--out"]),
        ("eval.json", vec!["eval", "--methods", "linear,kalman", "--sequence", s(&seq), "--json"]),
    ] {
        for existing in [true, false] {
            let target = elsewhere.join(format!("{existing}-{name}"));
            if existing {
                std::fs::write(&target, "old").unwrap();
            }
            let link = dir.path().join(format!("link-{existing}-{name}"));
            std::os::unix::fs::symlink(&target, &link).unwrap();
            let mut a = args.clone();
            a.push(s(&link));
            let (code, _, err) = rotorcast(&[&["--quiet"], &a[..]].concat());
            assert_eq!(code, 0, "{a:?}: {err}");
            assert!(
                std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(),
                "{a:?}: the link was replaced"
            );
            assert_eq!(std::fs::read_link(&link).unwrap(), target);
            let text = std::fs::read_to_string(&target).unwrap();
            assert!(
                text.starts_with(if name.ends_with(".json") {
                    "{"
                } else if name == "rpm.csv" {
                    "k,time_s,"
                } else {
                    "t,x,y,p\n"
                }),
                "{a:?}: {text}"
            );
        }
    }
    assert_eq!((temporaries(dir.path()), temporaries(&elsewhere)), (0, 0));
    // A device: written in place, so /dev/full's "no space" is a write error (exit 1) and the
    // device node is untouched.
    for args in [
        vec!["decode", s(&street), "--csv", "/dev/full"],
        vec!["rpm", "--events", s(&street), "--boxes", s(&boxes), "--out", "/dev/full"],
        vec!["eval", "--methods", "linear,kalman", "--sequence", s(&seq), "--json", "/dev/full"],
    ] {
        let (code, _, err) = rotorcast(&[&["--quiet"], &args[..]].concat());
        assert_eq!(code, 1, "{args:?}: {err}");
        assert!(
            err.contains("/dev/full: cannot write: No space left on device"),
            "{args:?}: {err}"
        );
        assert!(std::fs::metadata("/dev/full").unwrap().file_type().is_char_device());
    }
    // A FIFO: its reader gets the bytes; the FIFO stays a FIFO.
    let fifo = dir.path().join("out.fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    let (code, _, err) =
        rotorcast(&["decode", "--limit", "2", "--no-time-shift", s(&street), "--csv", s(&fifo)]);
    assert_eq!(code, 0, "{err}");
    let got = reader.join().unwrap();
    assert_eq!(got.lines().count(), 3, "{got}");
    assert!(got.starts_with("t,x,y,p\n"), "{got}");
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
}

/// An output that cannot be written is exit 1 on every command, checked before any work.
#[test]
fn an_output_that_cannot_be_written_exits_1_on_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let (seq, boxes) = outputs_fixture(dir.path());
    let street = common::vendored("gen41_street_evt3.raw");
    let missing = dir.path().join("no/such/out.csv");
    let folder = dir.path().join("elsewhere");
    std::fs::create_dir_all(&folder).unwrap();
    for out in [&missing, &folder] {
        for args in [
            vec!["decode", s(&street), "--csv", s(out)],
            vec!["rpm", "--events", s(&street), "--boxes", s(&boxes), "--out", s(out)],
            vec!["eval", "--methods", "linear,kalman", "--sequence", s(&seq), "--json", s(out)],
            vec!["eval", "--methods", "linear,kalman", "--sequence", s(&seq), "--csv", s(out)],
            vec!["tune", "--fred", s(dir.path()), "--split", "all", "--synthetic", "--out", s(out)],
            vec!["crossval", "--fred", s(dir.path()), "--json", s(out)],
        ] {
            let (code, _, err) = rotorcast(&[&["--quiet"], &args[..]].concat());
            assert_eq!(code, 1, "{args:?}: {err}");
            assert!(err.contains(&format!("{}: cannot write: ", out.display())), "{args:?}: {err}");
        }
    }
    let (code, _, err) = rotorcast(&[
        "eval",
        "--sequence",
        s(&seq),
        "--plots",
        s(&dir.path().join("no/such/plots")),
    ]);
    assert_eq!(code, 1, "{err}");
}

/// Help names every input format and method, and documents every option.
#[test]
fn help_names_hdf5_every_method_and_the_seeds() {
    for cmd in ["info", "decode"] {
        let (code, out, _) = rotorcast(&[cmd, "--help"]);
        assert_eq!(code, 0);
        assert!(out.contains(".hdf5") && out.contains("HDF5"), "{cmd}: {out}");
    }
    let (_, out, _) = rotorcast(&["eval", "--help"]);
    let methods =
        out.split("--methods").nth(1).unwrap().split("--annotations").next().unwrap().to_string();
    for m in rotorcast::track::Method::ALL {
        assert!(
            methods.contains(&format!(" {},", m.name()))
                || methods.contains(&format!(" {}\n", m.name())),
            "eval --help omits {}: {methods}",
            m.name()
        );
    }
    for cmd in ["crossval", "synth"] {
        let (_, out, _) = rotorcast(&[cmd, "--help"]);
        // `--seed <SEED>  Text [default: …]`, not only `[default: …]`.
        let line = out.lines().find(|l| l.trim_start().starts_with("--seed <SEED>")).unwrap();
        let help = line.trim_start().trim_start_matches("--seed <SEED>").trim_start();
        assert!(
            help.chars().next().is_some_and(char::is_alphabetic),
            "{cmd} --seed has no help: {line}"
        );
    }
}
