//! `rotorcast info` through the real binary: facts of real files, and exit code 2 with the
//! file and byte offset for bad input.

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
    // Under one second there is no whole 1 s bin: the peak rate is the mean rate (8.8 ms of
    // 219 596 events is ~25 M events/s, not 219 596 events/s).
    let mean = v["mean_rate_per_s"].as_f64().unwrap();
    assert_eq!(v["peak_rate_per_s"].as_u64(), Some(mean.round() as u64));
    assert!(mean > 2e7, "{mean}");
    let (_, text, _) = rotorcast(&["info", "--no-time-shift", p.to_str().unwrap()]);
    assert!(
        text.contains(&format!(
            "peak rate       {} events/s (recording shorter than 1 s: its mean rate)",
            mean.round() as u64
        )),
        "{text}"
    );
    assert!(text.contains("time shift      off (--no-time-shift)"), "{text}");
    assert_eq!((v["time_shift"].as_bool(), v["time_shift_us"].as_i64()), (Some(false), Some(0)));
    let shifted = json(&["info", "--json", p.to_str().unwrap()]);
    assert_eq!(shifted["t_min_us"], 4_096);
}

/// `info` says how much was subtracted: OpenEB's EVT 3.0 shift is (first TIME_HIGH − 1)·4096
/// µs; DAT and HDF5 times are kept (JSON `time_shift` false, as the text says) unless an
/// offset is given.
#[test]
fn info_shows_the_time_shift_it_applied() {
    let p = common::vendored("gen41_street_evt3.raw");
    let bytes = std::fs::read(&p).unwrap();
    let header = rotorcast::formats::header::read_header(&mut &bytes[..], &p).unwrap().len as usize;
    let first_high = bytes[header..]
        .chunks_exact(2)
        .map(|w| u16::from_le_bytes([w[0], w[1]]))
        .find(|w| w >> 12 == 0x8)
        .unwrap()
        & 0xFFF;
    let expect = (first_high as i64 - 1) * 4096;
    assert_eq!(expect, 11_714_560);
    let v = json(&["info", "--json", p.to_str().unwrap()]);
    assert_eq!(
        (v["time_shift"].as_bool(), v["time_shift_us"].as_i64()),
        (Some(true), Some(expect)),
        "{v}"
    );
    let (_, text, _) = rotorcast(&["info", p.to_str().unwrap()]);
    assert!(
        text.contains(&format!("time shift      OpenEB default: {expect} µs subtracted")),
        "{text}"
    );

    let h5 = common::vendored("hdf5/a_small_50k/events.hdf5");
    let v = json(&["info", "--json", h5.to_str().unwrap()]);
    assert_eq!(
        (v["time_shift"].as_bool(), v["time_shift_us"].as_i64()),
        (Some(false), Some(0)),
        "{v}"
    );
    let (_, text, _) = rotorcast(&["info", h5.to_str().unwrap()]);
    assert!(text.contains("time shift      none (HDF5 times are used as stored"), "{text}");

    use rotorcast::events::{Event, EventBatch, Geometry};
    let events: EventBatch = (0..100i64).map(|i| Event { t: 5000 + i, x: 1, y: 2, p: 1 }).collect();
    let dir = tempfile::tempdir().unwrap();
    let dat = dir.path().join("e.dat");
    std::fs::write(
        &dat,
        rotorcast::formats::encode_to_vec(
            rotorcast::formats::Format::Dat,
            Geometry::GEN3,
            &events,
            &[],
        )
        .unwrap(),
    )
    .unwrap();
    let v = json(&["info", "--json", dat.to_str().unwrap()]);
    assert_eq!(
        (v["time_shift"].as_bool(), v["time_shift_us"].as_i64(), v["t_first_us"].as_i64()),
        (Some(false), Some(0), Some(5000)),
        "{v}"
    );
    let (_, text, _) = rotorcast(&["info", dat.to_str().unwrap()]);
    assert!(text.contains("time shift      none (DAT times are used as recorded)"), "{text}");
    let v = json(&["info", "--json", "--event-time-offset-us", "1000", dat.to_str().unwrap()]);
    assert_eq!(
        (v["time_shift"].as_bool(), v["time_shift_us"].as_i64(), v["t_first_us"].as_i64()),
        (Some(true), Some(1000), Some(4000)),
        "{v}"
    );
    let (_, text, _) =
        rotorcast(&["info", "--event-time-offset-us", "1000", dat.to_str().unwrap()]);
    assert!(text.contains("time shift      fixed: 1000 µs subtracted"), "{text}");
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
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
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn info_text_names_format_and_counts() {
    let p = common::shared_fixture("events/gen3_spinner_evt2.raw");
    let (code, out, _) = rotorcast(&["info", p.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(out.contains("EVT2") && out.contains("640x480"), "{out}");
    assert!(out.contains("539481 (367855 ON, 171626 OFF)"), "{out}");
}

/// A file cut inside its last word or record: every event before the cut is counted, and the
/// cut is damage at the offset of the incomplete word (text and JSON, exit 0 with a warning),
/// an error naming that offset with `--strict` (exit 2). The same for each word size.
#[test]
fn a_file_cut_inside_a_word_or_record_is_damage_at_its_offset() {
    use rotorcast::events::{Event, EventBatch, Geometry};
    use rotorcast::formats::{encode_to_vec, Format};
    let events: EventBatch = (0..5000i64)
        .map(|i| Event {
            t: 1000 + 7 * i,
            x: (i % 600) as u16,
            y: (i % 400) as u16,
            p: (i % 2) as u8,
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    for (format, name, word) in [
        (Format::Evt3, "cut3.raw", 2u64),
        (Format::Evt2, "cut2.raw", 4),
        (Format::Evt21, "cut21.raw", 8),
        (Format::Dat, "cut.dat", 8),
    ] {
        let bytes = encode_to_vec(format, Geometry::GEN3, &events, &[]).unwrap();
        let whole = dir.path().join(format!("whole-{name}"));
        std::fs::write(&whole, &bytes).unwrap();
        let full = json(&["info", "--json", whole.to_str().unwrap()]);
        assert_eq!(
            (full["events"].as_u64(), full["damaged"].as_bool()),
            (Some(5000), Some(false)),
            "{name}: {full}"
        );
        assert!(full["damage"]["truncated"].is_null(), "{name}: {full}");
        // Drop the last byte: the last word (record) is cut, it starts `word` bytes before the end.
        let p = dir.path().join(name);
        std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
        let at = bytes.len() as u64 - word;
        let (code, out, err) = rotorcast(&["info", p.to_str().unwrap()]);
        assert_eq!(code, 0, "{name}: {err}");
        let unit = match format {
            Format::Dat => "an 8-byte record".to_string(),
            Format::Evt21 => "an 8-byte word".to_string(),
            _ => format!("a {word}-byte word"),
        };
        let stray = if word == 2 {
            "1 stray byte;".to_string()
        } else {
            format!("{} stray bytes;", word - 1)
        };
        let said = format!("file ends inside {unit} at byte {at} ({stray} truncated file?)");
        assert!(
            out.lines().any(|l| l.starts_with("damage          ") && l.contains(&said)),
            "{name}: {out}"
        );
        assert_eq!(
            err.lines()
                .filter(|l| l.starts_with("rotorcast: warning: ") && l.contains(&said))
                .count(),
            1,
            "{name}: {err}"
        );
        let v = json(&["info", "--json", p.to_str().unwrap()]);
        assert_eq!(v["damaged"], true, "{name}: {v}");
        assert_eq!(v["damage"]["truncated"]["offset"].as_u64(), Some(at), "{name}: {v}");
        assert_eq!(v["damage"]["truncated"]["stray_bytes"].as_u64(), Some(word - 1), "{name}: {v}");
        let n = v["events"].as_u64().unwrap();
        assert!(
            (4985..5000).contains(&n),
            "{name}: the events before the cut are all counted: {n}"
        );
        let (code, _, err) = rotorcast(&["info", "--strict", p.to_str().unwrap()]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(
            err.contains(&format!(
                "{name}: corrupt data at byte offset {at}: data looks damaged (--strict): {said}"
            )),
            "{name}: {err}"
        );
    }
}

/// An HDF5 file cut inside an event chunk: the events of the chunks before it are read, and
/// the cut is damage at that chunk's address (exit 0 with a warning; `--strict` exit 2).
#[test]
fn an_hdf5_file_cut_inside_a_chunk_is_damage_at_the_chunk() {
    let src = common::vendored("hdf5/a_small_50k/events.hdf5");
    let c = rotorcast::formats::hdf5::Container::open(&src).unwrap();
    // The first chunk (in event order) whose bytes end past those of every chunk before it.
    let (i, chunk) = c
        .chunks
        .iter()
        .enumerate()
        .skip(1)
        .find(|(i, ch)| {
            c.chunks[..*i].iter().all(|b| b.address + (b.stored_size as u64) <= ch.address)
        })
        .unwrap();
    let bytes = std::fs::read(&src).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cut.hdf5");
    std::fs::write(&p, &bytes[..chunk.address as usize + 10]).unwrap();
    let v = json(&["info", "--json", p.to_str().unwrap()]);
    let before: u64 = c.chunks[..i].iter().map(|ch| ch.events as u64).sum();
    assert_eq!(v["events"].as_u64(), Some(before), "{v}");
    assert_eq!(v["damage"]["truncated"]["offset"].as_u64(), Some(chunk.address), "{v}");
    assert_eq!(v["damage"]["truncated"]["stray_bytes"].as_u64(), Some(10), "{v}");
    let (code, out, err) = rotorcast(&["info", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let said = format!("file ends inside an event chunk of /CD/events at byte {} (10 stray bytes; truncated file?)", chunk.address);
    assert!(out.contains(&said) && err.contains(&said), "{out}{err}");
    let (code, _, err) = rotorcast(&["info", "--strict", p.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains(&format!("cut.hdf5: corrupt data at byte offset {}", chunk.address)),
        "{err}"
    );
}

/// A file cut on a word boundary ends like a complete one: nothing in a word stream says it
/// was cut, so it is not damage (`eval` compares the last event with the annotations).
#[test]
fn a_file_cut_between_words_is_not_damage() {
    let bytes = std::fs::read(common::vendored("gen41_street_evt3.raw")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("even.raw");
    std::fs::write(&p, &bytes[..bytes.len() - 2]).unwrap();
    let v = json(&["info", "--strict", "--json", p.to_str().unwrap()]);
    assert_eq!(v["damaged"], false, "{v}");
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

#[test]
fn a_geometry_that_contradicts_the_header_is_a_usage_error_not_damage() {
    // Taken silently, 640x480 on a 1280x720 file made every event beyond it damage of the file.
    let v = common::vendored("gen41_street_evt3.raw");
    for cmd in [&["info"][..], &["decode", "--limit", "1"][..]] {
        let mut args: Vec<&str> = cmd.to_vec();
        args.extend(["--geometry", "640x480", v.to_str().unwrap()]);
        let (code, _, err) = rotorcast(&args);
        assert_eq!(code, 2, "{cmd:?}: {err}");
        assert!(
            err.contains("--geometry 640x480 contradicts")
                && err.contains("gen41_street_evt3.raw, whose header gives 1280x720"),
            "{err}"
        );
        assert!(!err.contains("damage"), "{err}");
    }
    // The header's own geometry, restated, is accepted.
    let (code, out, err) = rotorcast(&["info", "--geometry", "1280x720", v.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("1280x720"), "{out}");
}
