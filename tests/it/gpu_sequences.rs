//! GPU == CPU on whole synthetic sequences with many drones at once: every batch the job
//! builder hands out, stage by stage, and the final rows of every estimator with and without
//! rotors, over small and large batches.

use crate::gpu_common;

use gpu_common::{assert_stages_equal, gpu};
use rotorcast::bench::accuracy::{scene_annotations, scene_config};
use rotorcast::events::{EventBatch, VecSource};
use rotorcast::rpm::{
    estimate_sequence_on, job_batches, BatchStages, CpuStages, RpmConfig, RpmMethod,
};
use rotorcast::synth::{Scene, SceneConfig};
use std::sync::OnceLock;

/// Six drones for 0.4 s (what the tests afford on lavapipe, which is slower than one CPU core).
fn scene() -> &'static (Scene, EventBatch) {
    static S: OnceLock<(Scene, EventBatch)> = OnceLock::new();
    S.get_or_init(|| {
        let scene =
            Scene::new(SceneConfig { duration_s: 0.4, drones: 6, ..SceneConfig::default() }, 11);
        let events = scene.events(0, scene.duration_us() + 1);
        (scene, events)
    })
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn every_batch_of_a_six_drone_scene_matches_stage_by_stage() {
    let g = gpu();
    let (scene, events) = scene();
    let cfg = scene_config(scene, &RpmConfig { batch_events: 200_000, ..RpmConfig::default() });
    let mut src = VecSource::new(scene.config.geometry, events.clone(), vec![]);
    let all = job_batches(&mut src, &scene_annotations(scene), &cfg).unwrap();
    for b in &all {
        assert_stages_equal(g, b, cfg.refined.percentile, cfg.rotors);
    }
    let (batches, jobs) = (all.len(), all.iter().map(|b| b.len()).sum::<usize>());
    assert!(batches >= 2, "the scene should fill several batches, got {batches}");
    assert_eq!(jobs, scene_annotations(scene).frame_count());
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn six_drone_rows_are_identical_for_every_method_with_and_without_rotors() {
    let g = gpu();
    let (scene, events) = scene();
    let ann = scene_annotations(scene);
    // Each estimator with and without rotors, over small (many per sequence) and large batches.
    let combos = [
        (RpmMethod::Paper, false, 50_000),
        (RpmMethod::Paper, true, 1 << 20),
        (RpmMethod::Refined, false, 1 << 20),
        (RpmMethod::Refined, true, 50_000),
    ];
    for (method, per_rotor, batch_events) in combos {
        let cfg = scene_config(
            scene,
            &RpmConfig { per_rotor, batch_events, keep_plots: true, ..RpmConfig::default() },
        );
        let run = |stages: &dyn BatchStages| {
            let mut src = VecSource::new(scene.config.geometry, events.clone(), vec![]);
            estimate_sequence_on(stages, &mut src, &ann, &cfg, method, &mut |_| {}).unwrap().0
        };
        let (cpu, gpu_rows) = (run(&CpuStages), run(g));
        assert_eq!(cpu.len(), ann.frame_count());
        assert!(
            cpu.iter().filter(|r| r.rpm.is_some()).count() > cpu.len() / 2,
            "most jobs have an RPM"
        );
        for (c, r) in cpu.iter().zip(&gpu_rows) {
            assert_eq!(
                c, r,
                "{method:?}, per_rotor {per_rotor}, batch {batch_events}: track {} frame {}",
                c.track_id, c.k
            );
        }
    }
}

/// Batches queued on the device before the ones before them are finished (as `rpm` runs
/// them, one ahead; here every batch at once, each in its own buffers) give the rows of
/// batches run one at a time and of the CPU, for both methods, with rotors (a second round
/// behind the queued batches) and without.
#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn batches_queued_before_the_previous_ones_finish_give_the_same_rows() {
    let g = gpu();
    let (scene, events) = scene();
    for (method, per_rotor) in [(RpmMethod::Paper, true), (RpmMethod::Refined, false)] {
        let cfg = scene_config(
            scene,
            &RpmConfig { per_rotor, batch_events: 100_000, ..RpmConfig::default() },
        );
        let mut src = VecSource::new(scene.config.geometry, events.clone(), vec![]);
        let all = job_batches(&mut src, &scene_annotations(scene), &cfg).unwrap();
        assert!(all.len() >= 4, "{} batches", all.len());
        let cpu: Vec<_> =
            all.iter().flat_map(|b| CpuStages.process(b, &cfg, method).unwrap()).collect();
        let one_at_a_time: Vec<_> =
            all.iter().flat_map(|b| g.process(b, &cfg, method).unwrap()).collect();
        let started: Vec<_> = all.iter().map(|b| g.start(b, &cfg, method).unwrap()).collect();
        assert!(started.iter().all(Option::is_some), "every batch fits the device");
        let queued: Vec<_> = all
            .iter()
            .zip(started)
            .flat_map(|(b, s)| g.finish(b, s, &cfg, method).unwrap())
            .collect();
        assert_eq!(cpu, one_at_a_time, "{method:?}, per_rotor {per_rotor}");
        assert_eq!(cpu, queued, "{method:?}, per_rotor {per_rotor}: queued batches");
    }
}
