//! Whole-dataset runs: damaged sequences are listed and the others scored exactly as in a clean
//! run (exit 3; `--fail-fast` exit 2); a run killed with SIGKILL resumes to the uninterrupted
//! run's outputs; three shards merged give the single run's JSON and CSV.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const METHODS: &str = "linear,kalman,kalman-rpm";

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotorcast"))
}

fn ok(out: &Output) {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// A small synthetic dataset (1 drone, 2 s per sequence).
fn synth(root: &Path, sequences: usize) {
    ok(&bin()
        .args([
            "--quiet",
            "synth",
            "--drones",
            "1",
            "--duration",
            "2",
            "--seed",
            "3",
            "--sequences",
            &sequences.to_string(),
            "--out",
        ])
        .arg(root)
        .output()
        .unwrap());
}

fn eval(root: &Path, extra: &[&str], out: &Path) -> Output {
    bin()
        .args(["--quiet", "eval", "--split", "all", "--methods", METHODS, "--fred"])
        .arg(root)
        .arg("--json")
        .arg(out.join("e.json"))
        .arg("--csv")
        .arg(out.join("e.csv"))
        .args(extra)
        .output()
        .unwrap()
}

fn json(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

/// The JSON without what legitimately differs between runs: stage timings and the command line.
fn comparable(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("timings_s");
    v["provenance"].as_object_mut().unwrap().remove("command_line");
    v
}

fn sequence<'a>(v: &'a Value, id: &str) -> &'a Value {
    v["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["id"] == id)
        .unwrap_or_else(|| panic!("no sequence {id}"))
}

fn failure<'a>(v: &'a Value, id: &str) -> &'a Value {
    v["failed"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["id"] == id)
        .unwrap_or_else(|| panic!("sequence {id} not listed as failed: {}", v["failed"]))
}

#[test]
fn damaged_sequences_are_listed_and_the_others_scored_as_in_a_clean_run() {
    let tmp = tempfile::tempdir().unwrap();
    let clean = tmp.path().join("clean");
    synth(&clean, 5);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    ok(&eval(&clean, &[], &a));
    let reference = json(&a.join("e.json"));

    let bad = tmp.path().join("bad");
    copy_dir(&clean, &bad);
    // 0: truncated events: half the file and one byte more, rounded so that the cut falls
    // inside a 16-bit EVT3 word (the payload after the header has an odd length).
    let ev0 = bad.join("0/Event/events.raw");
    let n = std::fs::metadata(&ev0).unwrap().len();
    let header =
        std::fs::read(&ev0).unwrap().windows(6).position(|w| w == b"% end\n").unwrap() as u64 + 6;
    let cut = n / 2 + 1 + (n / 2 + 1 - header + 1) % 2;
    assert_eq!((cut - header) % 2, 1);
    std::fs::OpenOptions::new().write(true).open(&ev0).unwrap().set_len(cut).unwrap();
    // 1: random bytes in the events file. EVT3 words carry no check, so random payload decodes
    // as events; random bytes over the header are what a reader can detect.
    let ev1 = bad.join("1/Event/events.raw");
    let mut bytes = std::fs::read(&ev1).unwrap();
    let mut x = 0x9E37_79B9u32;
    for byte in bytes.iter_mut().take(48) {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *byte = x as u8;
    }
    std::fs::write(&ev1, &bytes).unwrap();
    // 2: a malformed annotation line (line 11).
    let ann2 = bad.join("2/coordinates.txt");
    let mut lines: Vec<String> =
        std::fs::read_to_string(&ann2).unwrap().lines().map(String::from).collect();
    lines[10] = "0.333333: 1, 2, zz, 4".into();
    std::fs::write(&ann2, lines.join("\n") + "\n").unwrap();
    // 3: events deleted: annotations remain, so linear and kalman still score; kalman-rpm has no RPM.
    std::fs::remove_file(bad.join("3/Event/events.raw")).unwrap();
    // 5: an empty sequence folder.
    std::fs::create_dir_all(bad.join("5")).unwrap();

    let out = eval(&bad, &[], &b);
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let v = json(&b.join("e.json"));
    // The untouched sequence is scored exactly as in the clean run, every method.
    assert_eq!(sequence(&v, "4"), sequence(&reference, "4"));
    // Events deleted: the event-free methods exactly as before, kalman-rpm unavailable.
    for m in ["linear", "kalman"] {
        assert_eq!(sequence(&v, "3")["methods"][m], sequence(&reference, "3")["methods"][m], "{m}");
    }
    assert!(sequence(&v, "3")["unavailable"]["kalman-rpm"].as_str().unwrap().contains("no RPM"));
    // Truncated events: damage at the cut, recorded; the event-free methods exactly as in the
    // clean run, the RPM method marked unavailable because of the damage.
    let s0 = sequence(&v, "0");
    for m in ["linear", "kalman"] {
        assert_eq!(s0["methods"][m], sequence(&reference, "0")["methods"][m], "{m}");
    }
    assert!(s0["methods"].get("kalman-rpm").is_none(), "{s0}");
    assert!(
        s0["unavailable"]["kalman-rpm"].as_str().unwrap().contains("event file is damaged"),
        "{s0}"
    );
    let d0 = &s0["damage"];
    let at = cut - 1;
    assert_eq!(
        (d0["at"].as_str(), d0["truncated"].as_bool()),
        (Some(format!("byte {at}").as_str()), Some(true)),
        "{d0}"
    );
    assert!(d0["file"].as_str().unwrap().ends_with("0/Event/events.raw"), "{d0}");
    assert_eq!(d0["report"]["truncated"]["offset"].as_u64(), Some(at), "{d0}");
    assert!(sequence(&v, "4")["damage"].is_null());
    // One warning line per problem, each with one prefix, also under --quiet.
    let err = String::from_utf8_lossy(&out.stderr);
    let w0: Vec<&str> = err.lines().filter(|l| l.contains("sequence 0")).collect();
    assert!(
        w0.iter().any(|l| l.contains(&format!("at byte {at} (1 stray byte; truncated file?)"))),
        "{err}"
    );
    assert!(
        w0.iter().all(|l| l.starts_with("rotorcast: warning: sequence 0: ")
            && l.matches("warning").count() == 1),
        "{err}"
    );
    let f1 = failure(&v, "1");
    assert!(
        f1["file"].as_str().unwrap().ends_with("1/Event/events.raw")
            && f1["error"].as_str().unwrap().contains("header"),
        "{f1}"
    );
    let f2 = failure(&v, "2");
    assert!(
        f2["file"].as_str().unwrap().ends_with("2/coordinates.txt") && f2["at"] == "line 11",
        "{f2}"
    );
    let f5 = failure(&v, "5");
    assert!(f5["file"].as_str().unwrap().ends_with("5/coordinates.txt"), "{f5}");
    assert_eq!(v["failed"].as_array().unwrap().len(), 3);
    // The table and the CSV list them too.
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("Failed sequences (3)") && table.contains("coordinates.txt:11:"),
        "{table}"
    );
    assert!(
        table.contains("Damaged event files (1)") && table.contains(&format!("at byte {at}")),
        "{table}"
    );
    let csv = std::fs::read_to_string(b.join("e.csv")).unwrap();
    assert!(
        csv.lines()
            .any(|l| l.starts_with("2,kalman,0.4,0,,,false,") && l.contains("coordinates.txt:11:")),
        "{csv}"
    );
    // Only sequences 0, 3 and 4 scored: their windows, as the clean run counted them.
    let w = |v: &Value, id: &str| {
        sequence(v, id)["methods"]["kalman"]["0.8"]["windows"].as_u64().unwrap()
    };
    assert_eq!(
        v["methods"]["kalman"]["0.8"]["windows"].as_u64().unwrap(),
        w(&reference, "0") + w(&reference, "3") + w(&reference, "4")
    );

    let out = eval(&bad, &["--fail-fast"], &b);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("1/Event/events.raw: bad header"));
    // --strict: the truncated file fails its sequence at the cut.
    let out = eval(&bad, &["--strict"], &b);
    assert_eq!(out.status.code(), Some(3));
    let f0 = failure(&json(&b.join("e.json")), "0").clone();
    assert!(
        f0["file"].as_str().unwrap().ends_with("0/Event/events.raw")
            && f0["at"] == format!("byte {at}"),
        "{f0}"
    );

    // Nothing scorable at all: exit 2, not a table of dashes.
    let none = tmp.path().join("none");
    std::fs::create_dir_all(none.join("7")).unwrap();
    std::fs::create_dir_all(none.join("8")).unwrap();
    std::fs::write(none.join("8/coordinates.txt"), "0.0: 1, 2, x, 4\n").unwrap();
    let out = eval(&none, &[], &b);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no sequence could be scored"));
    // ... and its JSON still lists the failures.
    let v = json(&b.join("e.json"));
    assert_eq!(
        (v["sequences"].as_array().unwrap().len(), v["failed"].as_array().unwrap().len()),
        (0, 2),
        "{v}"
    );
}

#[test]
fn split_files_that_repeat_an_id_or_list_none_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let split = tmp.path().join("ids.txt");
    for (text, want) in [
        ("3/\n4/\n3/\n", "sequence id 3 is listed more than once"),
        ("\n\n", "lists no sequence ids"),
    ] {
        std::fs::write(&split, text).unwrap();
        let out = bin()
            .args(["--quiet", "eval", "--fred"])
            .arg(tmp.path())
            .arg("--split")
            .arg(&split)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(want),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // Output paths are checked before any work; one that cannot be written is exit 1.
    let out = bin()
        .args(["--quiet", "eval", "--fred"])
        .arg(tmp.path())
        .arg("--json")
        .arg(tmp.path().join("no/such/dir/e.json"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not exist"));
}

#[test]
fn a_killed_run_resumes_to_the_uninterrupted_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("data");
    synth(&root, 8);
    let full = tmp.path().join("full");
    std::fs::create_dir_all(&full).unwrap();
    ok(&eval(&root, &["--out", full.join("res").to_str().unwrap()], &full));

    let part = tmp.path().join("part");
    std::fs::create_dir_all(&part).unwrap();
    let res = part.join("res");
    let mut child = bin()
        .args(["--quiet", "eval", "--split", "all", "--methods", METHODS, "--fred"])
        .arg(&root)
        .arg("--out")
        .arg(&res)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let records = |dir: &Path| {
        std::fs::read_dir(dir.join("sequences")).map_or(0, |d| {
            d.filter(|e| {
                e.as_ref().is_ok_and(|e| {
                    // Temporary files of an unfinished write start with a dot.
                    let name = e.file_name().to_string_lossy().to_string();
                    name.ends_with(".json") && !name.starts_with('.')
                })
            })
            .count()
        })
    };
    let t = std::time::Instant::now();
    while records(&res) < 2 && t.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done = records(&res);
    assert!((2..8).contains(&done), "killed after {done} of 8 sequences");

    // A changed input is detected: sequence 0's annotations are rewritten (same content, new
    // modification time), so it is recomputed, the others reused.
    let ann = root.join("0/coordinates.txt");
    let text = std::fs::read(&ann).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&ann, text).unwrap();
    let out = bin()
        .args(["eval", "--split", "all", "--methods", METHODS, "--resume", "--fred"])
        .arg(&root)
        .arg("--out")
        .arg(&res)
        .arg("--json")
        .arg(part.join("e.json"))
        .arg("--csv")
        .arg(part.join("e.csv"))
        .output()
        .unwrap();
    ok(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    let reused = err.lines().filter(|l| l.contains("reused (--resume")).count();
    assert_eq!(reused, done - 1, "{err}");
    assert!(err.lines().any(|l| l.contains("sequence 0:") && l.contains("scored")), "{err}");
    assert_eq!(comparable(json(&part.join("e.json"))), comparable(json(&full.join("e.json"))));
    for f in ["e.csv", "e.windows.csv"] {
        assert_eq!(
            std::fs::read_to_string(part.join(f)).unwrap(),
            std::fs::read_to_string(full.join(f)).unwrap(),
            "{f}"
        );
    }
    // A changed configuration invalidates every record.
    let cfg = tmp.path().join("cfg.json");
    std::fs::write(&cfg, "{\"noise\": {\"q_v\": 900.0}}").unwrap();
    let out = bin()
        .args(["eval", "--split", "all", "--methods", METHODS, "--resume", "--fred"])
        .arg(&root)
        .arg("--out")
        .arg(&res)
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    ok(&out);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("reused"));
}

#[test]
fn three_shards_merged_equal_the_single_run() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("data");
    synth(&root, 5);
    let single = tmp.path().join("single");
    std::fs::create_dir_all(&single).unwrap();
    ok(&eval(&root, &[], &single));
    let mut dirs: Vec<PathBuf> = Vec::new();
    let mut covered = Vec::new();
    for i in 0..3 {
        let d = tmp.path().join(format!("shard{i}"));
        let out = bin()
            .args([
                "--quiet",
                "eval",
                "--split",
                "all",
                "--methods",
                METHODS,
                "--shard",
                &format!("{i}/3"),
                "--fred",
            ])
            .arg(&root)
            .arg("--out")
            .arg(&d)
            .output()
            .unwrap();
        ok(&out);
        let m = json(&d.join("run.json"));
        covered.extend(
            m["shard_ids"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()),
        );
        dirs.push(d);
    }
    covered.sort();
    assert_eq!(covered, ["0", "1", "2", "3", "4"], "the shards partition the split");
    let merged = tmp.path().join("merged");
    std::fs::create_dir_all(&merged).unwrap();
    // Folders in another order than the shards': merge orders by the split.
    let out = bin()
        .args(["--quiet", "merge"])
        .args([&dirs[2], &dirs[0], &dirs[1]])
        .arg("--json")
        .arg(merged.join("e.json"))
        .arg("--csv")
        .arg(merged.join("e.csv"))
        .output()
        .unwrap();
    ok(&out);
    let (m, s) = (json(&merged.join("e.json")), json(&single.join("e.json")));
    assert!(m["methods"]["kalman-rpm"]["vs_kalman"]["0.8"]["ade"]["window_mean"]["lo"].is_f64());
    assert_eq!(comparable(m), comparable(s));
    for f in ["e.csv", "e.windows.csv"] {
        assert_eq!(
            std::fs::read_to_string(merged.join(f)).unwrap(),
            std::fs::read_to_string(single.join(f)).unwrap(),
            "{f}"
        );
    }
    // A missing shard is named.
    let out = bin().args(["--quiet", "merge"]).args([&dirs[0], &dirs[1]]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no shard folder covers sequence"));
}

/// A shard whose sequences all fail is finished, not broken: it writes its JSON with the
/// failures and exits 3, the sbatch script counts it as done, and `merge` combines it.
#[test]
fn a_shard_whose_sequences_all_fail_is_finished_and_merges() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("data");
    synth(&root, 2);
    // Sequence 1's line 5 no longer parses (same length, so the shards' balance is unchanged).
    let ann = root.join("1/coordinates.txt");
    let text = std::fs::read_to_string(&ann).unwrap();
    let mut lines: Vec<String> = text.split("\r\n").map(String::from).collect();
    lines[4] = lines[4].replacen(", ", ",z", 1);
    std::fs::write(&ann, lines.join("\r\n")).unwrap();
    let res = tmp.path().join("res");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/fred-eval.sbatch");
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_rotorcast")).parent().unwrap().to_path_buf();
    let path = format!("{}:{}", bin_dir.display(), std::env::var("PATH").unwrap_or_default());
    let mut shard_of_1 = None;
    for i in 0..2 {
        let out = Command::new("bash")
            .arg(&script)
            .arg(&root)
            .arg("all")
            .arg(&res)
            .arg("--quiet")
            .arg("--json")
            .arg(tmp.path().join(format!("s{i}.json")))
            .env("PATH", &path)
            .env("SLURM_ARRAY_TASK_COUNT", "2")
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "shard {i}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let m = json(&res.join(format!("shard-{i}/run.json")));
        if m["shard_ids"] == serde_json::json!(["1"]) {
            shard_of_1 = Some(i);
        }
    }
    let i = shard_of_1.expect("one shard holds sequence 1 alone");
    // The failed shard's JSON lists the failure (no scores), and the run exits 3 directly.
    let v = json(&tmp.path().join(format!("s{i}.json")));
    assert_eq!(v["sequences"], serde_json::json!([]));
    let f = failure(&v, "1");
    assert!(
        f["file"].as_str().unwrap().ends_with("1/coordinates.txt") && f["at"] == "line 5",
        "{f}"
    );
    assert!(v["methods"]["kalman"]["0.4"]["ade"].is_null(), "{v}");
    let out = bin()
        .args(["--quiet", "eval", "--split", "all", "--methods", "all", "--fred"])
        .arg(&root)
        .args(["--shard", &format!("{i}/2"), "--resume", "--out"])
        .arg(res.join(format!("shard-{i}")))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("Failed sequences (1), not scored:"));
    // merge combines it with the other shard: sequence 0 scored, sequence 1 listed.
    let merged = tmp.path().join("merged.json");
    let out = bin()
        .args(["--quiet", "merge"])
        .arg(res.join("shard-0"))
        .arg(res.join("shard-1"))
        .arg("--json")
        .arg(&merged)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let v = json(&merged);
    assert!(sequence(&v, "0")["methods"]["kalman"]["0.4"]["windows"].as_u64().unwrap() > 0);
    assert_eq!(failure(&v, "1")["at"], "line 5");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).unwrap();
        }
    }
}

#[test]
fn a_closed_stdout_ends_quietly_and_a_header_only_rpm_csv_leaves_rpm_methods_unavailable() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("data");
    synth(&root, 2);
    std::fs::write(root.join("1/rpm.csv"), "time_s,track_id,rpm,samples\n").unwrap();
    // The reader goes away before eval prints its table (`rotorcast eval … | head -0`).
    let mut child = bin()
        .args(["--quiet", "eval", "--split", "all", "--methods", METHODS, "--fred"])
        .arg(&root)
        .arg("--json")
        .arg(tmp.path().join("e.json"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    // --quiet leaves only the warning about the data: the header-only file.
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        err.lines().collect::<Vec<_>>(),
        ["rotorcast: warning: sequence 1: ".to_string()
            + &root.join("1/rpm.csv").display().to_string()
            + " has no RPM rows (header only): RPM methods unavailable there"],
        "{err}"
    );
    let v = json(&tmp.path().join("e.json"));
    assert!(sequence(&v, "1")["unavailable"]["kalman-rpm"].is_string(), "{}", sequence(&v, "1"));
    assert!(sequence(&v, "0")["methods"]["kalman-rpm"]["0.4"]["windows"].as_u64().unwrap() > 0);
    // Without --quiet the header-only file is named in the same warning, beside the progress.
    let out = bin()
        .args(["eval", "--split", "all", "--methods", METHODS, "--fred"])
        .arg(&root)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("1/rpm.csv has no RPM rows (header only)") && err.contains("[2/2] sequence 1"),
        "{err}"
    );
}

/// `tune` once estimated RPM without the checks `eval` runs on what it read, so a
/// damaged event file was used silently. Both now print the same `warning:` lines.
#[test]
fn tune_warns_about_damaged_events_as_eval_does() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("d");
    synth(&root, 1);
    // 256 KiB of random bytes in the middle of the events: time jumps, undefined words.
    let ev = root.join("0/Event/events.raw");
    let mut bytes = std::fs::read(&ev).unwrap();
    let mid = bytes.len() / 2;
    let mut x = 0x2545_F491u32;
    for byte in &mut bytes[mid..mid + (256 << 10)] {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *byte = x as u8;
    }
    std::fs::write(&ev, &bytes).unwrap();
    let ids = tmp.path().join("ids.txt");
    std::fs::write(&ids, "0/\n").unwrap();
    let warnings = |out: &Output| -> Vec<String> {
        String::from_utf8_lossy(&out.stderr)
            .lines()
            .filter(|l| l.contains("warning:") && l.contains("sequence 0"))
            .map(|l| l[l.find("sequence 0").unwrap()..].to_string())
            .collect()
    };
    let tune = bin()
        .args(["tune", "--rounds", "1", "--synthetic", "--fred"])
        .arg(&root)
        .arg("--split")
        .arg(&ids)
        .arg("--out")
        .arg(tmp.path().join("cfg.json"))
        .output()
        .unwrap();
    ok(&tune);
    let eval = bin()
        .args(["eval", "--methods", "kalman-rpm", "--sequence"])
        .arg(root.join("0"))
        .output()
        .unwrap();
    ok(&eval);
    let (wt, we) = (warnings(&tune), warnings(&eval));
    assert!(
        wt.iter().any(|w| w.contains("events.raw") && w.contains("byte ")),
        "tune printed no damage warning: {wt:?}"
    );
    assert_eq!(wt, we, "tune and eval warn differently");
}
