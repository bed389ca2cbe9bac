//! The job builder against the definition of a job's events (docs/method.md §2), for any
//! number of drones and any batching: an event belongs to job (track, k) when it lies in the
//! job's pixel box and `t_lo < t ≤ t_k`, and arrived before the stream's newest time passed
//! `t_k + reorder_slack_us` (later ones are counted late); a job's events are stably sorted by
//! time. Covers the track-by-track path (< 4 drones) and the row-indexed path (≥ 4, with
//! overlapping boxes), chunk boundaries of the track buffers and parallel retiring.

use proptest::prelude::*;
use rotorcast::events::{Event, EventBatch, Geometry};
use rotorcast::fred::annotations::{frame_time_us, Annotations, BBox, Frame, Track};
use rotorcast::rpm::jobs::{self, pixel_box, JobEvent};
use rotorcast::rpm::{BuildStats, JobBuilder, RpmConfig};
use std::collections::BTreeMap;

const G: Geometry = Geometry { width: 64, height: 48 };

/// Every job's events by the definition, keyed by (track id, k).
fn reference(
    events: &[Event],
    ann: &Annotations,
    cfg: &RpmConfig,
) -> BTreeMap<(u32, i64), Vec<JobEvent>> {
    let mut out = BTreeMap::new();
    for track in &ann.tracks {
        for f in &track.frames {
            let t_k = frame_time_us(f.k);
            let t_lo = t_k - cfg.window_us - cfg.lookback_us;
            let (x0, y0, x1, y1) = pixel_box(&f.bbox, G);
            let width = x1 - x0;
            let mut newest = i64::MIN;
            let mut mine: Vec<JobEvent> = Vec::new();
            for e in events {
                let arrived_in_time = newest <= t_k + cfg.reorder_slack_us;
                newest = newest.max(e.t);
                let (x, y) = (e.x as u32, e.y as u32);
                if arrived_in_time
                    && (x0..x1).contains(&x)
                    && (y0..y1).contains(&y)
                    && t_lo < e.t
                    && e.t <= t_k
                {
                    let pixel = (((y - y0) * width + (x - x0)) << 1) | e.p as u32;
                    mine.push(JobEvent { t: (e.t - t_lo) as u32, pixel });
                }
            }
            mine.sort_by_key(|e| e.t);
            out.insert((track.id, f.k), mine);
        }
    }
    out
}

fn built(
    events: &[Event],
    ann: &Annotations,
    cfg: &RpmConfig,
    push_size: usize,
) -> BTreeMap<(u32, i64), Vec<JobEvent>> {
    built_with_stats(events, ann, cfg, push_size).0
}

/// The builder's jobs, checking that each comes once and all come in plan order (t_k, track).
fn built_with_stats(
    events: &[Event],
    ann: &Annotations,
    cfg: &RpmConfig,
    push_size: usize,
) -> (BTreeMap<(u32, i64), Vec<JobEvent>>, BuildStats) {
    let mut b = JobBuilder::new(jobs::plan_jobs(ann, G, cfg), cfg);
    let mut out = BTreeMap::new();
    let mut last = (i64::MIN, 0u32);
    let mut collect = |batch: rotorcast::rpm::JobBatch| {
        for i in 0..batch.len() {
            let m = &batch.meta[i];
            assert!(
                (m.t_k, m.track_id) > last,
                "job ({}, {}) out of plan order",
                m.t_k,
                m.track_id
            );
            last = (m.t_k, m.track_id);
            assert!(
                out.insert((m.track_id, m.k), batch.job_events(i).to_vec()).is_none(),
                "job twice"
            );
        }
    };
    for piece in events.chunks(push_size.max(1)) {
        let mut eb = EventBatch::default();
        for &e in piece {
            eb.push(e);
        }
        b.push(&eb);
        while let Some(batch) = b.take_batch(false) {
            collect(batch);
        }
    }
    b.finish();
    while let Some(batch) = b.take_batch(true) {
        collect(batch);
    }
    (out, b.stats())
}

/// Drones with boxes drifting over the small sensor (some partly or wholly off it), annotated
/// at frames 0..frames with gaps.
fn scene() -> impl Strategy<Value = Annotations> {
    scene_with(-8..60, -8..44, 1..24, 1..20, -6..7, -6..7)
}

/// [`scene`] with the ranges of the first box (x, y, width, height) and of the drift per frame.
fn scene_with(
    x: std::ops::Range<i32>,
    y: std::ops::Range<i32>,
    w: std::ops::Range<i32>,
    h: std::ops::Range<i32>,
    vx: std::ops::Range<i32>,
    vy: std::ops::Range<i32>,
) -> impl Strategy<Value = Annotations> {
    (1usize..9, 2i64..7).prop_flat_map(move |(drones, frames)| {
        proptest::collection::vec(
            (
                (x.clone(), y.clone(), w.clone(), h.clone(), vx.clone(), vy.clone()),
                proptest::collection::vec(any::<bool>(), frames as usize),
            ),
            drones,
        )
        .prop_map(|ds| {
            let tracks = ds
                .into_iter()
                .enumerate()
                .map(|(i, ((x, y, w, h, vx, vy), present))| Track {
                    id: 3 * i as u32 + 1,
                    class: None,
                    frames: present
                        .iter()
                        .enumerate()
                        .filter(|(_, &p)| p)
                        .map(|(k, _)| {
                            let (x1, y1) = (
                                (x + vx * k as i32) as f64 + 0.3,
                                (y + vy * k as i32) as f64 + 0.6,
                            );
                            Frame {
                                k: k as i64,
                                bbox: BBox { x1, y1, x2: x1 + w as f64, y2: y1 + h as f64 },
                            }
                        })
                        .collect(),
                })
                .collect();
            Annotations { tracks, replaced: 0, skipped: vec![], lines: 0 }
        })
    })
}

/// Events over the annotated span in file order: mostly rising times with equal times and
/// small steps back (as real EVT 3.0 streams have), some beyond the reorder slack.
fn stream() -> impl Strategy<Value = Vec<Event>> {
    proptest::collection::vec((0i64..200, 0u8..20, 0u16..64, 0u16..48, 0u8..2), 0..3000).prop_map(
        |steps| {
            let mut t = -130_000i64;
            steps
                .into_iter()
                .map(|(dt, back, x, y, p)| {
                    t += dt * 2;
                    let te = match back {
                        0 => t - 1500, // within the slack
                        1 => t - 4000, // beyond it: late for jobs that just finished
                        _ => t,
                    };
                    Event { t: te, x, y, p }
                })
                .collect()
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(160))]
    #[test]
    fn every_job_holds_exactly_the_events_of_its_definition(
        ann in scene(),
        events in stream(),
        push_size in 1usize..700,
        batch_events in 1usize..5000,
    ) {
        // Short windows so that events span several frames' jobs.
        let cfg = RpmConfig { window_us: 40_000, lookback_us: 10_000, batch_events, ..RpmConfig::default() };
        let want = reference(&events, &ann, &cfg);
        let got = built(&events, &ann, &cfg, push_size);
        prop_assert_eq!(got.len(), want.len());
        for (key, w) in &want {
            prop_assert_eq!(got.get(key), Some(w), "job {:?}", key);
        }
    }
}

/// Many drones whose boxes overlap, enough events to fill several 8192-event chunks per track,
/// pushed in source-sized batches: the row-indexed path, chunk hand-overs and parallel retiring.
#[test]
fn many_overlapping_drones_over_many_chunks_equal_the_definition() {
    let frames = 8;
    let tracks = (0..12u32)
        .map(|i| Track {
            id: i + 1,
            class: None,
            frames: (0..frames)
                .map(|k| {
                    let (x1, y1) = ((i * 4 + k as u32) as f64, (i * 2) as f64 + 0.5);
                    Frame { k, bbox: BBox { x1, y1, x2: x1 + 20.0, y2: y1 + 16.0 } }
                })
                .collect(),
        })
        .collect();
    let ann = Annotations { tracks, replaced: 0, skipped: vec![], lines: 0 };
    let cfg = RpmConfig { batch_events: 50_000, ..RpmConfig::default() };
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let n = 400_000i64;
    let t_end = frame_time_us(frames);
    let events: Vec<Event> = (0..n)
        .map(|i| {
            let r = next();
            let back = if r % 97 == 0 { 900 } else { 0 };
            Event {
                t: -130_000 + i * (t_end + 130_000) / n - back,
                x: (r >> 8) as u16 % 64,
                y: (r >> 24) as u16 % 48,
                p: (r >> 40) as u8 & 1,
            }
        })
        .collect();
    let want = reference(&events, &ann, &cfg);
    let got = built(&events, &ann, &cfg, 131_072);
    let taken: usize = got.values().map(Vec::len).sum();
    assert!(taken > 12 * 3 * 8192, "only {taken} events in jobs: too few to cross chunks");
    assert_eq!(got, want);
}

/// Large boxes and 10–60 k events: tracks keep over 8192 events, so both keep paths (track by
/// track below 4 live drones, by rows above) hand over chunks, idle tracks release theirs in
/// frame gaps, and large groups retire in parallel. Also the memory invariants docs/host.md's
/// bound rests on: track slots ≤ 9/8 × kept + 2 × 9216 × live tracks, batch slots ≤ N + J.
#[test]
fn dense_streams_over_many_chunks_equal_the_definition() {
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig::with_cases(40));
    // Large boxes drifting one pixel a frame to the right.
    let big_scene = scene_with(-4..30, -4..20, 20..64, 16..48, 1..2, 0..1);
    let case = (big_scene, 10_000usize..60_000, any::<u64>(), 1usize..40_000, 1usize..70_000);
    runner
        .run(&case, |(ann, n, seed, push, batch_events)| {
            let cfg = RpmConfig {
                window_us: 40_000,
                lookback_us: 10_000,
                batch_events,
                ..RpmConfig::default()
            };
            let mut s = seed | 1;
            let mut next = || {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                s
            };
            let span = frame_time_us(7) + 60_000;
            let events: Vec<Event> = (0..n as i64)
                .map(|i| {
                    let r = next();
                    let back = match r % 50 {
                        0 => 1500,
                        1 => 4000,
                        _ => 0,
                    };
                    Event {
                        t: -60_000 + i * span / n as i64 - back,
                        x: (r >> 8) as u16 % 64,
                        y: (r >> 24) as u16 % 48,
                        p: (r >> 40) as u8 & 1,
                    }
                })
                .collect();
            let want = reference(&events, &ann, &cfg);
            let (got, st) = built_with_stats(&events, &ann, &cfg, push);
            prop_assert_eq!(&got, &want);
            let slot_bound =
                9.0 / 8.0 * st.max_track_kept as f64 + 2.0 * 9216.0 * st.max_live_tracks as f64;
            prop_assert!(
                st.max_track_slots as f64 <= slot_bound,
                "{} slots > {}",
                st.max_track_slots,
                slot_bound
            );
            prop_assert!(
                st.max_batch_slots <= batch_events + st.max_job_candidates,
                "{} > {} + {}",
                st.max_batch_slots,
                batch_events,
                st.max_job_candidates
            );
            Ok(())
        })
        .unwrap();
}
