//! Jobs as ranges (`rpm::jobs::ranges`): batches whose jobs are ranges of their track's kept
//! events, taken by the `job_take` kernel, give the CPU's events, stage outputs and rows bit
//! for bit; jobs whose candidates step back in time are taken on the host; ranged jobs that
//! exceed the device's bindings run on the CPU from the batch's streams.

use crate::gpu_common;

use gpu_common::{assert_stages_equal, gpu, Ranged};
use rotorcast::bench::accuracy::{scene_annotations, scene_config};
use rotorcast::events::{EventBatch, VecSource};
use rotorcast::fred::annotations::Annotations;
use rotorcast::gpu::{GpuStages, Need};
use rotorcast::rpm::{
    estimate_sequence_on, job_batches, job_batches_for, BatchStages, BuildStats, CpuStages,
    RpmConfig, RpmEstimate, RpmMethod,
};
use rotorcast::synth::{Scene, SceneConfig};
use std::sync::OnceLock;

/// Four drones for 0.3 s.
fn scene() -> &'static (Scene, EventBatch, Annotations) {
    static S: OnceLock<(Scene, EventBatch, Annotations)> = OnceLock::new();
    S.get_or_init(|| {
        let scene =
            Scene::new(SceneConfig { duration_s: 0.3, drones: 4, ..SceneConfig::default() }, 5);
        let events = scene.events(0, scene.duration_us() + 1);
        let ann = scene_annotations(&scene);
        (scene, events, ann)
    })
}

fn rows_on(
    stages: &dyn BatchStages,
    events: &EventBatch,
    cfg: &RpmConfig,
    method: RpmMethod,
) -> (Vec<RpmEstimate>, BuildStats) {
    let (scene, _, ann) = scene();
    let mut src = VecSource::new(scene.config.geometry, events.clone(), vec![]);
    estimate_sequence_on(stages, &mut src, ann, cfg, method, &mut |_| {}).unwrap()
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn ranged_batches_give_the_host_takes_events_and_every_stage_bit_for_bit() {
    let g = gpu();
    let (scene, events, ann) = scene();
    // Batches of 2²⁰ slots hold two or three jobs of each track, whose candidates overlap.
    let cfg = scene_config(scene, &RpmConfig { batch_events: 1 << 20, ..RpmConfig::default() });
    let src = || VecSource::new(scene.config.geometry, events.clone(), vec![]);
    let host = job_batches(&mut src(), ann, &cfg).unwrap();
    let (ranged, _) = job_batches_for(&Ranged(g), &mut src(), ann, &cfg, true).unwrap();
    // The same jobs in the same batches, each owning the same slots (its candidates).
    assert_eq!(host.len(), ranged.len());
    assert!(ranged.len() >= 2, "several batches, got {}", ranged.len());
    let mut ranged_jobs = 0;
    for (h, r) in host.iter().zip(&ranged) {
        assert_eq!(h.meta, r.meta);
        for i in 0..r.len() {
            assert_eq!(h.jobs[i].event_offset, r.jobs[i].event_offset, "job {i}: slots");
            ranged_jobs += !r.ranges[i].is_host() as usize;
            assert_eq!(h.job_events(i), r.job_events(i), "job {i}: the host take's events");
        }
        // Each track's kept events go in once: fewer than the candidate slots of its jobs.
        let kept: usize = r.streams.iter().map(Vec::len).sum();
        assert!(kept < r.events.len(), "{kept} kept events for {} slots", r.events.len());
        assert_stages_equal(g, r, cfg.refined.percentile, cfg.rotors);
    }
    // Synthetic times never step back: every job with a box and candidates is ranged.
    let boxed = ranged.iter().flat_map(|b| &b.jobs).filter(|d| d.event_count > 0).count();
    assert_eq!(ranged_jobs, boxed);
    assert!(ranged_jobs > 0);
    // The upload: each kept event once per batch instead of once per window that holds it
    // (stages of their own, so no other test's uploads are counted).
    let own = gpu_common::own_gpu();
    let upload = |batches: &[rotorcast::rpm::JobBatch]| {
        own.reset_timings();
        for b in batches {
            own.process(b, &cfg, RpmMethod::Paper).unwrap();
        }
        own.timings().upload_bytes
    };
    let (host_bytes, ranged_bytes) = (upload(&host), upload(&ranged));
    assert!(
        ranged_bytes * 10 < host_bytes * 6,
        "{ranged_bytes} bytes uploaded ranged, {host_bytes} host-taken"
    );
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn ranged_rows_equal_the_cpu_rows_for_every_method_and_batch_size() {
    let g = gpu();
    let (scene, events, ann) = scene();
    for (method, per_rotor, batch_events) in [
        (RpmMethod::Paper, false, 40_000),
        (RpmMethod::Paper, true, 1 << 20),
        (RpmMethod::Refined, true, 40_000),
        (RpmMethod::Refined, false, 1 << 20),
    ] {
        let cfg = scene_config(
            scene,
            &RpmConfig { per_rotor, batch_events, keep_plots: true, ..RpmConfig::default() },
        );
        let (cpu, cpu_stats) = rows_on(&CpuStages, events, &cfg, method);
        let (rows, stats) = rows_on(&Ranged(g), events, &cfg, method);
        assert_eq!(cpu.len(), ann.frame_count());
        assert_eq!(cpu, rows, "{method:?}, per_rotor {per_rotor}, batch {batch_events}");
        // The CPU path takes every job on the host; the ranged one takes none there, and in
        // large batches copies each kept event about once instead of once per candidate slot
        // (a batch of one or two jobs copies their candidates whole; one of 2²⁰ slots holds
        // two or three jobs of each track here, so about half of the slots are copied).
        assert_eq!((cpu_stats.ranged_jobs, cpu_stats.kept_copied), (0, 0));
        assert!(stats.ranged_jobs > 0 && stats.slots_taken < cpu_stats.slots_taken / 4);
        if batch_events == 1 << 20 {
            assert!(
                stats.kept_copied * 10 < cpu_stats.slots_taken * 6,
                "{} kept events copied, {} slots taken on the host",
                stats.kept_copied,
                cpu_stats.slots_taken
            );
        }
    }
}

/// Times that step back (as real EVT 3.0 streams do): the jobs whose candidates hold a step
/// are taken on the host, the others stay ranged, and the rows are the CPU's.
#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn jobs_whose_candidates_step_back_are_taken_on_the_host() {
    let g = gpu();
    let (scene, events, _) = scene();
    let mut stepped = events.clone();
    // In the first 40 ms only: now and then an event takes the time of a later one (the
    // next with a later time), so the one after it steps back.
    let n = stepped.t.iter().take_while(|&&t| t < 40_000).count();
    let mut swaps = 0;
    for i in (0..n).step_by(997) {
        if let Some(j) = (i + 1..n).find(|&j| stepped.t[j] > stepped.t[i]) {
            stepped.t[i] = stepped.t[j];
            swaps += 1;
        }
    }
    assert!(swaps > 5, "{swaps} swaps");
    for method in [RpmMethod::Paper, RpmMethod::Refined] {
        let cfg = scene_config(scene, &RpmConfig { batch_events: 60_000, ..RpmConfig::default() });
        let (cpu, _) = rows_on(&CpuStages, &stepped, &cfg, method);
        let (rows, stats) = rows_on(&Ranged(g), &stepped, &cfg, method);
        assert_eq!(cpu, rows, "{method:?}");
        assert!(stats.stepped_back_jobs > 0, "{stats:?}");
        assert!(stats.ranged_jobs > stats.stepped_back_jobs, "{stats:?}");
    }
}

/// Ranged jobs too large for a small binding run on the CPU stages, which take their events
/// from the batch's streams; the rest run on the device.
#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn ranged_jobs_past_the_bindings_fall_back_to_the_cpu_with_the_same_rows() {
    gpu();
    let (scene, events, _) = scene();
    let small = GpuStages::open(Need::Any).unwrap().unwrap().with_binding_limit(256 << 10);
    let cfg = scene_config(scene, &RpmConfig { per_rotor: true, ..RpmConfig::default() });
    for method in [RpmMethod::Paper, RpmMethod::Refined] {
        let (cpu, _) = rows_on(&CpuStages, events, &cfg, method);
        small.reset_timings();
        let (rows, stats) = rows_on(&Ranged(&small), events, &cfg, method);
        assert_eq!(cpu, rows, "{method:?}");
        let t = small.timings();
        assert!(stats.ranged_jobs > 0);
        assert!(t.cpu_fallback_jobs > 0 && t.jobs > 0, "{method:?}: {t:?}");
    }
}

/// A hand-built ranged batch at the edges of the take: candidates whose time words were
/// clamped to 0 and to the segment's limit, times at and before a job's `t_lo`, past its
/// span, pixels just outside its box, two ranged jobs sharing one stream at different time
/// offsets and a host-taken job between them. Every stage matches the CPU's, which takes the
/// events with `job_take`.
#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn clamped_times_and_box_edges_are_taken_as_the_host_takes_them() {
    use rotorcast::rpm::jobs::ranges::SEGMENT_TIME_LIMIT;
    use rotorcast::rpm::{JobEvent, JobRange, KeptEvent, StageParams};
    let g = gpu();
    let cfg = RpmConfig::default();
    let params = StageParams::new(&cfg);
    let span = params.span;
    let (x0, y0, w, h) = (100u32, 50u32, 8u32, 8u32);
    let off = 1_000_000u32;
    let kept = |t: u32, on: u32, x: u32, y: u32| KeptEvent { t: t << 1 | on, xy: x | y << 16 };
    let mut stream = vec![kept(0, 1, x0 + 1, y0 + 1), kept(0, 0, x0 + 2, y0 + 2)];
    stream.extend((0..5).map(|j| kept(off - 100 + 20 * j, j % 2, x0 + 3, y0 + 3)));
    stream.push(kept(off, 1, x0 + 3, y0 + 3));
    // Square waves at two cells, with an event just outside each edge of the box beside them.
    let edges = [(x0 - 1, y0), (x0 + w, y0), (x0, y0 - 1), (x0, y0 + h)];
    for j in 0..200u32 {
        let t = off + 1 + j * 250;
        let (cx, cy) = if j % 4 < 2 { (x0, y0) } else { (x0 + w - 1, y0 + h - 1) };
        stream.push(kept(t, j % 2, cx, cy));
        let (ex, ey) = edges[j as usize % 4];
        stream.push(kept(t, 1, ex, ey));
    }
    let after = stream.len();
    stream.extend((0..4).map(|j| kept(off + span + 1 + j, 1, x0, y0)));
    stream.extend([
        kept(SEGMENT_TIME_LIMIT as u32, 1, x0, y0),
        kept(SEGMENT_TIME_LIMIT as u32, 0, x0, y0),
    ]);
    // Job 0 takes the whole stream from `off`; job 2 the second half from 25 ms later.
    let second = 201;
    let host: Vec<JobEvent> =
        (0..50).map(|j| JobEvent { t: 1 + 400 * j, pixel: (j % 4) << 1 | (j & 1) }).collect();
    // The ranged jobs' slots (one per candidate) are the device's to fill.
    let slots = |n: usize| vec![JobEvent::default(); n];
    let mut b = gpu_common::batch(
        params,
        vec![
            (x0, y0, w, h, slots(stream.len())),
            (10, 10, 2, 2, host.clone()),
            (x0, y0, w, h, slots(stream.len() - second)),
        ],
    );
    b.ranges = vec![
        JobRange { stream: 0, first: 0, time_offset: off },
        JobRange::HOST,
        JobRange { stream: 0, first: second as u32, time_offset: off + 25_000 },
    ];
    b.streams = vec![stream.clone()];
    // What the take keeps: job 0 the 200 wave events (the four past its span are not), job 2
    // the 100 from its own t_lo 25 ms later and those four, which its span holds; nothing
    // clamped, outside the box or at a t_lo.
    let first_events = b.job_events(0);
    assert_eq!(first_events.len(), 200);
    assert!(first_events.iter().all(|e| e.t >= 1 && e.t <= span));
    let later = b.job_events(2);
    assert_eq!(later.len(), 104);
    assert_eq!((later[0].t, later[99].t, later[100].t), (1, 1 + 99 * 250, span - 25_000 + 1));
    assert!(after > second);
    assert_eq!(&*b.job_events(1), &host[..]);
    assert_stages_equal(g, &b, cfg.refined.percentile, cfg.rotors);
}
