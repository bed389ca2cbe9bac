//! The real binary: `rotorcast rpm --backend gpu` (jobs' events taken on the host and on the
//! device) and `--backend cpu` write byte-identical CSV for each estimator, with and without
//! `--per-rotor`, on a synthetic multi-drone sequence and on a real recording;
//! every run names its path on stderr; `--backend gpu` without a usable adapter exits 1.

use crate::gpu_common;

use std::path::Path;
use std::process::{Command, Output};

fn rotorcast(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rotorcast"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run rotorcast")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// One 0.5 s sequence with four drones, written by `synth`.
fn sequence(dir: &Path) -> String {
    let out = dir.join("ds");
    let o = rotorcast(
        &[
            "--quiet",
            "synth",
            "--out",
            out.to_str().unwrap(),
            "--sequences",
            "1",
            "--duration",
            "0.5",
            "--drones",
            "4",
            "--seed",
            "5",
        ],
        &[],
    );
    assert!(o.status.success(), "synth: {}", stderr(&o));
    out.join("0").to_string_lossy().into_owned()
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn gpu_and_cpu_write_identical_csv_for_every_method() {
    gpu_common::gpu();
    let dir = tempfile::tempdir().unwrap();
    let seq = sequence(dir.path());
    for method in ["paper", "refined"] {
        for per_rotor in [false, true] {
            let mut csv = Vec::new();
            for (backend, take) in [("cpu", "auto"), ("gpu", "host"), ("gpu", "device")] {
                let path = dir.path().join(format!("{method}-{per_rotor}-{backend}-{take}.csv"));
                let mut args = vec![
                    "--backend",
                    backend,
                    "--gpu-take",
                    take,
                    "rpm",
                    "--sequence",
                    &seq,
                    "--rpm-method",
                    method,
                    "--out",
                    path.to_str().unwrap(),
                ];
                if per_rotor {
                    args.push("--per-rotor");
                }
                let o = rotorcast(&args, &[]);
                let err = stderr(&o);
                assert!(o.status.success(), "{backend} {method}: {err}");
                let said = if backend == "gpu" {
                    "rpm: GPU stages, adapter: "
                } else {
                    "rpm: CPU stages, "
                };
                assert!(err.contains(said), "{backend} must say which path ran: {err}");
                // Who took each job's events: all on the host on the CPU path and with `host`,
                // none there with `device` (synthetic times never step back).
                let jobs = err.lines().find(|l| l.starts_with("rpm: jobs: ")).unwrap_or("");
                let counts: Vec<u64> = jobs
                    .split(|c: char| !c.is_ascii_digit())
                    .filter_map(|w| w.parse().ok())
                    .take(2)
                    .collect();
                let [ranged, host] = counts[..] else { panic!("no job layout line: {err}") };
                assert!(ranged + host > 40, "{jobs}");
                match (backend, take) {
                    ("gpu", "device") => assert_eq!(host, 0, "{jobs}"),
                    _ => assert_eq!(ranged, 0, "{jobs}"),
                }
                csv.push(std::fs::read(&path).unwrap());
            }
            let rows = csv[0].iter().filter(|&&b| b == b'\n').count();
            assert!(rows > 40, "{method}: {rows} lines");
            for (gpu, take) in [(&csv[1], "host"), (&csv[2], "device")] {
                assert!(
                    csv[0] == *gpu,
                    "{method}, per_rotor {per_rotor}, take {take}: GPU CSV differs from CPU CSV"
                );
            }
        }
    }
}

#[test]
fn backend_gpu_without_a_matching_adapter_exits_1_and_says_what_it_looked_for() {
    let dir = tempfile::tempdir().unwrap();
    let seq = sequence(dir.path());
    let o = rotorcast(
        &["--backend", "gpu", "rpm", "--sequence", &seq],
        &[("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("no GPU adapter found")
            && err.contains("WGPU_ADAPTER_NAME=no-such-adapter-anywhere"),
        "{err}"
    );
}

#[test]
fn backend_cpu_and_auto_name_the_path_they_ran() {
    let dir = tempfile::tempdir().unwrap();
    let seq = sequence(dir.path());
    let o = rotorcast(&["--backend", "cpu", "rpm", "--sequence", &seq, "--out", "-"], &[]);
    assert!(o.status.success());
    assert!(stderr(&o).contains("rpm: CPU stages, "), "{}", stderr(&o));
    // `auto` never takes a software adapter: on a machine whose only adapter is lavapipe (CI)
    // it runs on the CPU and says why; with a hardware GPU it names the adapter.
    let o = rotorcast(&["--backend", "auto", "rpm", "--sequence", &seq, "--out", "-"], &[]);
    assert!(o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("rpm: CPU stages, ") && err.contains("(no hardware GPU adapter)")
            || err.contains("rpm: GPU stages, adapter: "),
        "{err}"
    );
    if let Some(g) = gpu_common::found() {
        if g.info().device_type == wgpu::DeviceType::Cpu {
            assert!(
                err.contains("(no hardware GPU adapter)"),
                "auto must not take {}: {err}",
                g.adapter()
            );
        }
    }
}

use crate::common;

/// A real recording (the EVK4 EVT 3.0 fixture, its first 1.3 s) with a whole-sensor box and a
/// centred box at every frame (40 frames; whole-sensor jobs are slow on lavapipe): the GPU writes the CPU's CSV byte for byte for both
/// methods, with and without rotors.
#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
#[cfg_attr(
    all(shared_fixtures, not(gpu_adapter)),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn gpu_and_cpu_agree_on_a_real_recording_with_a_whole_sensor_box() {
    let events = common::shared_fixture("events/evk4_evt3.raw");
    gpu_common::gpu();
    let dir = tempfile::tempdir().unwrap();
    let boxes = dir.path().join("coordinates.txt");
    let lines: String = (0..40)
        .map(|k| {
            let t = k as f64 * 0.033333;
            format!("{t:.6}: 0, 0, 1280, 720, 1, full\n{t:.6}: 320, 180, 960, 540, 2, centre\n")
        })
        .collect();
    std::fs::write(&boxes, lines).unwrap();
    for method in ["paper", "refined"] {
        for per_rotor in [false, true] {
            let mut csv = Vec::new();
            // The device take on the real stream's times once per method (whole-sensor jobs
            // are slow on lavapipe).
            let takes: &[(&str, &str)] = if per_rotor {
                &[("cpu", "auto"), ("gpu", "host")]
            } else {
                &[("cpu", "auto"), ("gpu", "host"), ("gpu", "device")]
            };
            for &(backend, take) in takes {
                let out = dir.path().join(format!("{method}-{per_rotor}-{backend}-{take}.csv"));
                let mut args = vec![
                    "--quiet",
                    "--backend",
                    backend,
                    "--gpu-take",
                    take,
                    "rpm",
                    "--events",
                    events.to_str().unwrap(),
                    "--boxes",
                    boxes.to_str().unwrap(),
                    "--rpm-method",
                    method,
                    "--out",
                    out.to_str().unwrap(),
                ];
                if per_rotor {
                    args.push("--per-rotor");
                }
                let o = rotorcast(&args, &[]);
                assert!(o.status.success(), "{backend} {method}: {}", stderr(&o));
                csv.push(std::fs::read_to_string(&out).unwrap());
            }
            let with_rpm = csv[0]
                .lines()
                .skip(1)
                .filter(|l| l.split(',').nth(2).is_some_and(|v| !v.is_empty()))
                .count();
            assert_eq!(csv[0].lines().count(), 81, "{method}: a header and 80 rows");
            // About half the jobs of the first 1.3 s have an estimate (40 of 80 when written).
            assert!(with_rpm >= 30, "{method}: {with_rpm} rows with an RPM");
            for (gpu, &(_, take)) in csv.iter().zip(takes).skip(1) {
                assert!(
                    csv[0] == *gpu,
                    "{method}, per_rotor {per_rotor}, take {take}: GPU CSV differs from CPU CSV on the real recording"
                );
            }
        }
    }
}
