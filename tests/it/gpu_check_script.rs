//! `scripts/gpu-check.sh`, the prepared check for a machine with a data-centre GPU, run here as
//! it is run there, in its quick mode, against the adapter this machine has (lavapipe in CI):
//! it must pass, name the adapter, print the bench's `gpu total` rows and find the GPU's `rpm`
//! CSVs byte-identical to the CPU's. Its step 3 gets a folder holding a stand-in `it` test
//! binary with one fake `gpu_*` module, so that it does not run the real GPU tests again. A
//! second test (no GPU needed) checks that failures (no adapter, a failing or an ignored GPU
//! test module, a GPU CSV unlike the CPU's) are counted, exit 1, without stopping the later
//! steps, and that bad arguments exit 2.

use rotorcast::gpu::{describe, GpuDevice, Need};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

/// The adapter `--backend gpu` takes, described as the binary names it. The test that needs
/// it is ignored where `build.rs` expects no adapter, and fails without one, as in
/// `gpu_common`.
fn adapter() -> String {
    let dev = GpuDevice::open(Need::Any).expect("an adapter was found but failed to open");
    describe(&dev.unwrap_or_else(|| panic!("{}", crate::gpu_common::NO_ADAPTER)).info)
}

/// A folder holding a stand-in test binary `it-0000`: it lists `modules` (name → shell body
/// run for the filter `name::`) beside a `gpu_check_script` module and a non-GPU one, which
/// step 3 must not run. Beside it a `.d` file and an `it-*` file that is not executable, both
/// of which step 3 must pass over.
fn test_dir(modules: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut list = String::new();
    let mut cases = String::new();
    for (name, body) in modules {
        list.push_str(&format!("{name}::a_test: test\n"));
        cases.push_str(&format!("  {name}::) {body} ;;\n"));
    }
    let script = format!(
        "#!/bin/sh\nif [ \"$1\" = --list ]; then\n  printf '%s' '{list}gpu_check_script::a_test: test\ndetect::a_test: test\n'\n  exit 0\nfi\ncase $1 in\n{cases}  *) echo \"stand-in test binary: unexpected arguments: $*\"; exit 9 ;;\nesac\n"
    );
    let p = dir.path().join("it-0000");
    std::fs::write(&p, script).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::write(dir.path().join("it-0000.d"), "a dependency file, not a test\n").unwrap();
    let p = dir.path().join("it-1111");
    std::fs::write(&p, "#!/bin/sh\nexit 1\n").unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
    dir
}

/// A module's `test result` line.
fn result(outcome: &str, passed: u32, failed: u32, ignored: u32) -> String {
    format!("echo 'test result: {outcome}. {passed} passed; {failed} failed; {ignored} ignored; 0 measured; 3 filtered out; finished in 0.00s'")
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/gpu-check.sh")
}

/// `bash scripts/gpu-check.sh --quick --bin <rotorcast> --tests TESTS --out OUT`, from the
/// repository root.
fn gpu_check(tests: &Path, out: &Path) -> Output {
    let mut c = Command::new("bash");
    c.arg(script())
        .args(["--quick", "--bin", env!("CARGO_BIN_EXE_rotorcast"), "--tests"])
        .arg(tests)
        .arg("--out")
        .arg(out)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    c.output().expect("run bash scripts/gpu-check.sh")
}

fn log_of(out: &Path) -> String {
    std::fs::read_to_string(out.join("gpu-check.log")).expect("gpu-check.log written")
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn quick_gpu_check_passes_names_the_adapter_and_finds_gpu_csvs_equal_to_cpu_csv() {
    let adapter = adapter();
    let ok = format!(
        "[ \"$CI\" = 1 ] || exit 8; echo fake gpu test: ok; {}; exit 0",
        result("ok", 1, 0, 0)
    );
    let tests = test_dir(&[("gpu_fake", &ok)]);
    let out = tempfile::tempdir().unwrap();
    let t0 = Instant::now();
    let o = gpu_check(tests.path(), out.path());
    let took = t0.elapsed().as_secs_f64();
    let log = log_of(out.path());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "gpu-check.sh exited {:?}:\n{log}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    // The log is the whole output (tee), complete when the script returns.
    assert_eq!(stdout, log, "the log differs from the output");
    for n in 1..=5 {
        assert!(
            log.contains(&format!("==== gpu-check step {n}: ")),
            "no header of step {n}:\n{log}"
        );
    }
    assert!(
        log.contains(&format!("bench: gpu rows on adapter: {adapter}")),
        "no adapter line for {adapter}:\n{log}"
    );
    assert!(
        log.contains(&format!("adapter:   {adapter}")),
        "the summary does not name {adapter}:\n{log}"
    );
    assert!(
        log.lines().any(|l| l.starts_with("paper stages") && l.contains("paper, gpu total")),
        "no bench row `gpu total`:\n{log}"
    );
    assert!(
        log.contains("--- gpu_fake: PASS") && log.contains("fake gpu test: ok"),
        "step 3 did not run the fake test module:\n{log}"
    );
    assert!(
        !log.contains("it-1111") && !log.contains("it-0000.d"),
        "step 3 ran a file that is no test binary:\n{log}"
    );
    assert!(
        !log.contains("--- gpu_check_script")
            && !log.contains("--- detect")
            && !log.contains("unexpected arguments"),
        "step 3 ran a module that is no GPU test:\n{log}"
    );
    assert!(log.contains("tests:     1 passed, 0 failed"), "{log}");
    assert!(
        log.contains("the GPU rows equal the CPU rows: all "),
        "no CSV comparison line:\n{log}"
    );
    assert!(log.contains("result:    PASS") && !log.contains("FAIL:"), "{log}");
    // The rpm table: one CPU row, one GPU row per batch size with the jobs' events taken on the
    // device and one more at the middle size taken on the host, each with the file's event
    // count and a rate.
    let rows: Vec<&str> =
        log.lines().filter(|l| l.starts_with("  cpu ") || l.starts_with("  gpu ")).collect();
    let gpu_rows = rows.iter().filter(|l| l.starts_with("  gpu ")).count();
    assert_eq!(rows.iter().filter(|l| l.starts_with("  cpu ")).count(), 1, "{rows:?}");
    let takes: Vec<(&str, &str)> = rows
        .iter()
        .filter(|l| l.starts_with("  gpu "))
        .map(|l| {
            let cols: Vec<&str> = l.split_whitespace().collect();
            (cols[1], cols[2])
        })
        .collect();
    assert_eq!(
        takes,
        [("262144", "device"), ("1048576", "device"), ("4194304", "device"), ("1048576", "host")],
        "rpm table rows {rows:?}"
    );
    for r in &rows {
        let cols: Vec<&str> = r.split_whitespace().collect();
        assert_eq!(cols.len(), 6, "{r}");
        assert!(
            cols[3].parse::<f64>().unwrap() > 0.0 && cols[4].parse::<u64>().unwrap() > 1_000_000,
            "{r}"
        );
        assert!(cols[5].parse::<f64>().unwrap() > 0.0, "{r}");
    }
    // What OUT holds: few, small files (a device machine returns at most 8), the bench JSON
    // and the CSVs among them; the synthetic sequence stayed in the work folder.
    let mut files: Vec<String> = std::fs::read_dir(out.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert!(files.len() <= 8 && files.iter().all(|f| !out.path().join(f).is_dir()), "{files:?}");
    assert_eq!(files.iter().filter(|f| f.starts_with("rpm-gpu-")).count(), gpu_rows, "{files:?}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("bench-gpu.json")).unwrap())
            .unwrap();
    assert!(
        json.as_array().is_some_and(|a| a
            .iter()
            .any(|f| f["variant"].as_str().is_some_and(|v| v.contains("gpu total")))),
        "{json}"
    );
    eprintln!("gpu-check.sh --quick ran in {took:.1} s");
}

#[test]
fn gpu_check_counts_failures_runs_every_step_and_exits_1() {
    // No adapter matches this name, so the benches fail; `--bin` is a wrapper that runs the GPU
    // `rpm` rows on the CPU and adds a row to their CSV, which step 5 must call a mismatch.
    let fails = format!("echo failing on purpose; {}; exit 101", result("FAILED", 0, 1, 0));
    let passes = format!("{}; exit 0", result("ok", 1, 0, 0));
    let ignores = format!("{}; exit 0", result("ok", 0, 0, 2));
    let tests =
        test_dir(&[("gpu_fails", &fails), ("gpu_passes", &passes), ("gpu_ignores", &ignores)]);
    let wrapper = tests.path().join("rotorcast-wrapper");
    std::fs::write(
        &wrapper,
        format!(
            r#"#!/bin/bash
args=(); gpu=0; rpm=0; out=
while [ $# -gt 0 ]; do
  case $1 in
    --backend) [ "$2" = gpu ] && gpu=1; args+=("$1" "$2"); shift 2 ;;
    --out) out=$2; args+=("$1" "$2"); shift 2 ;;
    rpm) rpm=1; args+=("$1"); shift ;;
    *) args+=("$1"); shift ;;
  esac
done
if [ $gpu = 1 ] && [ $rpm = 1 ]; then
  for i in "${{!args[@]}}"; do [ "${{args[$i]}}" = gpu ] && args[$i]=cpu; done
  "{real}" "${{args[@]}}" || exit $?
  echo "9.999,99,1234.5,7" >>"$out"
  exit 0
fi
exec "{real}" "${{args[@]}}"
"#,
            real = env!("CARGO_BIN_EXE_rotorcast")
        ),
    )
    .unwrap();
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    let out = tempfile::tempdir().unwrap();
    let o = Command::new("bash")
        .arg(script())
        .args(["--quick", "--bin"])
        .arg(&wrapper)
        .arg("--tests")
        .arg(tests.path())
        .arg("--out")
        .arg(out.path())
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .output()
        .unwrap();
    let log = log_of(out.path());
    assert_eq!(o.status.code(), Some(1), "{log}");
    assert!(
        log.contains("no GPU adapter found") && log.contains("FAIL: step 2: "),
        "step 2 shows the binary's error:\n{log}"
    );
    assert!(
        log.contains("--- gpu_fails: FAIL, exit 101") && log.contains("--- gpu_passes: PASS"),
        "{log}"
    );
    assert!(
        log.contains("--- gpu_ignores: FAIL, 2 ignored")
            && log.contains("FAIL: step 3: gpu_ignores: 2 tests ignored"),
        "an ignored GPU test passed step 3:\n{log}"
    );
    assert!(log.contains("tests:     1 passed, 2 failed (gpu_fails gpu_ignores)"), "{log}");
    assert!(log.contains("FAIL: step 4: bench exited 1"), "{log}");
    assert!(
        log.contains("DIFFERS from rpm-cpu.csv") && log.contains("MISMATCH: "),
        "step 5 let a differing CSV pass:\n{log}"
    );
    assert!(log.contains("result:    FAIL"), "{log}");

    let o = Command::new("bash").arg(script()).arg("--no-such-option").output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("Usage: scripts/gpu-check.sh"));
}
