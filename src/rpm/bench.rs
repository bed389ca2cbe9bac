//! Throughput of the whole RPM stage (job building + per-job stages + estimator) on a synthetic
//! sequence with FRED-like rates, for `rotorcast bench` and `benches/rpm.rs`.
//!
//! The scene is generated into memory first (not timed); the timed part streams it through a
//! [`VecSource`] (batch copies, as a decoder would hand out) into [`estimate_sequence_with`].

use super::accuracy::{scene_annotations, scene_config};
use super::{estimate_sequence_with, RpmConfig, RpmMethod};
use crate::error::{Error, Result};
use crate::events::{EventBatch, VecSource};
use crate::fred::annotations::Annotations;
use crate::synth::{Scene, SceneConfig, SensorConfig};
use std::time::Instant;

/// What to measure.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Simulated seconds.
    pub seconds: f64,
    pub drones: usize,
    /// Uniform background events/s over the sensor (FRED's recordings are dominated by
    /// background activity; with the drones this gives ≈ 2 M events/s, a mid FRED rate).
    pub background_rate: f64,
    pub seed: u64,
    pub threads: Vec<usize>,
    pub methods: Vec<RpmMethod>,
    /// Timed runs per setting; the best is reported.
    pub repeats: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            seconds: 4.0,
            drones: 2,
            background_rate: 1.5e6,
            seed: 11,
            threads: vec![1, 2],
            methods: vec![RpmMethod::Paper, RpmMethod::Refined],
            repeats: 3,
        }
    }
}

/// A generated bench input.
pub struct BenchInput {
    pub scene: Scene,
    pub events: EventBatch,
    pub annotations: Annotations,
    pub config: RpmConfig,
}

impl BenchInput {
    pub fn generate(o: &BenchOptions) -> BenchInput {
        let sensor = SensorConfig { noise_rate: o.background_rate, ..SensorConfig::default() };
        let cfg = SceneConfig { duration_s: o.seconds, drones: o.drones, sensor, ..SceneConfig::default() };
        let scene = Scene::new(cfg, o.seed);
        let events = scene.events(0, scene.duration_us() + 1);
        let annotations = scene_annotations(&scene);
        let config = scene_config(&scene, &RpmConfig::default());
        BenchInput { scene, events, annotations, config }
    }

    /// One timed pass; returns (seconds, events assigned to jobs).
    pub fn run_once(&self, method: RpmMethod) -> Result<(f64, u64)> {
        let mut src = VecSource::new(self.scene.config.geometry, self.events.clone(), vec![]);
        let t0 = Instant::now();
        let (rows, stats) = estimate_sequence_with(&mut src, &self.annotations, &self.config, method, &mut |_| {})?;
        let dt = t0.elapsed().as_secs_f64();
        if rows.len() != self.annotations.frame_count() {
            return Err(Error::Runtime("bench: a job lost its row".into()));
        }
        Ok((dt, stats.events_assigned))
    }
}

/// One measured setting.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchFigure {
    pub method: RpmMethod,
    pub threads: usize,
    pub events: u64,
    pub jobs: usize,
    /// Event copies made into jobs (windows overlap ≈ 3.8×).
    pub assigned: u64,
    /// Best wall time of the repeats.
    pub seconds: f64,
    pub events_per_s: f64,
}

/// Generate the input and time every (method, threads) setting in a local rayon pool.
pub fn run(o: &BenchOptions) -> Result<Vec<BenchFigure>> {
    let input = BenchInput::generate(o);
    let mut out = Vec::new();
    for &method in &o.methods {
        for &threads in &o.threads {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.max(1))
                .build()
                .map_err(|e| Error::Runtime(format!("bench: thread pool: {e}")))?;
            let mut best = f64::INFINITY;
            let mut assigned = 0;
            for _ in 0..o.repeats.max(1) {
                let (dt, a) = pool.install(|| input.run_once(method))?;
                best = best.min(dt);
                assigned = a;
            }
            let events = input.events.len() as u64;
            out.push(BenchFigure {
                method,
                threads,
                events,
                jobs: input.annotations.frame_count(),
                assigned,
                seconds: best,
                events_per_s: events as f64 / best,
            });
        }
    }
    Ok(out)
}
