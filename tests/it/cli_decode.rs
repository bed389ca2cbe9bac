//! `rotorcast decode` through the real binary.

use crate::common;

use std::process::Command;

fn rotorcast(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorcast")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn decode_prints_header_and_events_with_limit() {
    let p = common::shared_fixture("events/evk4_evt3.raw");
    let (code, out, err) = rotorcast(&["decode", "--limit", "3", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "t,x,y,p");
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[1], "5856,484,315,1", "first event after OpenEB's shift");
    let (_, out, _) =
        rotorcast(&["decode", "--limit", "1", "--no-time-shift", p.to_str().unwrap()]);
    assert_eq!(out.lines().nth(1), Some("11200224,484,315,1"));
}

#[test]
fn decode_csv_file_holds_every_event_and_the_sums() {
    let p = common::vendored("gen41_street_evt3.raw");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ev.csv");
    let (code, stdout, err) =
        rotorcast(&["decode", "--csv", out.to_str().unwrap(), p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.is_empty());
    let text = std::fs::read_to_string(&out).unwrap();
    let mut n = 0u64;
    let mut on = 0u64;
    for line in text.lines().skip(1) {
        let f: Vec<i64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(f.len(), 4);
        n += 1;
        on += f[3] as u64;
    }
    assert_eq!((n, on), (219_596, 115_532));
}

#[test]
fn decode_of_a_truncated_dat_warns_with_the_offset_and_strict_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cut.dat");
    let mut b = b"% Version 2\n% Width 640\n% Height 480\n\x0c\x08".to_vec();
    let records = b.len();
    b.extend_from_slice(&[1, 0, 0, 0, 5, 0, 0, 0, 2, 0, 0]); // one record and 3 stray bytes
    std::fs::write(&p, &b).unwrap();
    let (code, out, err) = rotorcast(&["decode", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(out, "t,x,y,p\n1,5,0,0\n");
    let w: Vec<&str> = err.lines().filter(|l| l.contains("warning:")).collect();
    assert_eq!(w.len(), 1, "{err}");
    assert!(
        w[0].starts_with("rotorcast: warning: ")
            && w[0].contains("cut.dat")
            && w[0].contains(&format!("an 8-byte record at byte {} (3 stray bytes", records + 8)),
        "{err}"
    );
    // --quiet hides progress, not what is wrong with the data.
    let (_, _, quiet) = rotorcast(&["--quiet", "decode", p.to_str().unwrap()]);
    assert_eq!(quiet, err);
    let (code, out, err) = rotorcast(&["decode", "--strict", p.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("cut.dat") && err.contains(&format!("byte offset {}", records + 8)),
        "{err}"
    );
    // The event before the damage was still printed.
    assert!(out.contains("1,5,0,0"), "{out}");
}
