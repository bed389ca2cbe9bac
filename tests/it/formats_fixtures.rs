//! Every real fixture decodes to the counts, ranges, first/last events and sums in
//! `fixtures/README.md` (times without the time shift unless stated).

use crate::common;

use rotorcast::events::{read_all, Event, EventBatch, Geometry, DEFAULT_BATCH};
use rotorcast::formats::{self, OpenOptions};
use std::path::Path;

#[derive(Debug, PartialEq, Eq)]
struct Facts {
    events: u64,
    on: u64,
    off: u64,
    t_first: i64,
    t_last: i64,
    t_min: i64,
    t_max: i64,
    first: Event,
    last: Event,
    sum_x: u64,
    sum_y: u64,
}

fn facts(path: &Path, opts: &OpenOptions) -> Facts {
    let mut src = formats::open(path, opts).unwrap();
    let mut b = EventBatch::default();
    let mut f = Facts {
        events: 0,
        on: 0,
        off: 0,
        t_first: 0,
        t_last: 0,
        t_min: i64::MAX,
        t_max: i64::MIN,
        first: Event { t: 0, x: 0, y: 0, p: 0 },
        last: Event { t: 0, x: 0, y: 0, p: 0 },
        sum_x: 0,
        sum_y: 0,
    };
    while src.next_batch(&mut b, DEFAULT_BATCH).unwrap() {
        if f.events == 0 {
            f.first = b.get(0);
        }
        f.last = b.get(b.len() - 1);
        f.events += b.len() as u64;
        for e in b.iter() {
            if e.p == 1 {
                f.on += 1
            } else {
                f.off += 1
            }
            f.t_min = f.t_min.min(e.t);
            f.t_max = f.t_max.max(e.t);
            f.sum_x += e.x as u64;
            f.sum_y += e.y as u64;
        }
    }
    f.t_first = f.first.t;
    f.t_last = f.last.t;
    f
}

fn raw() -> OpenOptions {
    OpenOptions { time_shift: false, ..Default::default() }
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn evk4_evt3_matches_readme_facts() {
    let p = common::shared_fixture("events/evk4_evt3.raw");
    let f = facts(&p, &raw());
    assert_eq!((f.events, f.on, f.off), (1_218_618, 553_295, 665_323));
    assert_eq!((f.t_first, f.t_last), (11_200_224, 21_968_221));
    assert_eq!(f.first, Event { t: 11_200_224, x: 484, y: 315, p: 1 });
    assert_eq!(f.last, Event { t: 21_968_221, x: 471, y: 350, p: 0 });
    assert_eq!((f.sum_x, f.sum_y), (606_868_036, 367_486_055));
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn evk4_evt3_default_shift_subtracts_first_time_high_minus_one() {
    let p = common::shared_fixture("events/evk4_evt3.raw");
    let f = facts(&p, &OpenOptions::default());
    assert_eq!((f.t_first, f.t_last), (5_856, 10_773_853));
    let mut src = formats::open(&p, &raw()).unwrap();
    let _ = read_all(&mut *src).unwrap();
    assert_eq!(src.stats().time_wraps, 1, "the file crosses the 24-bit time base once");
    // Counted independently from the words after the first TIME_HIGH: 134 599 OTHERS (0xE),
    // 107 680 CONTINUED_4 (0x7), 215 360 CONTINUED_12 (0xF).
    assert_eq!(src.stats().unknown_words, 134_599 + 107_680 + 215_360);
    assert_eq!(src.stats().out_of_sensor, 0);
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn evk4_dat_matches_evt3_with_constant_time_difference() {
    let (raw_p, dat_p) = (
        common::shared_fixture("events/evk4_evt3.raw"),
        common::shared_fixture("events/evk4_same_as_evt3.dat"),
    );
    let mut a = formats::open(&raw_p, &raw()).unwrap();
    let mut b = formats::open(&dat_p, &raw()).unwrap();
    assert_eq!(b.geometry(), Geometry::GEN41);
    let (ea, _) = read_all(&mut *a).unwrap();
    let (eb, _) = read_all(&mut *b).unwrap();
    assert_eq!(ea.len(), 1_218_618);
    assert_eq!(ea.len(), eb.len());
    assert_eq!(ea.x, eb.x);
    assert_eq!(ea.y, eb.y);
    assert_eq!(ea.p, eb.p);
    assert!(ea.t.iter().zip(&eb.t).all(|(ta, tb)| ta - tb == 11_194_368));
    let f = facts(&dat_p, &OpenOptions::default());
    assert_eq!((f.t_first, f.t_last), (5_856, 10_773_853), "DAT times are not shifted");
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn gen3_sparklers_evt2_matches_readme_facts() {
    let p = common::shared_fixture("events/gen3_sparklers_evt2.raw");
    let src = formats::open(&p, &raw()).unwrap();
    assert_eq!(src.geometry(), Geometry::GEN3, "system_ID 21");
    let f = facts(&p, &raw());
    assert_eq!((f.events, f.on, f.off), (521_252, 185_861, 335_391));
    assert_eq!((f.t_min, f.t_max), (913_716_224, 913_812_095));
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn gen3_spinner_evt2_matches_readme_facts() {
    let p = common::shared_fixture("events/gen3_spinner_evt2.raw");
    let f = facts(&p, &raw());
    assert_eq!((f.events, f.on, f.off), (539_481, 367_855, 171_626));
    assert_eq!((f.t_min, f.t_max), (1_317_888, 1_367_888));
    // Default EVT2 shift: first TIME_HIGH << 6.
    let g = facts(&p, &OpenOptions::default());
    assert_eq!(g.t_min, 0);
    assert_eq!(g.t_max, 50_000);
}

#[test]
fn gen41_street_evt3_vendored_matches_readme_facts() {
    let p = common::vendored("gen41_street_evt3.raw");
    let src = formats::open(&p, &raw()).unwrap();
    assert_eq!(src.geometry(), Geometry::GEN41, "system_ID 48");
    let f = facts(&p, &raw());
    assert_eq!((f.events, f.on, f.off), (219_596, 115_532, 104_064));
    // "over ≈8.8 ms from t ≈ 11 718 656 µs"
    assert_eq!(f.t_min, 11_718_656);
    assert!((8_700..8_900).contains(&(f.t_max - f.t_min)), "{}", f.t_max - f.t_min);
    // TIME_LOW steps back 9 times in this file (811 → 800 …) with no events in between: none
    // may count as a wrap (that would push times 16.7 s ahead and break the range above).
    let mut src = formats::open(&p, &raw()).unwrap();
    let (ev, _) = read_all(&mut *src).unwrap();
    assert!(ev.t.windows(2).all(|w| w[1] >= w[0]));
    assert_eq!(src.stats().time_wraps, 0);
}

/// The same bytes through the `evt3` crate (a different implementation): identical events.
#[test]
fn gen41_street_evt3_agrees_with_the_evt3_crate() {
    let p = common::vendored("gen41_street_evt3.raw");
    let bytes = std::fs::read(&p).unwrap();
    let h = formats::header::read_header(&mut &bytes[..], &p).unwrap();
    let mut dec = evt3::Evt3Decoder::new();
    let (mut cd, mut tr) = (Vec::new(), Vec::new());
    dec.decode_bytes(&bytes[h.len as usize..], &mut cd, &mut tr).unwrap();
    let mut src = formats::open(&p, &raw()).unwrap();
    let (ours, _) = read_all(&mut *src).unwrap();
    assert_eq!(ours.len(), cd.len());
    for (i, e) in cd.iter().enumerate() {
        assert_eq!(
            ours.get(i),
            Event { t: e.timestamp as i64, x: e.x, y: e.y, p: e.polarity },
            "event {i}"
        );
    }
}

#[test]
fn batch_size_does_not_change_the_stream() {
    let p = common::vendored("gen41_street_evt3.raw");
    let mut src = formats::open(&p, &raw()).unwrap();
    let (all, _) = read_all(&mut *src).unwrap();
    for max in [1usize, 7, 13, 100, 4096] {
        let mut src = formats::open(&p, &raw()).unwrap();
        let mut got = EventBatch::default();
        let mut b = EventBatch::default();
        while src.next_batch(&mut b, max).unwrap() {
            assert!(b.len() <= max);
            got.extend_from(&b);
        }
        assert_eq!(got, all, "max {max}");
    }
}

#[test]
fn ts_shift_us_replaces_the_default_shift() {
    let p = common::vendored("gen41_street_evt3.raw");
    let opts = OpenOptions { ts_shift_us: Some(11_000_000), ..Default::default() };
    let f = facts(&p, &opts);
    assert_eq!(f.t_min, 718_656);
    let opts =
        OpenOptions { time_shift: false, ts_shift_us: Some(11_000_000), ..Default::default() };
    assert_eq!(facts(&p, &opts).t_min, 11_718_656, "--no-time-shift wins");
}

#[test]
fn a_geometry_option_must_agree_with_the_header() {
    let p = common::vendored("gen41_street_evt3.raw");
    let g = Geometry { width: 640, height: 480 };
    match formats::open(&p, &OpenOptions { geometry: Some(g), ..raw() }) {
        Err(rotorcast::Error::Usage(m)) => {
            assert!(m.contains("640x480") && m.contains("1280x720"), "{m}")
        }
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("a contradicting geometry was taken"),
    }
    let mut src =
        formats::open(&p, &OpenOptions { geometry: Some(Geometry::GEN41), ..raw() }).unwrap();
    let (ev, _) = read_all(&mut *src).unwrap();
    assert_eq!(ev.len(), 219_596);
}
