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

/// A bench input's job batches and the event copies the host made to build them (candidate
/// slots of the jobs it took, kept events copied into streams for ranged jobs).
pub struct BuiltBatches {
    pub batches: Vec<JobBatch>,
    pub host_copies: u64,
}

/// Every job batch of the bench input, as the job builder hands them out to `stages` (at the
/// batch size they ask for, the configuration's otherwise), with ranged jobs when `ranges` is
/// set and the stages take them; without, every job taken on the host (the CPU's layout).
pub fn build_batches(
    input: &BenchInput,
    stages: &dyn BatchStages,
    ranges: bool,
) -> Result<BuiltBatches> {
    let mut src = VecSource::new(input.scene.config.geometry, input.events.clone(), vec![]);
    let (batches, stats) =
        crate::rpm::job_batches_for(stages, &mut src, &input.annotations, &input.config, ranges)?;
    Ok(BuiltBatches { batches, host_copies: stats.kept_copied + stats.slots_taken })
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
    /// The same over the CPU's batches (every job taken on the host), when the GPU's are
    /// ranged: the layout before ranges, in the same run.
    pub host_taken: Option<(f64, GpuTimings)>,
    /// Event copies the host made to build the GPU's batches and the CPU's.
    pub host_copies: u64,
    pub host_copies_host_taken: u64,
    /// One more run with every kernel waited for and timed apart (slower in all).
    pub profiled: GpuTimings,
}

/// Time the stages on the CPU over `cpu_batches` and on the GPU over `gpu_batches` (the same
/// jobs; the GPU's may be ranged, and then the GPU also runs the CPU's), best of `repeats`,
/// and check that every run gives the same rows.
pub fn run(
    input: &BenchInput,
    cpu_built: &BuiltBatches,
    gpu_built: &BuiltBatches,
    gpu: &GpuStages,
    method: RpmMethod,
    repeats: usize,
) -> Result<StageFigure> {
    let (cpu_batches, gpu_batches) = (&cpu_built.batches[..], &gpu_built.batches[..]);
    // As `rpm` runs them: each batch is queued before the one before it is read back and
    // finished, so the device runs one while the host finishes the other.
    let cfg = &input.config;
    let time_on = |stages: &dyn BatchStages,
                   batches: &[JobBatch]|
     -> Result<(f64, Vec<crate::rpm::RpmEstimate>)> {
        let t = Instant::now();
        let mut rows = Vec::new();
        let mut started = match batches.first() {
            Some(b) => stages.start(b, cfg, method)?,
            None => None,
        };
        for (i, b) in batches.iter().enumerate() {
            let next = match batches.get(i + 1) {
                Some(n) => stages.start(n, cfg, method)?,
                None => None,
            };
            rows.extend(stages.finish(b, started, cfg, method)?);
            started = next;
        }
        Ok((t.elapsed().as_secs_f64(), rows))
    };
    // Profiling waits for each kernel, so batches run one at a time.
    let time_profiled = |stages: &dyn BatchStages| -> Result<Vec<crate::rpm::RpmEstimate>> {
        let mut rows = Vec::new();
        for b in gpu_batches {
            rows.extend(stages.process(b, cfg, method)?);
        }
        Ok(rows)
    };
    let ranged = gpu_batches.iter().any(JobBatch::has_ranges);
    let mut host_taken: Option<(f64, GpuTimings)> = None;
    let (mut cpu_best, mut gpu_best, mut split) =
        (f64::INFINITY, f64::INFINITY, GpuTimings::default());
    let mut reference = None;
    for _ in 0..repeats.max(1) {
        let (dt, rows) = time_on(&CpuStages, cpu_batches)?;
        cpu_best = cpu_best.min(dt);
        reference.get_or_insert(rows);
        gpu.reset_timings();
        let (dt, rows) = time_on(gpu, gpu_batches)?;
        if Some(&rows) != reference.as_ref() {
            return Err(Error::Runtime(format!(
                "bench: GPU rows differ from CPU rows on {}",
                gpu.adapter()
            )));
        }
        if dt < gpu_best {
            (gpu_best, split) = (dt, gpu.timings());
        }
        if ranged {
            gpu.reset_timings();
            let (dt, rows) = time_on(gpu, cpu_batches)?;
            if Some(&rows) != reference.as_ref() {
                return Err(Error::Runtime(format!(
                    "bench: GPU rows (jobs taken on the host) differ from CPU rows on {}",
                    gpu.adapter()
                )));
            }
            if host_taken.is_none_or(|(best, _)| dt < best) {
                host_taken = Some((dt, gpu.timings()));
            }
        }
    }
    gpu.reset_timings();
    gpu.set_profile(true);
    let profiled = time_profiled(gpu);
    gpu.set_profile(false);
    if Some(&profiled?) != reference.as_ref() {
        return Err(Error::Runtime(format!(
            "bench: profiled GPU rows differ from CPU rows on {}",
            gpu.adapter()
        )));
    }
    let profiled = gpu.timings();
    Ok(StageFigure {
        method,
        events: input.events.len() as u64,
        assigned: cpu_batches.iter().flat_map(|b| &b.jobs).map(|d| d.event_count as u64).sum(),
        jobs: gpu_batches.iter().map(JobBatch::len).sum(),
        batches: gpu_batches.len(),
        host_taken,
        host_copies: gpu_built.host_copies,
        host_copies_host_taken: cpu_built.host_copies,
        cpu_seconds: cpu_best,
        gpu_seconds: gpu_best,
        gpu: split,
        profiled,
    })
}
