//! The streaming job builder and the CPU stages against a direct transcription of
//! docs/method.md §2 (absolute times, per-pixel walks, full sort), on random nearly-sorted streams.

use proptest::prelude::*;
use rotorcast::events::{Event, Geometry, VecSource};
use rotorcast::fred::annotations::{parse, ParseOptions};
use rotorcast::rpm::cpu::BinDivider;
use rotorcast::rpm::{estimate_sequence, RpmConfig, RpmMethod};
use std::path::Path;

/// docs/method.md §2 steps 1–3 for one job, from the whole stream.
fn reference(
    events: &[Event],
    (x0, y0, x1, y1): (u16, u16, u16, u16),
    t_k: i64,
) -> (Vec<u32>, u32, Vec<u32>) {
    let (w, h) = ((x1 - x0) as usize, (y1 - y0) as usize);
    let in_box = |e: &Event| e.x >= x0 && e.x < x1 && e.y >= y0 && e.y < y1;
    let mut map = vec![0u32; w * h];
    for e in events.iter().filter(|e| in_box(e) && e.t > t_k - 100_000 && e.t <= t_k) {
        map[(e.y - y0) as usize * w + (e.x - x0) as usize] += 1;
    }
    let mut v: Vec<u32> = map.iter().copied().filter(|&f| f > 0).collect();
    v.sort();
    let tau = if v.is_empty() { 0 } else { v[((70 * v.len()) as f64 / 100.0).ceil() as usize - 1] };
    let mut hist = vec![0u32; 256];
    for (i, _) in map.iter().enumerate().filter(|(_, &f)| f > 0 && f >= tau) {
        let (px, py) = (x0 + (i % w) as u16, y0 + (i / w) as u16);
        // The pixel's events in the look-back-extended window, by (time, file order).
        let mut mine: Vec<&Event> = events
            .iter()
            .filter(|e| e.x == px && e.y == py && e.t > t_k - 125_600 && e.t <= t_k)
            .collect();
        mine.sort_by_key(|e| e.t);
        let (mut last_on, mut last_off): (Option<i64>, Option<i64>) = (None, None);
        for e in mine {
            if e.p == 0 {
                last_off = Some(e.t);
                continue;
            }
            if let (Some(on), Some(off)) = (last_on, last_off) {
                let d = e.t - on;
                if off > on && e.t > t_k - 100_000 && d > 0 && d < 25_600 {
                    hist[(d / 100) as usize] += 1;
                }
            }
            last_on = Some(e.t);
        }
    }
    (map, tau, hist)
}

fn stream() -> impl Strategy<Value = Vec<Event>> {
    // Up to 3000 events over 0.3 s on a 6×5 patch, with steps back of up to 500 µs.
    prop::collection::vec(
        (0i64..300_000, 0u16..6, 0u16..5, 0u8..2, 0i64..500, prop::bool::weighted(0.05)),
        0..3000,
    )
    .prop_map(|mut raw| {
        raw.sort_by_key(|r| r.0);
        raw.into_iter()
            .map(|(t, x, y, p, back, step)| Event {
                t: if step { (t - back).max(0) } else { t },
                x: 10 + x,
                y: 20 + y,
                p,
            })
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn builder_and_stages_equal_the_definition(events in stream(), bx in 0u16..3, by in 0u16..3) {
        // Frames 3..=9; box [10+bx, 15) × [20+by, 24) (half-integers, rounded outward).
        let (x0, y0, x1, y1) = (10 + bx, 20 + by, 15, 24);
        let mut text = String::new();
        for k in 3..=9 {
            let (a, b, c, d) = (x0 as f64 + 0.4, y0 as f64 + 0.5, x1 as f64 - 0.5, y1 as f64 - 0.7);
            text += &format!("{}: {a}, {b}, {c}, {d}\n", k as f64 * 0.033333);
        }
        let ann = parse(&text, Path::new("b.txt"), ParseOptions::default()).unwrap();
        let cfg = RpmConfig { keep_plots: true, reorder_slack_us: 1_000, batch_events: 700, ..RpmConfig::default() };
        let mut src = VecSource::new(Geometry::GEN3, events.iter().copied().collect(), vec![]);
        let rows = estimate_sequence(&mut src, &ann, &cfg, RpmMethod::Paper).unwrap();
        prop_assert_eq!(rows.len(), 7);
        for r in &rows {
            let plot = r.plot.as_ref().unwrap();
            prop_assert_eq!((plot.x0, plot.y0, plot.width, plot.height), (x0 as u32, y0 as u32, (x1 - x0) as u32, (y1 - y0) as u32));
            let (map, tau, hist) = reference(&events, (x0, y0, x1, y1), 33_333 * r.k);
            prop_assert_eq!(&plot.freq_map, &map);
            prop_assert_eq!(r.threshold.tau, tau);
            prop_assert_eq!(&plot.hist, &hist);
            prop_assert_eq!(r.samples, hist.iter().sum::<u32>());
        }
    }
}

#[test]
fn the_bin_divider_equals_integer_division_over_the_histogram_range() {
    for b in [1u32, 3, 7, 100, 101, 255, 1000] {
        let div = BinDivider::new(b);
        for d in (0..1_000_000u32).chain([u32::MAX - 1, u32::MAX, 1 << 31]) {
            assert_eq!(div.div(d), d / b, "d {d} b {b}");
        }
    }
}
