//! RPM stages on hand-built event streams whose frequency map, threshold, histogram and RPM
//! are known by hand (docs/method.md §2).

use rotorcast::events::{Event, EventBatch, Geometry, VecSource};
use rotorcast::fred::annotations::{parse, Annotations, BBox, ParseOptions};
use rotorcast::rpm::jobs::{pixel_box, plan_jobs, JobBuilder, StageParams};
use rotorcast::rpm::{
    cpu, estimate_sequence, estimate_sequence_with, peak, RpmConfig, RpmEstimate, RpmMethod,
};
use std::path::Path;

const ON: u8 = 1;
const OFF: u8 = 0;

fn ev(t: i64, x: u16, y: u16, p: u8) -> Event {
    Event { t, x, y, p }
}

fn ann(text: &str) -> Annotations {
    parse(text, Path::new("boxes.txt"), ParseOptions::default()).unwrap()
}

fn cfg_plots() -> RpmConfig {
    RpmConfig { keep_plots: true, ..RpmConfig::default() }
}

fn run(events: &[Event], boxes: &str, cfg: &RpmConfig) -> Vec<RpmEstimate> {
    let mut src = VecSource::new(Geometry::GEN3, events.iter().copied().collect(), vec![]);
    estimate_sequence(&mut src, &ann(boxes), cfg, RpmMethod::Paper).unwrap()
}

/// OFF at 1000·j, ON at 1000·j + 500 for j in 0..n: one blade passage per 1000 µs.
fn square_wave(x: u16, y: u16, n: i64, t0: i64, period: i64) -> Vec<Event> {
    (0..n)
        .flat_map(|j| [ev(t0 + period * j, x, y, OFF), ev(t0 + period * j + period / 2, x, y, ON)])
        .collect()
}

#[test]
fn one_pixel_with_a_1000_us_period_gives_bin_10_and_28571_rpm() {
    // Frame 3: t_k = 99 999 µs, W = (−1, 99 999].
    let events = square_wave(10, 10, 100, 0, 1000);
    let rows = run(&events, "0.099999: 10, 10, 11, 11\n", &cfg_plots());
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert_eq!((r.track_id, r.k, r.time_s), (0, 3, 0.099999));
    assert_eq!(r.window_events, 200);
    assert_eq!((r.threshold.active, r.threshold.tau, r.threshold.propeller), (1, 200, 1));
    // The first ON has no last_on; the 99 others each close a 1000 µs interval.
    assert_eq!(r.samples, 99);
    assert_eq!(r.peak_bin, Some(10));
    let plot = r.plot.as_ref().unwrap();
    assert_eq!(plot.hist[10], 99);
    assert_eq!(plot.hist.iter().sum::<u32>(), 99);
    assert_eq!(plot.freq_map, vec![200]);
    assert_eq!(r.period_us, Some(1050.0));
    let want = 60.0e6 / (1050.0 * 2.0);
    assert!((r.rpm.unwrap() - want).abs() < 1e-9, "{:?}", r.rpm);
    // Three blades: 60 / (T · 3).
    let cfg3 = RpmConfig { blades: 3, ..RpmConfig::default() };
    let r3 = &run(&events, "0.099999: 10, 10, 11, 11\n", &cfg3)[0];
    assert!((r3.rpm.unwrap() - 60.0e6 / 3150.0).abs() < 1e-9);
}

#[test]
fn threshold_is_the_nearest_rank_over_active_pixels_with_ties() {
    let mut scratch = Vec::new();
    // 10 active counts (zeros are not active): ascending 1 1 2 2 2 3 3 4 5 5, rank ⌈7⌉ = 7 → 3.
    let map = [0, 5, 1, 3, 2, 0, 2, 4, 3, 1, 5, 2, 0];
    let t = cpu::threshold(&map, 70, &mut scratch);
    assert_eq!((t.active, t.tau, t.propeller), (10, 3, 5));
    // 3 active: rank ⌈2.1⌉ = 3 → the largest; 100 % → the largest; 1 % → the smallest.
    let t = cpu::threshold(&[7, 0, 7, 2], 70, &mut scratch);
    assert_eq!((t.active, t.tau, t.propeller), (3, 7, 2));
    assert_eq!(cpu::threshold(&[4, 9, 1], 100, &mut scratch).tau, 9);
    assert_eq!(cpu::threshold(&[4, 9, 1], 1, &mut scratch).tau, 1);
    let t = cpu::threshold(&[0, 0], 70, &mut scratch);
    assert_eq!((t.active, t.tau, t.propeller), (0, 0, 0));
    assert!(!t.is_propeller(0));
}

#[test]
fn peak_ties_go_to_the_lowest_bin_and_few_samples_give_no_rpm() {
    let mut h = vec![0u32; 256];
    h[20] = 8;
    h[10] = 8;
    h[30] = 1;
    assert_eq!(peak::peak(&h), (Some(10), 17));
    let params = StageParams::new(&RpmConfig::default());
    let e = peak::paper_estimate(&h, &params, 2);
    assert_eq!(e.period_us, Some(1050.0));
    h[30] = 0;
    let e = peak::paper_estimate(&h, &params, 2);
    assert_eq!((e.samples, e.rpm, e.peak_bin), (16, Some(60.0e6 / 2100.0), Some(10)));
    h[20] = 7;
    let e = peak::paper_estimate(&h, &params, 2);
    assert_eq!((e.samples, e.rpm, e.peak_bin), (15, None, Some(10)));
}

#[test]
fn few_pixels_only_the_busy_ones_make_the_histogram_and_a_tied_peak_takes_the_lower_bin() {
    // Pixel A: 1000 µs period for 40 passages (79 ... events) → 39 intervals in bin 10.
    // Pixel B: 2000 µs period for 40 passages → 39 intervals in bin 20.
    // Pixel C: 3 events only, below τ: its interval (bin 5) must not count.
    let mut events = square_wave(1, 1, 40, 0, 1000);
    events.extend(square_wave(2, 1, 40, 0, 2000));
    events.extend([ev(10, 3, 1, ON), ev(300, 3, 1, OFF), ev(510, 3, 1, ON)]);
    events.sort_by_key(|e| e.t);
    let r = &run(&events, "0.099999: 0, 0, 5, 3\n", &cfg_plots())[0];
    // Active counts 80, 80, 3 → rank ⌈2.1⌉ = 3 → τ = 80.
    assert_eq!((r.threshold.active, r.threshold.tau, r.threshold.propeller), (3, 80, 2));
    let h = &r.plot.as_ref().unwrap().hist;
    assert_eq!((h[10], h[20], h[5], r.samples), (39, 39, 0, 78));
    assert_eq!(r.peak_bin, Some(10));
    // With the percentile at 1 %, every active pixel counts and pixel C's interval appears.
    let cfg = RpmConfig { percentile: 1, keep_plots: true, ..RpmConfig::default() };
    let r = &run(&events, "0.099999: 0, 0, 5, 3\n", &cfg)[0];
    assert_eq!(r.plot.as_ref().unwrap().hist[5], 1);
    assert_eq!(r.samples, 79);
}

#[test]
fn an_empty_box_and_a_box_without_events_have_no_rpm_and_zero_samples() {
    let events = square_wave(10, 10, 100, 0, 1000);
    // Track 1 lies wholly right of the 640-pixel sensor; track 2 is on the sensor but quiet.
    let rows = run(
        &events,
        "0.099999: 700, 10, 720, 30, 1\n0.099999: 100, 100, 120, 120, 2\n",
        &RpmConfig::default(),
    );
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert_eq!((r.rpm, r.samples, r.window_events), (None, 0, 0));
    }
    assert_eq!(
        pixel_box(&BBox { x1: 700.0, y1: 10.0, x2: 720.0, y2: 30.0 }, Geometry::GEN3),
        (640, 10, 640, 30)
    );
}

#[test]
fn a_box_partly_outside_the_sensor_is_clipped_and_rounded_outward() {
    let b = BBox { x1: -5.5, y1: -3.2, x2: 2.5, y2: 1.2 };
    assert_eq!(pixel_box(&b, Geometry::GEN3), (0, 0, 3, 2));
    let b = BBox { x1: 637.2, y1: 478.9, x2: 900.0, y2: 481.0 };
    assert_eq!(pixel_box(&b, Geometry::GEN3), (637, 478, 640, 480));
    // Events at x = 2 (inside after rounding up 2.5) count, x = 3 does not.
    let mut events = square_wave(2, 1, 50, 0, 1000);
    events.extend(square_wave(3, 1, 50, 0, 1000));
    events.sort_by_key(|e| e.t);
    let r = &run(&events, "0.099999: -5.5, -3.2, 2.5, 1.2\n", &cfg_plots())[0];
    let plot = r.plot.as_ref().unwrap();
    assert_eq!((plot.x0, plot.y0, plot.width, plot.height), (0, 0, 3, 2));
    assert_eq!(plot.freq_map, vec![0, 0, 0, 0, 0, 100]);
    assert_eq!((r.samples, r.peak_bin), (49, Some(10)));
}

#[test]
fn a_burst_of_on_events_measures_from_the_last_on_of_one_burst_to_the_first_of_the_next() {
    // Per passage: OFF at 1000·j, then ON at +500, +505, +510.
    let events: Vec<Event> = (0..60)
        .flat_map(|j| {
            let t = 1000 * j;
            [ev(t, 4, 4, OFF), ev(t + 500, 4, 4, ON), ev(t + 505, 4, 4, ON), ev(t + 510, 4, 4, ON)]
        })
        .collect();
    let r = &run(&events, "0.099999: 4, 4, 5, 5\n", &cfg_plots())[0];
    // Inside a burst the last OFF is older than last_on: no interval. Across bursts Δ = 990.
    assert_eq!(r.samples, 59);
    assert_eq!(r.peak_bin, Some(9));
    assert_eq!(r.plot.as_ref().unwrap().hist[9], 59);
    assert_eq!(r.period_us, Some(950.0));
}

#[test]
fn equal_timestamps_follow_file_order_and_a_stepped_back_event_takes_its_place_by_time() {
    let cfg = RpmConfig { min_samples: 1, keep_plots: true, ..RpmConfig::default() };
    let boxes = "0.099999: 0, 0, 1, 1\n";
    // OFF then ON at the same t: the ON sees last_off (200) > last_on (100): Δ = 100.
    let a = [ev(100, 0, 0, ON), ev(200, 0, 0, OFF), ev(200, 0, 0, ON), ev(300, 0, 0, ON)];
    let r = &run(&a, boxes, &cfg)[0];
    assert_eq!((r.samples, r.peak_bin), (1, Some(1)));
    // ON then OFF at the same t: the ON at 200 has no OFF after 100, and at 300 last_off = last_on.
    let b = [ev(100, 0, 0, ON), ev(200, 0, 0, ON), ev(200, 0, 0, OFF), ev(300, 0, 0, ON)];
    let r = &run(&b, boxes, &cfg)[0];
    assert_eq!((r.samples, r.peak_bin, r.rpm), (0, None, None));
    // The stream steps back: OFF at 250 arrives after ON at 300. Sorted by time within the job,
    // the OFF comes first, so ON@300 closes Δ = 200 (bin 2).
    let c = [ev(100, 0, 0, ON), ev(300, 0, 0, ON), ev(250, 0, 0, OFF), ev(700, 0, 0, ON)];
    let r = &run(&c, boxes, &cfg)[0];
    assert_eq!((r.samples, r.peak_bin), (1, Some(2)));
}

#[test]
fn events_exactly_at_the_window_and_look_back_edges() {
    // Frame 4: t_k = 133 332, W = (33 332, 133 332], look-back from (7 732, ...].
    let cfg = RpmConfig { min_samples: 1, keep_plots: true, ..RpmConfig::default() };
    let a = [
        ev(7_732, 0, 0, ON),    // at the look-back start: outside the job
        ev(7_800, 0, 0, OFF),   // look-back
        ev(33_332, 0, 0, ON),   // window start: look-back only; last_on was none, no interval
        ev(33_400, 0, 0, OFF),  // in W
        ev(33_500, 0, 0, ON),   // Δ = 168 → bin 1
        ev(133_100, 0, 0, OFF), //
        ev(133_200, 0, 0, ON),  // Δ = 99 700 ≥ 25.6 ms: not counted
        ev(133_250, 0, 0, OFF), //
        ev(133_332, 0, 0, ON),  // = t_k, in W: Δ = 132 → bin 1
        ev(133_333, 0, 0, OFF), // after t_k: outside
    ];
    let b = [
        ev(50_000, 1, 0, ON),
        ev(50_100, 1, 0, OFF),
        ev(75_599, 1, 0, ON), // Δ = 25 599 → bin 255
        ev(75_700, 1, 0, OFF),
        ev(101_199, 1, 0, ON), // Δ = 25 600: not counted
        ev(120_000, 1, 0, OFF),
    ];
    let mut events: Vec<Event> = a.iter().chain(&b).copied().collect();
    events.sort_by_key(|e| e.t);
    let r = &run(&events, "0.133332: 0, 0, 2, 1\n", &cfg)[0];
    let plot = r.plot.as_ref().unwrap();
    assert_eq!(plot.freq_map, vec![6, 6]);
    assert_eq!((r.threshold.tau, r.threshold.propeller), (6, 2));
    assert_eq!((plot.hist[1], plot.hist[255], r.samples), (2, 1, 3));
    assert_eq!(r.peak_bin, Some(1));
}

#[test]
fn overlapping_windows_share_events_and_every_job_gets_a_row() {
    // Two tracks over frames 3..=6; the pixel wave runs 0..200 ms.
    let events = square_wave(10, 10, 200, 0, 1000);
    let mut boxes = String::new();
    for k in 3..=6 {
        let t = k as f64 * 0.033333;
        boxes.push_str(&format!("{t}: 8, 8, 12, 12, 1\n{t}: 300, 300, 310, 310, 2\n"));
    }
    let a = ann(&boxes);
    let mut src = VecSource::new(Geometry::GEN3, events.iter().copied().collect(), vec![]);
    let (rows, stats) =
        estimate_sequence_with(&mut src, &a, &RpmConfig::default(), RpmMethod::Paper, &mut |_| {})
            .unwrap();
    let keys: Vec<(i64, u32)> = rows.iter().map(|r| (r.k, r.track_id)).collect();
    assert_eq!(keys, vec![(3, 1), (3, 2), (4, 1), (4, 2), (5, 1), (5, 2), (6, 1), (6, 2)]);
    // Track 1's job k holds the events of (t_k − 125.6 ms, t_k]: t_k = 99 999, 133 332, 166 665, 199 998.
    let in_job = |tk: i64| events.iter().filter(|e| e.t > tk - 125_600 && e.t <= tk).count() as u64;
    let want: u64 = [99_999, 133_332, 166_665, 199_998].iter().map(|&tk| in_job(tk)).sum();
    assert_eq!(stats.events_assigned, want);
    assert_eq!((stats.events_seen, stats.jobs, stats.late_events), (400, 8, 0));
    for r in rows.iter().filter(|r| r.track_id == 1) {
        assert_eq!(r.peak_bin, Some(10));
        // Windows of 100 ms hold 100 ON events; all but a possible first one close an interval.
        assert!((99..=100).contains(&r.samples), "{}", r.samples);
    }
    assert!(rows.iter().filter(|r| r.track_id == 2).all(|r| r.rpm.is_none()));
}

#[test]
fn batch_boundaries_do_not_change_the_jobs() {
    let mut events = square_wave(10, 10, 200, 0, 1000);
    events.extend(square_wave(11, 10, 150, 7, 1300));
    events.sort_by_key(|e| e.t);
    let a = ann("0.099999: 8, 8, 12, 12\n0.133332: 8, 8, 12, 12\n0.166665: 9, 9, 12, 12\n");
    let cfg = RpmConfig::default();
    let build = |chunk: usize| {
        let mut b = JobBuilder::new(plan_jobs(&a, Geometry::GEN3, &cfg), &cfg);
        for c in events.chunks(chunk) {
            b.push(&c.iter().copied().collect::<EventBatch>());
        }
        b.finish();
        let batch = b.take_batch(true).unwrap();
        (batch.jobs.clone(), batch.events.clone())
    };
    let whole = build(events.len());
    assert_eq!(whole.0.len(), 3);
    assert_eq!(build(1), whole);
    assert_eq!(build(7), whole);
}

#[test]
fn an_event_later_than_the_reorder_slack_is_counted_as_late() {
    let cfg = RpmConfig { reorder_slack_us: 100, ..RpmConfig::default() };
    let a = ann("0.099999: 0, 0, 4, 4\n");
    let mut b = JobBuilder::new(plan_jobs(&a, Geometry::GEN3, &cfg), &cfg);
    let evs: EventBatch =
        [ev(1000, 1, 1, ON), ev(990, 1, 1, OFF), ev(800, 1, 1, OFF), ev(2000, 9, 9, ON)]
            .into_iter()
            .collect();
    b.push(&evs);
    b.finish();
    assert_eq!(b.stats().late_events, 1);
    let batch = b.take_batch(true).unwrap();
    // The late one still reached the live job; times are sorted within the job.
    let t: Vec<u32> = batch.events.iter().map(|e| e.t).collect();
    let lo = 99_999 - 125_600;
    assert_eq!(t, vec![(800 - lo) as u32, (990 - lo) as u32, (1000 - lo) as u32]);
}

#[test]
fn bad_parameters_are_usage_errors() {
    let mut src = VecSource::new(Geometry::GEN3, EventBatch::default(), vec![]);
    let a = ann("0.1: 0, 0, 1, 1\n");
    for cfg in [
        RpmConfig { percentile: 0, ..RpmConfig::default() },
        RpmConfig { lookback_us: 20_000, ..RpmConfig::default() },
        RpmConfig { blades: 0, ..RpmConfig::default() },
    ] {
        let err = estimate_sequence(&mut src, &a, &cfg, RpmMethod::Paper).unwrap_err();
        assert_eq!(err.exit_code(), 2, "{err}");
    }
}
