//! The RPM stages alone (batches built beforehand, not timed) on the CPU and on the GPU, over
//! the same batches in the same run, for `rotorcast bench` and `benches/gpu.rs`. The GPU's
//! time is split into upload, compute and readback (host clock around each wait); the rows of
//! both paths are compared, so a bench run is also a bit-exactness check.

use super::rpm::BenchInput;
use crate::error::{Error, Result};
use crate::events::VecSource;
use crate::gpu::stages::{GpuStages, GpuTimings};
use crate::rpm::{BatchStages, CpuStages, JobBatch, RpmMethod};
use std::time::Instant;

/// Every job batch of the bench input, as the job builder hands them out to `stages` (at the
/// batch size they ask for, the configuration's otherwise).
pub fn build_batches(input: &BenchInput, stages: &dyn BatchStages) -> Result<Vec<JobBatch>> {
    let mut src = VecSource::new(input.scene.config.geometry, input.events.clone(), vec![]);
    crate::rpm::job_batches(
        &mut src,
        &input.annotations,
        &crate::rpm::sized_config(stages, &input.config),
    )
}

/// One measured setting of the stages alone.
#[derive(Clone, Debug)]
pub struct StageFigure {
    pub method: RpmMethod,
    /// File events of the sequence the batches came from, and the event copies in the jobs.
    pub events: u64,
    pub assigned: u64,
    pub jobs: usize,
    pub batches: usize,
    /// Best wall time of the CPU stages (all threads of the current pool).
    pub cpu_seconds: f64,
    /// Best wall time of the GPU stages, and that run's phase split.
    pub gpu_seconds: f64,
    pub gpu: GpuTimings,
    /// One more run with every kernel waited for and timed apart (slower in all).
    pub profiled: GpuTimings,
}

/// Time the stages of every batch on the CPU and on the GPU (best of `repeats`), and check
/// that both give the same rows.
pub fn run(
    input: &BenchInput,
    batches: &[JobBatch],
    gpu: &GpuStages,
    method: RpmMethod,
    repeats: usize,
) -> Result<StageFigure> {
    let time = |stages: &dyn BatchStages| -> Result<(f64, Vec<crate::rpm::RpmEstimate>)> {
        let t = Instant::now();
        let mut rows = Vec::new();
        for b in batches {
            rows.extend(stages.process(b, &input.config, method)?);
        }
        Ok((t.elapsed().as_secs_f64(), rows))
    };
    let (mut cpu_best, mut gpu_best, mut split) =
        (f64::INFINITY, f64::INFINITY, GpuTimings::default());
    let mut reference = None;
    for _ in 0..repeats.max(1) {
        let (dt, rows) = time(&CpuStages)?;
        cpu_best = cpu_best.min(dt);
        reference.get_or_insert(rows);
        gpu.reset_timings();
        let (dt, rows) = time(gpu)?;
        if Some(&rows) != reference.as_ref() {
            return Err(Error::Runtime(format!(
                "bench: GPU rows differ from CPU rows on {}",
                gpu.adapter()
            )));
        }
        if dt < gpu_best {
            (gpu_best, split) = (dt, gpu.timings());
        }
    }
    gpu.reset_timings();
    gpu.set_profile(true);
    let profiled = time(gpu);
    gpu.set_profile(false);
    if Some(&profiled?.1) != reference.as_ref() {
        return Err(Error::Runtime(format!(
            "bench: profiled GPU rows differ from CPU rows on {}",
            gpu.adapter()
        )));
    }
    let profiled = gpu.timings();
    Ok(StageFigure {
        method,
        events: input.events.len() as u64,
        assigned: batches.iter().flat_map(|b| &b.jobs).map(|d| d.event_count as u64).sum(),
        jobs: batches.iter().map(JobBatch::len).sum(),
        batches: batches.len(),
        cpu_seconds: cpu_best,
        gpu_seconds: gpu_best,
        gpu: split,
        profiled,
    })
}
