//! The RPM host side (job building and the streaming loop): bounded memory on trigger-heavy
//! files and many drones, no u32 wrap in job offsets or pixel indices, parameters in
//! `rpm::config`, and RPM rows byte-identical for any thread count.

use rotorcast::error::Result;
use rotorcast::events::{Event, EventBatch, EventSource, Geometry, Trigger, VecSource};
use rotorcast::fred::annotations::{Annotations, BBox, Frame, Track};
use rotorcast::rpm::{estimate_sequence, jobs, JobBatch, JobBuilder, RpmConfig, RpmMethod};
use std::process::Command;

fn annotations(boxes: &[(u32, BBox)], frames: std::ops::Range<i64>) -> Annotations {
    let tracks = boxes
        .iter()
        .map(|&(id, bbox)| Track {
            id,
            class: None,
            frames: frames.clone().map(|k| Frame { k, bbox }).collect(),
        })
        .collect();
    Annotations { tracks, replaced: 0, skipped: vec![], lines: 0 }
}

/// A source of a few events and many triggers per batch that records how many triggers wait
/// undrained at most.
struct TriggerFlood {
    batches: usize,
    t: i64,
    pending: Vec<Trigger>,
    max_pending: usize,
}

impl EventSource for TriggerFlood {
    fn geometry(&self) -> Geometry {
        Geometry::GEN41
    }
    fn next_batch(&mut self, batch: &mut EventBatch, _max: usize) -> Result<bool> {
        batch.clear();
        if self.batches == 0 {
            return Ok(false);
        }
        self.batches -= 1;
        for _ in 0..1000 {
            self.t += 10;
            self.pending.push(Trigger { t: self.t, id: 0, value: 1 });
        }
        batch.push(Event { t: self.t, x: 10, y: 10, p: 1 });
        self.max_pending = self.max_pending.max(self.pending.len());
        Ok(true)
    }
    fn take_triggers(&mut self) -> Vec<Trigger> {
        std::mem::take(&mut self.pending)
    }
    fn stats(&self) -> rotorcast::events::DecodeStats {
        Default::default()
    }
}

/// The RPM loop once drained no triggers, so a file of triggers grew without bound.
#[test]
fn rpm_drains_triggers_every_batch() {
    let mut src = TriggerFlood { batches: 300, t: 0, pending: vec![], max_pending: 0 };
    let ann = annotations(&[(1, BBox { x1: 0.0, y1: 0.0, x2: 20.0, y2: 20.0 })], 0..3);
    let rows = estimate_sequence(&mut src, &ann, &RpmConfig::default(), RpmMethod::Paper).unwrap();
    assert_eq!(rows.len(), 3);
    // One batch's triggers at most wait (300 000 without draining).
    assert_eq!(src.max_pending, 1000);
}

/// Every track buffer once took one candidate slot (16 bytes, touched) per event of the
/// source's batch: 100 tracks × 128 k events ≈ 200 MB. Now a fixed step per track.
#[test]
fn track_buffers_do_not_grow_with_the_source_batch() {
    let g = Geometry::GEN41;
    let boxes: Vec<(u32, BBox)> = (0..100u32)
        .map(|i| {
            let (x, y) = ((i % 10) as f64 * 120.0, (i / 10) as f64 * 70.0);
            (i + 1, BBox { x1: x, y1: y, x2: x + 30.0, y2: y + 30.0 })
        })
        .collect();
    let ann = annotations(&boxes, 0..6);
    let cfg = RpmConfig::default();
    let mut b = JobBuilder::new(jobs::plan_jobs(&ann, g, &cfg), &cfg);
    // 200 ms of sparse events, handed over in one 131 072-event batch: few land in any box.
    let mut ev = EventBatch::default();
    for i in 0..131_072i64 {
        ev.push(Event {
            t: i * 200_000 / 131_072,
            x: (i * 7 % 1280) as u16,
            y: (i * 13 % 720) as u16,
            p: (i & 1) as u8,
        });
    }
    b.push(&ev);
    b.finish();
    let mut jobs = 0;
    while let Some(batch) = b.take_batch(true) {
        jobs += batch.len();
    }
    let s = b.stats();
    assert_eq!((jobs, s.jobs), (600, 600));
    // Each track holds whole chunks of 8192 events + 1024 candidate slots, here one chunk (a
    // few hundred events each were kept), not one slot per batch event (131 072 per track).
    assert!(s.max_track_kept < 100 * 2000, "{} kept", s.max_track_kept);
    assert_eq!(s.max_live_tracks, 100);
    assert_eq!(s.max_track_slots, 100 * jobs::CHUNK_SLOTS, "{} slots", s.max_track_slots);
    assert!(s.max_track_slots <= s.max_track_kept + 3 * jobs::CHUNK_SLOTS * s.max_live_tracks);
}

/// The batches of four 46 000² boxes (2.1 G cells each, under the 2³¹ a job may have) in one
/// frame on a 65535² sensor, with no events: together their cells pass u32 offsets.
fn huge_box_batches() -> Vec<JobBatch> {
    let g = Geometry { width: 65535, height: 65535 };
    let boxes: Vec<(u32, BBox)> =
        (1..=4).map(|i| (i, BBox { x1: 0.0, y1: 0.0, x2: 46_000.0, y2: 46_000.0 })).collect();
    let ann = annotations(&boxes, 0..1);
    let cfg = RpmConfig::default();
    let plan = jobs::plan_jobs(&ann, g, &cfg);
    jobs::check_plan(&plan).unwrap();
    let mut b = JobBuilder::new(plan, &cfg);
    b.push(&EventBatch::default());
    b.finish();
    std::iter::from_fn(|| b.take_batch(true)).collect()
}

/// Map offsets (u32) of a batch once wrapped past 2³² cells; batches now split first.
#[test]
fn job_batches_split_before_u32_map_offsets_wrap() {
    let mut jobs_seen = 0;
    for batch in huge_box_batches() {
        let mut cells = 0u64;
        for j in &batch.jobs {
            assert_eq!(j.map_offset as u64, cells, "map offset wrapped");
            cells += j.width as u64 * j.height as u64;
            jobs_seen += 1;
        }
        assert_eq!(batch.map_len as u64, cells);
        assert!(cells <= u32::MAX as u64);
    }
    assert_eq!(jobs_seen, 4);
}

/// A box of more than 2³¹ pixels once made `(ly·width+lx) << 1` wrap (and asked for a
/// 17 GB map); the plan is refused with a usage error naming the track and frame.
#[test]
fn a_box_too_large_to_index_is_refused() {
    let g = Geometry { width: 65535, height: 65535 };
    let ann = annotations(&[(7, BBox { x1: 0.0, y1: 0.0, x2: 65535.0, y2: 65535.0 })], 3..4);
    let mut ev = EventBatch::default();
    ev.push(Event { t: 100_000, x: 65534, y: 65534, p: 1 });
    let mut src = VecSource::new(g, ev, vec![]);
    let err =
        estimate_sequence(&mut src, &ann, &RpmConfig::default(), RpmMethod::Paper).unwrap_err();
    assert!(matches!(err, rotorcast::error::Error::Usage(_)), "{err}");
    assert!(err.to_string().contains("track 7 frame 3"), "{err}");
}

/// The parameter structs live in `rpm::config` (the old paths still name them).
#[test]
fn parameter_structs_live_in_config() {
    let cfg = RpmConfig::default();
    let p: rotorcast::rpm::config::StageParams = rotorcast::rpm::jobs::StageParams::new(&cfg);
    assert_eq!((p.window_start, p.span, p.bins, p.bin_us), (25_600, 125_600, 256, 100));
    let r: rotorcast::rpm::config::RefinedParams =
        rotorcast::rpm::refined::RefinedParams::default();
    assert_eq!(r, cfg.refined);
}

/// `rotorcast rpm` on an EVT 3.0 sequence: byte-identical CSV for --threads 1, 2 and 3.
#[test]
fn rpm_rows_are_byte_identical_for_any_thread_count() {
    use rotorcast::synth::{dataset::write_sequence, Scene, SceneConfig};
    let dir = tempfile::tempdir().unwrap();
    let scene = Scene::new(SceneConfig { duration_s: 1.5, drones: 2, ..SceneConfig::default() }, 5);
    write_sequence(dir.path(), 1, &scene, &mut |_| {}).unwrap();
    let seq = dir.path().join("1");
    let run = |threads: &str, method: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_rotorcast"))
            .args(["--quiet", "--threads", threads, "rpm", "--rpm-method", method, "--sequence"])
            .arg(&seq)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        out.stdout
    };
    for method in ["paper", "refined"] {
        let one = run("1", method);
        assert!(one.len() > 1000);
        assert_eq!(one, run("2", method), "{method}");
        assert_eq!(one, run("3", method), "{method}");
    }
}

/// Review of the chunked builder: a batch sealed while filling (u32 map offsets) holds the
/// earlier jobs and must come out first, so rows stay in plan order.
#[test]
fn batches_split_for_u32_offsets_come_out_in_plan_order() {
    let ids: Vec<Vec<u32>> =
        huge_box_batches().iter().map(|b| b.meta.iter().map(|m| m.track_id).collect()).collect();
    assert_eq!(ids, vec![vec![1, 2], vec![3, 4]]);
}

/// Frame times beyond what a kept event stores unclamped are refused up front.
#[test]
fn a_frame_time_past_the_builder_limit_is_refused() {
    let ann = annotations(
        &[(1, BBox { x1: 0.0, y1: 0.0, x2: 10.0, y2: 10.0 })],
        (1i64 << 40)..(1i64 << 40) + 1,
    );
    let plan = jobs::plan_jobs(&ann, Geometry::GEN41, &RpmConfig::default());
    let e = jobs::check_plan(&plan).unwrap_err().to_string();
    assert!(e.contains("frame time") && e.contains("track 1"), "{e}");
}

/// A dense stream over two moving boxes: `n` events, 2 M events/s, 3/4 of them inside a box
/// (the box of the frame nearest in time), the rest anywhere on the sensor; times step back by
/// up to 3 µs now and then (as real EVT 3.0 streams do).
fn dense_two_drone_stream(n: usize) -> (EventBatch, Annotations) {
    let mut rng = rotorcast::synth::rng::Rng::new(&[11]);
    let frames = 0..((n as i64 / 2 + 100_000) / 33_333 + 2);
    let bbox = |id: u32, k: i64| {
        let (x, y) = (100.0 + 3.0 * k as f64 + 300.0 * id as f64, 200.0 + 2.0 * k as f64);
        BBox { x1: x, y1: y, x2: x + 60.0, y2: y + 40.0 }
    };
    let tracks = (0..2u32)
        .map(|id| Track {
            id: id + 1,
            class: None,
            frames: frames.clone().map(|k| Frame { k, bbox: bbox(id, k) }).collect(),
        })
        .collect();
    let mut b = EventBatch::default();
    for i in 0..n {
        let t =
            (i as i64) / 2 - rng.next_u64().is_multiple_of(64) as i64 * (rng.next_u64() % 4) as i64;
        let (x, y) = if rng.next_u64().is_multiple_of(4) {
            ((rng.next_u64() % 1280) as u16, (rng.next_u64() % 720) as u16)
        } else {
            let bb = bbox((rng.next_u64() % 2) as u32, (t.max(0) as f64 / 33_333.0).round() as i64);
            (
                (bb.x1 as u64 + rng.next_u64() % 60) as u16,
                (bb.y1 as u64 + rng.next_u64() % 40) as u16,
            )
        };
        b.push(Event { t: t.max(0), x, y, p: (rng.next_u64() & 1) as u8 });
    }
    (b, Annotations { tracks, replaced: 0, skipped: vec![], lines: 0 })
}

/// One job as built: what it is, its box (x0, y0, width, height) and its events.
type BuiltJob = (rotorcast::rpm::JobMeta, (u32, u32, u32, u32), Vec<rotorcast::rpm::JobEvent>);

/// Each job's box, meta and events, however the batches were cut.
fn jobs_of(batches: &[JobBatch]) -> Vec<BuiltJob> {
    batches
        .iter()
        .flat_map(|b| {
            (0..b.len()).map(move |i| {
                (
                    b.meta[i].clone(),
                    (b.jobs[i].x0, b.jobs[i].y0, b.jobs[i].width, b.jobs[i].height),
                    b.job_events(i).to_vec(),
                )
            })
        })
        .collect()
}

/// With more threads than live tracks, each track keeps its events in parallel parts and each
/// finishing job takes them in parallel pieces: every job's events (and the build counters) are
/// exactly the one-thread builder's, for one drone and for two.
#[test]
fn job_events_do_not_depend_on_the_thread_count() {
    let (events, two) = dense_two_drone_stream(600_000);
    let one = Annotations { tracks: two.tracks[..1].to_vec(), ..two.clone() };
    for ann in [one, two] {
        let build = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut src = VecSource::new(Geometry::GEN41, events.clone(), vec![]);
                let mut out = Vec::new();
                let stats = rotorcast::rpm::for_each_batch(
                    &mut src,
                    &ann,
                    &RpmConfig::default(),
                    false,
                    &mut |b| {
                        out.push(b);
                        None
                    },
                )
                .unwrap();
                (jobs_of(&out), stats)
            })
        };
        let (jobs1, stats1) = build(1);
        assert!(jobs1.len() > 10 * ann.tracks.len(), "{}", jobs1.len());
        assert!(stats1.events_assigned > 1_000_000 * ann.tracks.len() as u64 / 2, "{stats1:?}");
        assert!(stats1.late_events == 0, "{stats1:?}");
        for threads in [2, 3, 8] {
            let (jobs_n, stats_n) = build(threads);
            assert!(
                jobs_n == jobs1,
                "{threads} threads, {} tracks: job events differ",
                ann.tracks.len()
            );
            assert_eq!(stats_n, stats1, "{threads} threads");
        }
    }
}
