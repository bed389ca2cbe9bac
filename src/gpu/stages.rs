//! The RPM stages of a job batch on the GPU: upload once, run every stage kernel over every job
//! of the batch, read back the integer results, and finish each job on the CPU with the same
//! code as the CPU path ([`rpm::finish_job`]).
//!
//! Batches larger than the device's limits (largest storage binding: 128 MiB on lavapipe;
//! 65 535 workgroups per dimension) are split into groups of whole jobs. A single job that
//! alone exceeds a limit (a full-sensor box with tens of millions of events in its window) is
//! run by the CPU stages, which give the same row; [`GpuTimings::cpu_fallback_jobs`] counts them.
//!
//! Per group: one submission uploads the job table and the events, one runs the stages
//! (`freq_map`, `pixel_offsets`, `pixel_scatter`, `threshold`, `period_hist`, and for the
//! refined method a second `threshold` and `burst_intervals`), one copies the results into a
//! staging buffer that is mapped and read. With `--per-rotor` the rotor labels (k-means on the
//! CPU, from the read-back map) go up and `rotor_hist` runs in a second round. The host clock
//! around each wait gives the upload / compute / readback split of [`GpuTimings`].

use super::buffers::{padded, Slot};
use super::device::{describe, GpuDevice, Need};
use super::shaders::{self, Stage};
use crate::error::{Error, Result};
use crate::rpm::cpu::Threshold;
use crate::rpm::refined::Interval;
use crate::rpm::rotors::{RotorSplit, NONE};
use crate::rpm::{
    self, BatchStages, JobBatch, JobDesc, JobEvent, JobScratch, RpmConfig, RpmEstimate, RpmMethod,
    StageOutputs, StageParams,
};
use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// `shaders/common.wgsl`'s `Batch`: the stage parameters plus this dispatch's sizes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct BatchUniform {
    window_start: u32,
    span: u32,
    bins: u32,
    bin_us: u32,
    percentile: u32,
    min_samples: u32,
    n_jobs: u32,
    n_events: u32,
    map_len: u32,
    chunk_base: u32,
    _pad: [u32; 2],
}

/// `shaders/common.wgsl`'s bounds on one invocation's loops (see there).
const SCATTER_CHUNKS: u32 = 128;
/// Jobs with more cells run on the CPU: `threshold` and `pixel_offsets` loop over a job's
/// cells 256 at a time, which stays far inside a software adapter's loop bound up to here
/// (a whole 1280 × 800 sensor is 1 024 000 cells).
pub const MAX_JOB_CELLS: usize = 1 << 20;
/// Bytes between the per-dispatch uniforms of `pixel_scatter` (the largest uniform-offset
/// alignment a device may ask for).
const UNIFORM_STRIDE: u64 = 256;

/// Host time spent per phase, summed over groups, and what ran.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpuTimings {
    pub upload: Duration,
    pub compute: Duration,
    pub readback: Duration,
    /// Groups dispatched (a batch is one group unless it exceeds the device's limits).
    pub groups: u64,
    pub jobs: u64,
    pub events: u64,
    /// Jobs too large for the device, run by the CPU stages instead.
    pub cpu_fallback_jobs: u64,
    /// Per kernel ([`Kernel`] order), only with [`GpuStages::set_profile`].
    pub kernels: [Duration; Kernel::ALL.len()],
}

/// The kernels, for the per-kernel split of [`GpuTimings::kernels`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    FreqMap,
    PixelOffsets,
    PixelScatter,
    Threshold,
    PeriodHist,
    BurstIntervals,
}

impl Kernel {
    pub const ALL: [Kernel; 6] = [Kernel::FreqMap, Kernel::PixelOffsets, Kernel::PixelScatter, Kernel::Threshold, Kernel::PeriodHist, Kernel::BurstIntervals];

    /// The entry point's name in `shaders/`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::FreqMap => "freq_map",
            Kernel::PixelOffsets => "pixel_offsets",
            Kernel::PixelScatter => "pixel_scatter",
            Kernel::Threshold => "threshold",
            Kernel::PeriodHist => "period_hist",
            Kernel::BurstIntervals => "burst_intervals",
        }
    }
}

impl GpuTimings {
    pub fn total(&self) -> Duration {
        self.upload + self.compute + self.readback
    }
}

/// Everything one group's stages produce, in the group's layout (for the finishing step, and
/// for the tests that compare each stage with its CPU mirror).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroupOutputs {
    /// Per job `[|A|, τ, |P|, ΣF]`.
    pub thr: Vec<[u32; 4]>,
    /// Per job `bins` cells.
    pub hist: Vec<u32>,
    /// `F` over the group's map cells, when read back.
    pub map: Option<Vec<u32>>,
    /// Cell offsets `[start | end]` (2 × map cells) and the sorted events, when read back.
    pub offsets: Option<Vec<u32>>,
    pub sorted: Option<Vec<[u32; 2]>>,
    /// The refined threshold and each job's burst intervals (in the CPU walk's order).
    pub thr_refined: Option<Vec<[u32; 4]>>,
    pub intervals: Option<Vec<Vec<Interval>>>,
    /// Per (job, rotor) histograms, rotors of job `k` from `rotor_base[k]`, when labels were given.
    pub rotor_hist: Option<Vec<u32>>,
    /// Per job: non-zero when a cell had more events than one invocation may walk; such a
    /// job's outputs are incomplete and the host runs it on the CPU.
    pub too_long: Vec<u32>,
}

/// What a group reads back besides `τ` and `H`.
#[derive(Clone, Copy, Debug, Default)]
struct Want {
    map: bool,
    sorted: bool,
    /// The refined method's percentile: a second threshold and the burst intervals.
    refined: Option<u32>,
}

struct Pipelines {
    freq_map: wgpu::ComputePipeline,
    pixel_offsets: wgpu::ComputePipeline,
    pixel_scatter: wgpu::ComputePipeline,
    threshold: wgpu::ComputePipeline,
    period_hist: wgpu::ComputePipeline,
    rotor_hist: wgpu::ComputePipeline,
    burst_intervals: wgpu::ComputePipeline,
}

struct Pool {
    uniform_a: Slot,
    uniform_b: Slot,
    uniform_scatter: Slot,
    too_long: Slot,
    jobs: Slot,
    events: Slot,
    freq: Slot,
    offsets: Slot,
    sorted: Slot,
    thr_a: Slot,
    thr_b: Slot,
    hist: Slot,
    icount: Slot,
    intervals: Slot,
    labels: Slot,
    rotor_base: Slot,
    rotor_hist: Slot,
    staging: Slot,
}

impl Pool {
    fn new() -> Self {
        use wgpu::BufferUsages as U;
        let input = U::STORAGE | U::COPY_DST;
        let output = U::STORAGE | U::COPY_SRC | U::COPY_DST;
        Pool {
            uniform_a: Slot::new("batch (paper)", U::UNIFORM | U::COPY_DST),
            uniform_b: Slot::new("batch (refined)", U::UNIFORM | U::COPY_DST),
            uniform_scatter: Slot::new("batch (scatter windows)", U::UNIFORM | U::COPY_DST),
            too_long: Slot::new("too-long flags", output),
            jobs: Slot::new("jobs", input),
            events: Slot::new("events", input),
            freq: Slot::new("freq", output),
            offsets: Slot::new("offsets", output),
            sorted: Slot::new("sorted", output),
            thr_a: Slot::new("thr (paper)", output),
            thr_b: Slot::new("thr (refined)", output),
            hist: Slot::new("hist", output),
            icount: Slot::new("interval counts", output),
            intervals: Slot::new("intervals", output),
            labels: Slot::new("rotor labels", input),
            rotor_base: Slot::new("rotor base", input),
            rotor_hist: Slot::new("rotor hist", output),
            staging: Slot::new("staging", U::MAP_READ | U::COPY_DST),
        }
    }
}

/// The GPU stages on one device; shared across threads (buffers behind a lock).
pub struct GpuStages {
    dev: GpuDevice,
    pipes: Pipelines,
    pool: Mutex<Pool>,
    timings: Mutex<GpuTimings>,
    /// A smaller largest-binding size than the device's (tests of batch splitting).
    binding_limit: Option<u64>,
    /// Wait after every kernel and time it (bench).
    profile: std::sync::atomic::AtomicBool,
}

fn pipeline(
    device: &wgpu::Device,
    stage: &Stage,
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    let label = format!("{} ({entry})", stage.file);
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(&label),
        layout: None,
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// A group's buffers by binding number: every shader in `shaders/` uses one numbering
/// (0 batch, 1 jobs, 2 events, 3 freq, 5 offsets, 6 sorted, 7 thr, 8 hist, 9 labels,
/// 10 rotor base, 11 interval counts, 12 intervals, 13 too-long flags), so each pipeline's bind
/// group is that table restricted to the numbers it uses.
#[derive(Clone, Copy, Default)]
struct Table<'a>([Option<(&'a wgpu::Buffer, u64, u64)>; 14]);

impl<'a> Table<'a> {
    /// Binding `n`: the first `bytes` of `buffer`.
    fn with(self, n: usize, buffer: &'a wgpu::Buffer, bytes: u64) -> Self {
        self.at(n, buffer, 0, bytes)
    }

    /// Binding `n`: `bytes` of `buffer` from `offset`.
    fn at(mut self, n: usize, buffer: &'a wgpu::Buffer, offset: u64, bytes: u64) -> Self {
        self.0[n] = Some((buffer, offset, bytes));
        self
    }
}

fn u32s(n: usize) -> u64 {
    4 * n as u64
}

impl GpuStages {
    /// Open an adapter that `need` accepts and build the pipelines; `Ok(None)` when none exists.
    pub fn open(need: Need) -> Result<Option<GpuStages>> {
        let Some(dev) = GpuDevice::open(need)? else {
            return Ok(None);
        };
        GpuStages::on(dev).map(Some)
    }

    /// Build the pipelines on an open device.
    pub fn on(dev: GpuDevice) -> Result<GpuStages> {
        let scope = dev.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = |s: &Stage| {
            dev.device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(s.file),
                    source: wgpu::ShaderSource::Wgsl(s.full_source().into()),
                })
        };
        let (fm, ps, th, ph, bi) = (
            module(&shaders::FREQ_MAP),
            module(&shaders::PIXEL_SORT),
            module(&shaders::THRESHOLD),
            module(&shaders::PERIOD_HIST),
            module(&shaders::BURST_INTERVALS),
        );
        let d = &dev.device;
        let pipes = Pipelines {
            freq_map: pipeline(d, &shaders::FREQ_MAP, &fm, "freq_map"),
            pixel_offsets: pipeline(d, &shaders::PIXEL_SORT, &ps, "pixel_offsets"),
            pixel_scatter: pipeline(d, &shaders::PIXEL_SORT, &ps, "pixel_scatter"),
            threshold: pipeline(d, &shaders::THRESHOLD, &th, "threshold"),
            period_hist: pipeline(d, &shaders::PERIOD_HIST, &ph, "period_hist"),
            rotor_hist: pipeline(d, &shaders::PERIOD_HIST, &ph, "rotor_hist"),
            burst_intervals: pipeline(d, &shaders::BURST_INTERVALS, &bi, "burst_intervals"),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Runtime(format!(
                "gpu: building the pipelines on {}: {e}",
                describe(&dev.info)
            )));
        }
        Ok(GpuStages {
            dev,
            pipes,
            pool: Mutex::new(Pool::new()),
            timings: Mutex::new(GpuTimings::default()),
            binding_limit: None,
            profile: std::sync::atomic::AtomicBool::new(false),
        })
    }

    /// `NAME (BACKEND, DEVICE TYPE)` of the adapter.
    pub fn adapter(&self) -> String {
        describe(&self.dev.info)
    }

    pub fn info(&self) -> &wgpu::AdapterInfo {
        &self.dev.info
    }

    /// Phase times and counts since the last [`GpuStages::reset_timings`].
    pub fn timings(&self) -> GpuTimings {
        self.timings.lock().map(|t| *t).unwrap_or_default()
    }

    pub fn reset_timings(&self) {
        if let Ok(mut t) = self.timings.lock() {
            *t = GpuTimings::default();
        }
    }

    fn add_timings(&self, f: impl FnOnce(&mut GpuTimings)) {
        if let Ok(mut t) = self.timings.lock() {
            f(&mut t);
        }
    }

    fn binding_cap(&self) -> u64 {
        let device = self.dev.limits.max_storage_buffer_binding_size.min(self.dev.limits.max_buffer_size);
        self.binding_limit.map_or(device, |l| l.min(device))
    }

    /// Time every kernel apart (one submission and wait each) into [`GpuTimings::kernels`].
    pub fn set_profile(&self, on: bool) {
        self.profile.store(on, std::sync::atomic::Ordering::Relaxed);
    }

    /// Split batches as if the device's largest storage binding were `bytes` (at most the
    /// device's own): how the tests exercise groups and the CPU fallback on any adapter.
    pub fn with_binding_limit(mut self, bytes: u64) -> Self {
        self.binding_limit = Some(bytes);
        self
    }

    /// The end of the largest group of whole jobs from `first` that fits the device's limits
    /// (`first` itself when job `first` alone does not fit).
    fn group_end(
        &self,
        batch: &JobBatch,
        first: usize,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> usize {
        let cap = self.binding_cap();
        let max_jobs = self.dev.limits.max_compute_workgroups_per_dimension as usize;
        let event_bytes: u64 = if method == RpmMethod::Refined { 16 } else { 8 };
        let bins = batch.params.bins as u64;
        let rotors = if cfg.per_rotor {
            cfg.rotors.clamp(1, 254) as u64
        } else {
            1
        };
        let (mut cells, mut end) = (0u64, first);
        while end < batch.len() && end - first < max_jobs {
            let d = &batch.jobs[end];
            if d.pixels() > MAX_JOB_CELLS {
                break;
            }
            // A group uploads its jobs' slots from the first job's to the last job's end, the
            // gaps between jobs' events included (see `rpm::jobs`).
            let e = (d.event_offset + d.event_count - batch.jobs[first].event_offset) as u64;
            let c = cells + d.pixels() as u64;
            let jobs = (end - first + 1) as u64;
            // What one readback copies into the staging buffer: τ, H and flags per job, the
            // map, and the refined method's thresholds, counts and intervals.
            let staging = jobs * (16 + 4 * bins + 4) + 4 * c + if method == RpmMethod::Refined { jobs * 20 + 16 * e } else { 0 } + 6 * 256;
            let fits = e * event_bytes <= cap
                && c * 8 <= cap
                && jobs * bins * 4 * rotors <= cap
                && jobs * 32 <= cap
                && staging <= self.dev.limits.max_buffer_size;
            if !fits {
                break;
            }
            (cells, end) = (c, end + 1);
        }
        end
    }

    /// A bind group of `pipe` with the bindings `numbers` taken from `table`. A number the
    /// table lacks is left out, and wgpu's validation (inside the batch's error scope) reports it.
    fn bind(&self, pipe: &wgpu::ComputePipeline, table: &Table, numbers: &[u32]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = numbers
            .iter()
            .filter_map(|&n| {
                let (buffer, offset, bytes) = table.0.get(n as usize).copied().flatten()?;
                let size = std::num::NonZeroU64::new(padded(bytes));
                Some(wgpu::BindGroupEntry { binding: n, resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer, offset, size }) })
            })
            .collect();
        self.dev.device.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout: &pipe.get_bind_group_layout(0), entries: &entries })
    }

    /// Run `f` inside validation and out-of-memory error scopes; a captured error is returned
    /// as a runtime error naming the adapter, and so is a lost device.
    fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let oom = self
            .dev
            .device
            .push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self
            .dev
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let errors = [
            pollster::block_on(validation.pop()),
            pollster::block_on(oom.pop()),
        ];
        if let Some(e) = errors.into_iter().flatten().next() {
            return Err(Error::Runtime(format!(
                "gpu: {what} on {}: {e}",
                describe(&self.dev.info)
            )));
        }
        self.dev.check_lost()?;
        out
    }

    fn wait_timed(&self) -> Result<Duration> {
        let t = Instant::now();
        self.dev.wait()?;
        Ok(t.elapsed())
    }

    /// Copy `parts` (buffer, bytes) into the staging buffer, map it and return each as `u32`s.
    fn read_back(
        &self,
        staging: &mut Slot,
        parts: &[(&wgpu::Buffer, u64)],
    ) -> Result<(Vec<Vec<u32>>, Duration)> {
        let t = Instant::now();
        let align = |b: u64| b.div_ceil(256) * 256;
        let total: u64 = parts.iter().map(|&(_, b)| align(b)).sum();
        let staging = staging.get(&self.dev.device, total, self.dev.limits.max_buffer_size);
        let mut enc = self.dev.device.create_command_encoder(&Default::default());
        let mut at = 0;
        for &(buf, bytes) in parts {
            if bytes > 0 {
                enc.copy_buffer_to_buffer(buf, 0, staging, at, bytes);
            }
            at += align(bytes);
        }
        self.dev.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        let slice = staging.slice(..padded(total));
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.dev.wait()?;
        rx.recv()
            .map_err(|_| Error::Runtime("gpu: the read-back mapping never completed".into()))?
            .map_err(|e| {
                Error::Runtime(format!(
                    "gpu: mapping the read-back buffer on {}: {e}",
                    describe(&self.dev.info)
                ))
            })?;
        let mut out = Vec::with_capacity(parts.len());
        {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Runtime(format!("gpu: reading the mapped buffer: {e}")))?;
            let mut at = 0usize;
            for &(_, bytes) in parts {
                out.push(bytemuck::pod_collect_to_vec::<u8, u32>(
                    &view[at..at + bytes as usize],
                ));
                at += align(bytes) as usize;
            }
        }
        staging.unmap();
        Ok((out, t.elapsed()))
    }

    /// Upload a group, run its stages, read back what `want` asks for.
    fn pass_stages(
        &self,
        pool: &mut Pool,
        jobs: &[JobDesc],
        events: &[JobEvent],
        params: &StageParams,
        want: Want,
    ) -> Result<GroupOutputs> {
        let (device, queue) = (&self.dev.device, &self.dev.queue);
        let cap = self.binding_cap();
        let n_jobs = jobs.len();
        let map_len = jobs
            .last()
            .map_or(0, |d| d.map_offset as usize + d.pixels());
        let bins = params.bins as usize;
        let uniform = |percentile| BatchUniform {
            window_start: params.window_start,
            span: params.span,
            bins: params.bins,
            bin_us: params.bin_us,
            percentile,
            min_samples: params.min_samples,
            n_jobs: n_jobs as u32,
            n_events: events.len() as u32,
            map_len: map_len as u32,
            chunk_base: 0,
            _pad: [0; 2],
        };
        // `pixel_scatter` places SCATTER_CHUNKS chunks of 256 events of every job per dispatch.
        let chunks = jobs
            .iter()
            .map(|d| d.event_count.div_ceil(256))
            .max()
            .unwrap_or(0);
        let windows = chunks.div_ceil(SCATTER_CHUNKS).max(1) as u64;
        let (map_b, off_b, ev_b) = (u32s(map_len), u32s(2 * map_len), 8 * events.len() as u64);
        let (thr_b, hist_b) = (16 * n_jobs as u64, u32s(n_jobs * bins));
        let ua = pool.uniform_a.get(device, 48, cap);
        let ub = pool.uniform_b.get(device, 48, cap);
        let jobs_buf = pool.jobs.get(device, 32 * n_jobs as u64, cap);
        let ev_buf = pool.events.get(device, ev_b, cap);
        let freq = pool.freq.get(device, map_b, cap);
        let offsets = pool.offsets.get(device, off_b, cap);
        let sorted = pool.sorted.get(device, ev_b, cap);
        let thr_a = pool.thr_a.get(device, thr_b, cap);
        let thr_r = pool.thr_b.get(device, thr_b, cap);
        let hist = pool.hist.get(device, hist_b, cap);
        let icount = pool.icount.get(device, u32s(n_jobs), cap);
        let too_long = pool.too_long.get(device, u32s(n_jobs), cap);
        let us = pool
            .uniform_scatter
            .get(device, windows * UNIFORM_STRIDE, cap);
        let iv_b = if want.refined.is_some() {
            16 * events.len() as u64
        } else {
            0
        };
        let intervals = pool.intervals.get(device, iv_b, cap);

        let upload = {
            queue.write_buffer(ua, 0, bytemuck::bytes_of(&uniform(params.percentile)));
            queue.write_buffer(
                ub,
                0,
                bytemuck::bytes_of(&uniform(want.refined.unwrap_or(params.percentile))),
            );
            for w in 0..windows {
                let u = BatchUniform {
                    chunk_base: w as u32 * SCATTER_CHUNKS,
                    ..uniform(params.percentile)
                };
                queue.write_buffer(us, w * UNIFORM_STRIDE, bytemuck::bytes_of(&u));
            }
            queue.write_buffer(jobs_buf, 0, bytemuck::cast_slice(jobs));
            if !events.is_empty() {
                queue.write_buffer(ev_buf, 0, bytemuck::cast_slice(events));
            }
            queue.submit([]);
            self.wait_timed()?
        };

        let compute = {
            let p = &self.pipes;
            let t = Table::default()
                .with(0, ua, 48)
                .with(1, jobs_buf, 32 * n_jobs as u64)
                .with(2, ev_buf, ev_b)
                .with(3, freq, map_b)
                .with(5, offsets, off_b)
                .with(6, sorted, ev_b)
                .with(7, thr_a, thr_b)
                .with(8, hist, hist_b)
                .with(11, icount, u32s(n_jobs))
                .with(12, intervals, iv_b)
                .with(13, too_long, u32s(n_jobs));
            // The refined method's threshold: its own percentile in, its own τ out.
            let t_refined = t.with(0, ub, 48).with(7, thr_r, thr_b);
            let g_freq = self.bind(&p.freq_map, &t, &[0, 1, 2, 3, 5]);
            let g_offsets = self.bind(&p.pixel_offsets, &t, &[0, 1, 5]);
            let g_scatter: Vec<wgpu::BindGroup> = (0..windows)
                .map(|w| self.bind(&p.pixel_scatter, &t.at(0, us, w * UNIFORM_STRIDE, 48), &[0, 1, 2, 5, 6]))
                .collect();
            let g_thr_a = self.bind(&p.threshold, &t, &[0, 1, 3, 7]);
            let g_hist = self.bind(&p.period_hist, &t, &[0, 1, 3, 5, 6, 7, 8, 13]);
            let refined = want.refined.map(|_| {
                (
                    self.bind(&p.threshold, &t_refined, &[0, 1, 3, 7]),
                    self.bind(&p.burst_intervals, &t_refined, &[0, 1, 3, 5, 6, 7, 11, 12, 13]),
                )
            });
            let mut enc = device.create_command_encoder(&Default::default());
            enc.clear_buffer(freq, 0, Some(padded(map_b)));
            enc.clear_buffer(offsets, 0, Some(padded(off_b)));
            enc.clear_buffer(hist, 0, Some(padded(hist_b)));
            enc.clear_buffer(icount, 0, Some(padded(u32s(n_jobs))));
            enc.clear_buffer(too_long, 0, Some(padded(u32s(n_jobs))));
            let per_job = (n_jobs as u32, 1);
            let mut steps: Vec<(Kernel, &wgpu::ComputePipeline, &wgpu::BindGroup, (u32, u32))> = vec![
                (Kernel::FreqMap, &p.freq_map, &g_freq, grid(events.len())),
                (Kernel::PixelOffsets, &p.pixel_offsets, &g_offsets, per_job),
            ];
            steps.extend(g_scatter.iter().map(|g| (Kernel::PixelScatter, &p.pixel_scatter, g, per_job)));
            steps.push((Kernel::Threshold, &p.threshold, &g_thr_a, per_job));
            steps.push((Kernel::PeriodHist, &p.period_hist, &g_hist, grid(map_len)));
            if let Some((g_thr_b, g_bursts)) = &refined {
                steps.push((Kernel::Threshold, &p.threshold, g_thr_b, per_job));
                steps.push((Kernel::BurstIntervals, &p.burst_intervals, g_bursts, grid(map_len)));
            }
            let record = |enc: &mut wgpu::CommandEncoder, steps: &[(Kernel, &wgpu::ComputePipeline, &wgpu::BindGroup, (u32, u32))]| {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("rpm stages"), timestamp_writes: None });
                for &(_, pipe, group, (x, y)) in steps {
                    if x > 0 {
                        pass.set_pipeline(pipe);
                        pass.set_bind_group(0, group, &[]);
                        pass.dispatch_workgroups(x, y, 1);
                    }
                }
            };
            if self.profile.load(std::sync::atomic::Ordering::Relaxed) {
                // One submission per kernel, each waited for: slower, but says where time goes.
                queue.submit([enc.finish()]);
                let mut total = self.wait_timed()?;
                for step in &steps {
                    let mut enc = device.create_command_encoder(&Default::default());
                    record(&mut enc, std::slice::from_ref(step));
                    queue.submit([enc.finish()]);
                    let dt = self.wait_timed()?;
                    total += dt;
                    self.add_timings(|t| t.kernels[step.0 as usize] += dt);
                }
                total
            } else {
                record(&mut enc, &steps);
                queue.submit([enc.finish()]);
                self.wait_timed()?
            }
        };

        let mut parts: Vec<(&wgpu::Buffer, u64)> =
            vec![(thr_a, thr_b), (hist, hist_b), (too_long, u32s(n_jobs))];
        if want.map {
            parts.push((freq, map_b));
        }
        if want.sorted {
            parts.extend([(offsets, off_b), (sorted, ev_b)]);
        }
        if want.refined.is_some() {
            parts.extend([(thr_r, thr_b), (icount, u32s(n_jobs)), (intervals, iv_b)]);
        }
        let (mut got, readback) = self.read_back(&mut pool.staging, &parts)?;
        self.add_timings(|t| {
            t.upload += upload;
            t.compute += compute;
            t.readback += readback;
            t.groups += 1;
            t.jobs += n_jobs as u64;
            t.events += events.len() as u64;
        });
        let mut next = got.drain(..);
        let mut take = || next.next().unwrap_or_default();
        let quads = |v: Vec<u32>| {
            v.chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect::<Vec<_>>()
        };
        let mut out = GroupOutputs {
            thr: quads(take()),
            hist: take(),
            too_long: take(),
            ..Default::default()
        };
        if want.map {
            out.map = Some(take());
        }
        if want.sorted {
            out.offsets = Some(take());
            out.sorted = Some(take().chunks_exact(2).map(|c| [c[0], c[1]]).collect());
        }
        if want.refined.is_some() {
            out.thr_refined = Some(quads(take()));
            let counts = take();
            let raw = take();
            out.intervals = Some(
                jobs.iter()
                    .zip(&counts)
                    .map(|(d, &n)| {
                        let at = 4 * d.event_offset as usize;
                        // A job has at most one interval per event: more is a broken readback.
                        let region = (n <= d.event_count).then(|| raw.get(at..at + 4 * n as usize)).flatten();
                        let region = region.ok_or_else(|| Error::Runtime(format!("gpu: read back {n} intervals for a job of {} events", d.event_count)))?;
                        let mut mine: Vec<[u32; 4]> = region
                            .chunks_exact(4)
                            .map(|c| [c[0], c[1], c[2], c[3]])
                            .collect();
                        // The closing OFF's index in the job is the CPU walk's emission order.
                        mine.sort_unstable_by_key(|iv| iv[0]);
                        Ok(mine.iter()
                            .map(|iv| Interval {
                                t: iv[1] as f64 * 0.5,
                                delta: iv[2] as f64 * 0.5,
                                pixel: iv[3],
                            })
                            .collect())
                    })
                    .collect::<Result<Vec<_>>>()?,
            );
        }
        Ok(out)
    }

    /// Per (job, rotor) histograms of a group whose stages just ran (its sorted events and
    /// offsets are still on the device). `labels` covers the group's map cells (255: none).
    #[allow(clippy::too_many_arguments)] // the group's sizes and its rotor layout
    fn pass_rotors(
        &self,
        pool: &mut Pool,
        n_jobs: usize,
        n_events: usize,
        params: &StageParams,
        labels: &[u32],
        rotor_base: &[u32],
        n_rotors: usize,
    ) -> Result<(Vec<u32>, Vec<u32>)> {
        let (device, queue) = (&self.dev.device, &self.dev.queue);
        let cap = self.binding_cap();
        let map_len = labels.len();
        let hist_b = u32s(n_rotors * params.bins as usize);
        let t = Instant::now();
        let lab = pool.labels.get(device, u32s(map_len), cap);
        let base = pool.rotor_base.get(device, u32s(n_jobs), cap);
        let hist = pool.rotor_hist.get(device, hist_b, cap);
        let too_long = pool.too_long.get(device, u32s(n_jobs), cap);
        queue.write_buffer(lab, 0, bytemuck::cast_slice(labels));
        queue.write_buffer(base, 0, bytemuck::cast_slice(rotor_base));
        queue.submit([]);
        self.dev.wait()?;
        let upload = t.elapsed();
        let ua = pool.uniform_a.get(device, 48, cap);
        let jobs_buf = pool.jobs.get(device, 32 * n_jobs as u64, cap);
        let offsets = pool.offsets.get(device, u32s(2 * map_len), cap);
        let ev_b = 8 * n_events as u64;
        let sorted = pool.sorted.get(device, ev_b, cap);
        let table = Table::default()
            .with(0, ua, 48)
            .with(1, jobs_buf, 32 * n_jobs as u64)
            .with(5, offsets, u32s(2 * map_len))
            .with(6, sorted, ev_b)
            .with(8, hist, hist_b)
            .with(9, lab, u32s(map_len))
            .with(10, base, u32s(n_jobs))
            .with(13, too_long, u32s(n_jobs));
        let group = self.bind(&self.pipes.rotor_hist, &table, &[0, 1, 5, 6, 8, 9, 10, 13]);
        let mut enc = device.create_command_encoder(&Default::default());
        enc.clear_buffer(hist, 0, Some(padded(hist_b)));
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rotor hist"),
                timestamp_writes: None,
            });
            let (x, y) = grid(map_len);
            if x > 0 {
                pass.set_pipeline(&self.pipes.rotor_hist);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
        queue.submit([enc.finish()]);
        let compute = self.wait_timed()?;
        // The flags still hold the stage pass's, so this is their union.
        let (mut got, readback) = self.read_back(&mut pool.staging, &[(hist, hist_b), (too_long, u32s(n_jobs))])?;
        self.add_timings(|t| {
            t.upload += upload;
            t.compute += compute;
            t.readback += readback;
        });
        let flags = got.pop().unwrap_or_default();
        Ok((got.pop().unwrap_or_default(), flags))
    }

    /// The group `range` of `batch`, rebased to start at its first job's events and cells.
    fn group_layout(
        batch: &JobBatch,
        range: std::ops::Range<usize>,
    ) -> (Vec<JobDesc>, &[JobEvent]) {
        let first = &batch.jobs[range.start];
        let (e0, m0) = (first.event_offset, first.map_offset);
        let jobs: Vec<JobDesc> = batch.jobs[range.clone()]
            .iter()
            .map(|d| JobDesc {
                event_offset: d.event_offset - e0,
                map_offset: d.map_offset - m0,
                ..*d
            })
            .collect();
        let e_end = jobs
            .last()
            .map_or(0, |d| (d.event_offset + d.event_count) as usize);
        (jobs, &batch.events[e0 as usize..e0 as usize + e_end])
    }

    /// Labels of every cell of a group (255 where none) and each job's first rotor index.
    fn rotor_layout(
        jobs: &[JobDesc],
        splits: &[Option<RotorSplit>],
    ) -> (Vec<u32>, Vec<u32>, usize) {
        let map_len = jobs
            .last()
            .map_or(0, |d| d.map_offset as usize + d.pixels());
        let mut labels = vec![NONE as u32; map_len];
        let mut base = Vec::with_capacity(jobs.len());
        let mut total = 0usize;
        for (d, split) in jobs.iter().zip(splits) {
            base.push(total as u32);
            if let Some(sp) = split {
                let cells = &mut labels[d.map_offset as usize..d.map_offset as usize + d.pixels()];
                for (c, &l) in cells.iter_mut().zip(&sp.labels) {
                    *c = l as u32;
                }
                total += sp.centres.len();
            }
        }
        (labels, base, total)
    }

    fn process_group(
        &self,
        batch: &JobBatch,
        range: std::ops::Range<usize>,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        let (jobs, events) = Self::group_layout(batch, range.clone());
        let want = Want {
            map: rpm::needs_split(cfg, method) || cfg.keep_plots,
            sorted: false,
            refined: (method == RpmMethod::Refined).then_some(cfg.refined.percentile),
        };
        let mut pool = self
            .pool
            .lock()
            .map_err(|_| Error::Runtime("gpu: buffer pool poisoned by an earlier panic".into()))?;
        let out = self.scoped("running the RPM stages", || {
            self.pass_stages(&mut pool, &jobs, events, &batch.params, want)
        })?;
        let thr = |v: [u32; 4]| Threshold {
            active: v[0],
            tau: v[1],
            propeller: v[2],
        };
        let map_of = |d: &JobDesc| {
            out.map
                .as_deref()
                .map(|m| &m[d.map_offset as usize..d.map_offset as usize + d.pixels()])
        };
        let rotor_thr: Vec<Threshold> = match &out.thr_refined {
            Some(r) => r.iter().copied().map(thr).collect(),
            None => out.thr.iter().copied().map(thr).collect(),
        };
        let splits: Vec<Option<RotorSplit>> = jobs
            .par_iter()
            .zip(&rotor_thr)
            .map(|(d, &rt)| map_of(d).and_then(|m| rpm::split_for(m, d.width, rt, cfg, method)))
            .collect();
        let rotor_hist = if cfg.per_rotor {
            let (labels, base, total) = Self::rotor_layout(&jobs, &splits);
            Some(self.scoped("running the rotor histograms", || {
                self.pass_rotors(
                    &mut pool,
                    jobs.len(),
                    events.len(),
                    &batch.params,
                    &labels,
                    &base,
                    total,
                )
            })?)
            .map(|(h, flags)| (h, base, flags))
        } else {
            None
        };
        drop(pool);
        let too_long: Vec<bool> = match &rotor_hist {
            Some((_, _, flags)) => out.too_long.iter().zip(flags).map(|(&a, &b)| a | b != 0).collect(),
            None => out.too_long.iter().map(|&a| a != 0).collect(),
        };
        let bins = batch.params.bins as usize;
        let empty: Vec<Interval> = Vec::new();
        let rows = splits
            .into_par_iter()
            .enumerate()
            .map(|(k, split)| {
                let d = &jobs[k];
                if too_long[k] {
                    // A cell too long for one invocation's walk: the CPU stages give the row.
                    return rpm::process_job(
                        batch,
                        range.start + k,
                        cfg,
                        method,
                        &mut JobScratch::default(),
                    );
                }
                let rotor_hists = rotor_hist
                    .as_ref()
                    .zip(split.as_ref())
                    .map(|((h, base, _), sp)| {
                        let at = base[k] as usize * bins;
                        &h[at..at + sp.centres.len() * bins]
                    });
                let stage = StageOutputs {
                    map: map_of(d),
                    thr: thr(out.thr[k]),
                    window_events: out.thr[k][3],
                    hist: &out.hist[k * bins..(k + 1) * bins],
                    rotor_thr: rotor_thr[k],
                    intervals: out.intervals.as_ref().map_or(&empty, |iv| &iv[k]),
                };
                rpm::finish_job(
                    batch,
                    range.start + k,
                    cfg,
                    method,
                    &stage,
                    split,
                    rotor_hists,
                )
            })
            .collect();
        let fallback = too_long.iter().filter(|&&f| f).count() as u64;
        self.add_timings(|t| t.cpu_fallback_jobs += fallback);
        Ok(rows)
    }

    /// Every stage's raw output for a batch that fits one group, everything read back: what
    /// the tests compare with the CPU mirrors. `refined_percentile` adds the refined
    /// threshold and intervals; `rotor_labels` (one label per cell of each job, 255 for none)
    /// adds the per-rotor histograms.
    pub fn debug_outputs(
        &self,
        batch: &JobBatch,
        refined_percentile: Option<u32>,
        rotor_labels: Option<&[RotorSplit]>,
    ) -> Result<GroupOutputs> {
        if batch.is_empty() {
            return Ok(GroupOutputs::default());
        }
        let cfg = RpmConfig {
            per_rotor: rotor_labels.is_some(),
            ..RpmConfig::default()
        };
        let method = if refined_percentile.is_some() {
            RpmMethod::Refined
        } else {
            RpmMethod::Paper
        };
        if self.group_end(batch, 0, &cfg, method) < batch.len() {
            return Err(Error::Runtime(
                "gpu: debug_outputs needs a batch that fits the device in one group".into(),
            ));
        }
        let (jobs, events) = Self::group_layout(batch, 0..batch.len());
        let want = Want {
            map: true,
            sorted: true,
            refined: refined_percentile,
        };
        let mut pool = self
            .pool
            .lock()
            .map_err(|_| Error::Runtime("gpu: buffer pool poisoned".into()))?;
        let mut out = self.scoped("running the RPM stages", || {
            self.pass_stages(&mut pool, &jobs, events, &batch.params, want)
        })?;
        if let Some(splits) = rotor_labels {
            let splits: Vec<Option<RotorSplit>> = splits.iter().cloned().map(Some).collect();
            let (labels, base, total) = Self::rotor_layout(&jobs, &splits);
            let (hist, flags) = self.scoped("running the rotor histograms", || {
                self.pass_rotors(&mut pool, jobs.len(), events.len(), &batch.params, &labels, &base, total)
            })?;
            out.rotor_hist = Some(hist);
            for (a, b) in out.too_long.iter_mut().zip(flags) {
                *a |= b;
            }
        }
        Ok(out)
    }
}

/// Workgroups for one invocation per item: `(x, y)` with `x ≤ 65 535`.
fn grid(items: usize) -> (u32, u32) {
    let groups = items.div_ceil(256) as u32;
    if groups == 0 {
        return (0, 0);
    }
    let x = groups.min(65_535);
    (x, groups.div_ceil(x))
}

impl BatchStages for GpuStages {
    fn process(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        let mut rows = Vec::with_capacity(batch.len());
        let mut i = 0;
        while i < batch.len() {
            let end = self.group_end(batch, i, cfg, method);
            if end == i {
                // Too large for any binding of this device: the CPU stages give the same row.
                rows.push(rpm::process_job(
                    batch,
                    i,
                    cfg,
                    method,
                    &mut JobScratch::default(),
                ));
                self.add_timings(|t| t.cpu_fallback_jobs += 1);
                i += 1;
                continue;
            }
            rows.extend(self.process_group(batch, i..end, cfg, method)?);
            i = end;
        }
        Ok(rows)
    }
}
