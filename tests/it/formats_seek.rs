//! Time-range seeking through the coarse index gives exactly the events a full filter gives.

use crate::common;

use rotorcast::events::{read_all, Event, EventBatch, Geometry};
use rotorcast::formats::{self, Format, OpenOptions, SeekableSource};
use std::path::Path;

fn filtered(all: &EventBatch, t0: i64, t1: i64) -> EventBatch {
    all.iter().filter(|e| e.t >= t0 && e.t < t1).collect()
}

fn range(src: &mut dyn SeekableSource, t0: i64, t1: i64, max: usize) -> EventBatch {
    src.seek_range(t0, t1).unwrap();
    let mut got = EventBatch::default();
    let mut b = EventBatch::default();
    while src.next_batch(&mut b, max).unwrap() {
        got.extend_from(&b);
    }
    got
}

#[test]
#[cfg_attr(
    not(shared_fixtures),
    ignore = "needs ../shared/fixtures (absent at build time; CI has it)"
)]
fn evk4_ranges_match_a_full_filter() {
    let p = common::shared_fixture("events/evk4_evt3.raw");
    let opts = OpenOptions::default();
    let mut src = formats::open_seekable(&p, &opts).unwrap();
    let (all, _) = read_all(&mut *src).unwrap();
    let summary = src.index_summary().unwrap();
    assert_eq!(summary.events, 1_218_618);
    assert_eq!(summary.time_range, Some((5_856, 10_773_853)));
    assert!(summary.checkpoints >= 9, "{summary:?}");
    // Ranges inside, across the time-base wrap (≈ 5.58 s after the shift), at the ends, empty.
    for (t0, t1) in [
        (1_000_000, 1_033_333),
        (5_500_000, 5_700_000),
        (0, 6_000),
        (10_700_000, 11_000_000),
        (3_000_000, 3_000_000),
        (20_000_000, 30_000_000),
        (i64::MIN, i64::MAX),
    ] {
        let want = filtered(&all, t0, t1);
        assert_eq!(range(&mut *src, t0, t1, 50_000), want, "[{t0}, {t1})");
    }
    // After a range, rewind streams the whole file again.
    src.rewind().unwrap();
    assert_eq!(read_all(&mut *src).unwrap().0, all);
}

/// Non-monotonic times (steps back) and every format: the index must not assume sorted data.
#[test]
fn unsorted_streams_seek_exactly_in_every_format() {
    let g = Geometry { width: 320, height: 240 };
    let mut ev = EventBatch::default();
    let mut t = 0i64;
    let mut s = 12345u64;
    for i in 0..400_000u64 {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        t += (s >> 60) as i64; // 0..15 µs
        let jitter = if i % 1000 == 999 { -40 } else { 0 }; // a step back now and then
        ev.push(Event {
            t: (t + jitter).max(0),
            x: ((s >> 20) % 320) as u16,
            y: ((s >> 40) % 240) as u16,
            p: (s & 1) as u8,
        });
    }
    for f in [Format::Evt3, Format::Evt2, Format::Evt21, Format::Evt21Legacy, Format::Dat] {
        let bytes = formats::encode_to_vec(f, g, &ev, &[]).unwrap();
        let label = if f == Format::Dat { "m.dat" } else { "m.raw" };
        let opts = OpenOptions { time_shift: false, ..Default::default() };
        let mut src = formats::open_bytes(Path::new(label), bytes, &opts).unwrap();
        for (t0, t1) in
            [(100_000, 100_100), (1_000_000, 2_000_000), (0, 50), (2_999_950, 3_100_000)]
        {
            assert_eq!(range(&mut *src, t0, t1, 777), filtered(&ev, t0, t1), "{f} [{t0}, {t1})");
        }
    }
}
