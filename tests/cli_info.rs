//! `rotorcast info` through the real binary: facts of real files, and exit code 2 with the
//! file and byte offset for bad input.

mod common;

use std::process::Command;

fn rotorcast(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorcast")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(args: &[&str]) -> serde_json::Value {
    let (code, out, err) = rotorcast(args);
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).unwrap()
}

#[test]
fn info_json_reports_the_vendored_evt3_file() {
    let p = common::vendored("gen41_street_evt3.raw");
    let v = json(&["info", "--json", "--no-time-shift", p.to_str().unwrap()]);
    assert_eq!(v["format"], "EVT3");
    assert_eq!(v["geometry"]["width"], 1280);
    assert_eq!(v["geometry"]["height"], 720);
    assert_eq!(v["events"], 219_596);
    assert_eq!(v["events_on"], 115_532);
    assert_eq!(v["events_off"], 104_064);
    assert_eq!(v["t_min_us"], 11_718_656);
    assert_eq!(v["file_size_bytes"], 618_052);
    assert_eq!(v["triggers"], 0);
    // Under one second: the busiest 1 s bin holds every event.
    assert_eq!(v["peak_rate_per_s"], 219_596);
    let shifted = json(&["info", "--json", p.to_str().unwrap()]);
    assert_eq!(shifted["t_min_us"], 4_096);
}

#[test]
#[cfg_attr(not(shared_fixtures), ignore = "needs ../shared/fixtures (absent at build time; CI has it)")]
fn info_json_reports_evk4_rates_and_ignored_words() {
    let p = common::shared_fixture("events/evk4_evt3.raw");
    let v = json(&["info", "--json", p.to_str().unwrap()]);
    assert_eq!(v["events"], 1_218_618);
    assert_eq!(v["t_first_us"], 5_856);
    assert_eq!(v["t_last_us"], 10_773_853);
    assert_eq!(v["time_wraps"], 1);
    // Event-rate-control OTHERS/CONTINUED words are ignored and counted.
    assert!(v["unknown_words"].as_u64().unwrap() > 0);
    let mean = v["mean_rate_per_s"].as_f64().unwrap();
    assert!((mean - 1_218_618.0 / 10.767997).abs() < 1.0, "{mean}");
    let peak = v["peak_rate_per_s"].as_u64().unwrap();
    assert!(peak as f64 > mean && peak < 1_218_618, "{peak}");
}

#[test]
#[cfg_attr(not(shared_fixtures), ignore = "needs ../shared/fixtures (absent at build time; CI has it)")]
fn info_text_names_format_and_counts() {
    let p = common::shared_fixture("events/gen3_spinner_evt2.raw");
    let (code, out, _) = rotorcast(&["info", p.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(out.contains("EVT2") && out.contains("640x480"), "{out}");
    assert!(out.contains("539481 (367855 ON, 171626 OFF)"), "{out}");
}

#[test]
fn truncated_file_exits_2_naming_file_and_offset() {
    let bytes = std::fs::read(common::vendored("gen41_street_evt3.raw")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cut.raw");
    std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
    let (code, _, err) = rotorcast(&["info", p.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("cut.raw") && err.contains(&format!("byte offset {}", bytes.len() - 2)), "{err}");
}

#[test]
fn random_bytes_and_bad_geometry_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("noise.raw");
    let mut s = 99u64;
    let noise: Vec<u8> = (0..10_000)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            (s >> 56) as u8
        })
        .collect();
    std::fs::write(&p, noise).unwrap();
    let (code, _, err) = rotorcast(&["info", p.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("noise.raw") && err.contains("header"), "{err}");
    let v = common::vendored("gen41_street_evt3.raw");
    for bad in ["1280", "0x720", "axb", "1280x-1"] {
        let (code, _, err) = rotorcast(&["info", "--geometry", bad, v.to_str().unwrap()]);
        assert_eq!(code, 2, "{bad}: {err}");
        assert!(err.contains("--geometry"), "{err}");
    }
    // A header without geometry: the error asks for --geometry, and the flag fixes it.
    let p = dir.path().join("nogeo.raw");
    std::fs::write(&p, b"% evt 3.0\n\x00\x80\x03\x00\x05\x20").unwrap();
    let (code, _, err) = rotorcast(&["info", p.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("nogeo.raw") && err.contains("--geometry WxH"), "{err}");
    let (code, out, err) = rotorcast(&["info", "--geometry", "640x480", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("640x480") && out.contains("events          1 "), "{out}");
    let (code, _, err) = rotorcast(&["info", "/nonexistent/file.raw"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/file.raw"), "{err}");
}
