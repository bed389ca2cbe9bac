//! The RPM stages of a job batch on the GPU: upload once, run every stage kernel over every job
//! of the batch, read back the integer results, and finish each job on the CPU with the same
//! code as the CPU path ([`rpm::finish_job`]).
//!
//! Batches larger than the device's limits (largest storage binding: 128 MiB on lavapipe) are
//! split into groups of whole jobs. A single job that alone exceeds a limit (a full-sensor box
//! with hundreds of millions of events in its span), or on a software adapter a cell walk that
//! would pass its loop bound, is run by the CPU stages, which give the same row;
//! [`GpuTimings::cpu_fallback_jobs`] counts them.
//!
//! Per group, one submission records every dispatch; each works over the whole group, so the
//! GPU stays busy whatever the number and size of jobs:
//!
//! | step | kernels | workgroups |
//! |------|---------|------------|
//! | counts | `freq_map` | one invocation per event slot |
//! | cell offsets | `scan_reduce`, `scan_top`, `scan_down` | one per [`TILE`] cells |
//! | sort by cell | per 8 bits of the cell: `sort_count`, the scan, `sort_scatter` | one per [`TILE`] slots |
//! | threshold | `threshold_stats`, then 4 × (`threshold_hist`, `threshold_select`) | one per [`TILE`] cells of a job; one per job |
//! | histograms | `period_hist` (`rotor_hist` in a second round), `burst_intervals` | one invocation per cell, and one per 4 096 events of `sorted` for long cells |
//! | refined intervals | a scan of the counts, `compact_intervals` | one per [`TILE`] events of a job |
//!
//! The copies of the results into a staging buffer go in the same submission, which the host
//! waits for once (profiling waits for each kernel instead, to time it). A batch is queued by
//! [`BatchStages::start`] and read back by [`BatchStages::finish`]: while `rpm` finishes one
//! batch it builds the next and queues it as soon as it is built, each group checking out a
//! buffer pool of its own. With
//! `--per-rotor` the rotor labels (k-means on the CPU, from the read-back map) go up and
//! `rotor_hist` runs in a second round. [`GpuTimings`] splits the host's time into upload
//! (queueing the writes), compute (the wait for the dispatches and copies) and readback
//! (copying the mapped results out).
//!
//! Files: this one (the stages, batch sizing, groups, finishing the rows), `group` (one group
//! on the device: upload, record, read back), `cell_sort` (the counts, offsets and sort by
//! cell, which the detector's map records too), `record` (dispatch steps and the submission),
//! `layout` (the group's jobs, work lists and read-back results in each job's layout).

use super::device::{describe, GpuDevice, Need};
use super::interface::{Batch, Pass, SELECT_HIST_WORDS, TILE, WALK_LIMIT, WG};
use super::kernels::{Kernel, KernelWork, Pipelines};
use super::pool::BufferPool;
use crate::error::{Error, Result};
use crate::rpm::cpu::Threshold;
use crate::rpm::refined::Interval;
use crate::rpm::rotors::RotorSplit;
use crate::rpm::{
    self, BatchStages, JobBatch, JobDesc, JobScratch, RpmConfig, RpmEstimate, RpmMethod,
    StageOutputs, StageParams, StartedBatch,
};
use rayon::prelude::*;

mod cell_sort;
pub mod detect;
mod group;
mod layout;
mod record;

use layout::{group_slots, job_slots, longest_piece};

use std::sync::Mutex;
use std::time::{Duration, Instant};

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
    /// Jobs too large for the device, or (on a software adapter) with a cell walk that would
    /// walk back past its loop bound, run by the CPU stages instead.
    pub cpu_fallback_jobs: u64,
    /// Bytes uploaded (uniforms, job table, events, work lists, labels).
    pub upload_bytes: u64,
    /// Per kernel ([`Kernel`] order), only with [`GpuStages::set_profile`].
    pub kernels: [Duration; Kernel::ALL.len()],
    /// Per kernel: dispatches, workgroups, items and the longest serial chain.
    pub work: [KernelWork; Kernel::ALL.len()],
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
    /// Cell offsets `[start | end]` (2 × map cells, each job's from 0) and the sorted events
    /// (each job's in its own slots, as [`crate::rpm::cpu::pixel_sort`] lays them out), when
    /// read back.
    pub offsets: Option<Vec<u32>>,
    pub sorted: Option<Vec<[u32; 2]>>,
    /// The refined threshold and each job's burst intervals (in the CPU walk's order).
    pub thr_refined: Option<Vec<[u32; 4]>>,
    pub intervals: Option<Vec<Vec<Interval>>>,
    /// Per (job, rotor) histograms, rotors of job `k` from `rotor_base[k]`, when labels were given.
    pub rotor_hist: Option<Vec<u32>>,
    /// Per job: non-zero when a cell walk would have walked back past `Batch::walk_limit`
    /// (software adapters only); such a job's outputs are incomplete and the host runs it on
    /// the CPU.
    pub too_long: Vec<u32>,
}

/// What a group reads back besides `τ` and `H`.
#[derive(Clone, Copy, Debug, Default)]
struct WantedOutputs {
    map: bool,
    sorted: bool,
    /// The refined method's percentile: a second threshold and the burst intervals.
    refined: Option<u32>,
}

/// A group uploaded and queued ([`GpuStages::start_group`]): its pool, its jobs (rebased to
/// the group) and the pending read-back.
struct StartedGroup {
    range: std::ops::Range<usize>,
    pool: BufferPool,
    jobs: Vec<JobDesc>,
    pending: group::PendingGroup,
}

/// The GPU stages on one device; shared across threads (buffers behind a lock).
pub struct GpuStages {
    dev: GpuDevice,
    pipes: Pipelines,
    /// Buffer pools not in use. A group checks one out from its upload until its rows are
    /// finished, so the group the device runs and the next one, uploaded meanwhile, never
    /// share buffers (two pools in the pipeline of `rpm::estimate_sequence_on`).
    pools: Mutex<Vec<BufferPool>>,
    timings: Mutex<GpuTimings>,
    /// A smaller largest-binding size than the device's (tests of batch splitting).
    binding_limit: Option<u64>,
    /// Wait after every kernel and time it (bench).
    profile: std::sync::atomic::AtomicBool,
    /// `(events, jobs)` per batch, from the device (see [`GpuStages::batch_size_for`]) or `--batch-events`.
    batch: Option<(usize, usize)>,
    /// How far a cell walk may walk back ([`WALK_LIMIT`] on software adapters).
    walk_limit: u32,
    /// Take ranged jobs' events on the device ([`rpm::jobs::ranges`]); off, the builder takes
    /// every job's on the host, as for the CPU path. On by default on hardware adapters.
    job_ranges: bool,
}

/// Jobs per batch on a hardware adapter: enough that a batch of small boxes still fills the
/// device (each job is at least one workgroup of the sort and of the select).
pub const HARDWARE_BATCH_JOBS: usize = 1 << 16;
/// The most event slots per batch on a hardware adapter: 16 M slots are 128 MiB of job events
/// on the host and about 1 GiB on the device, which every data-centre GPU holds.
pub const HARDWARE_BATCH_EVENTS: usize = 1 << 24;

const BATCH_BYTES: u64 = std::mem::size_of::<Batch>() as u64;
const PASS_BYTES: u64 = std::mem::size_of::<Pass>() as u64;
const JOB_BYTES: u64 = std::mem::size_of::<JobDesc>() as u64;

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
        let pipes = Pipelines::build(&dev)?;
        let batch = Self::batch_size_for(&dev.info, &dev.limits);
        let software = dev.info.device_type == wgpu::DeviceType::Cpu;
        let walk_limit = if software { WALK_LIMIT } else { u32::MAX };
        Ok(GpuStages {
            dev,
            pipes,
            pools: Mutex::new(Vec::new()),
            timings: Mutex::new(GpuTimings::default()),
            binding_limit: None,
            profile: std::sync::atomic::AtomicBool::new(false),
            batch,
            walk_limit,
            // A software adapter's kernels run on the host's cores, where the host's own take
            // is faster than the kernel's and an upload is a copy in memory.
            job_ranges: !software,
        })
    }

    /// The batch size for an adapter: a software adapter keeps the configuration's (small
    /// batches: it runs on the CPU's cores), a hardware one takes as many event slots as its
    /// largest binding holds at 16 bytes a slot (the refined method's intervals), up to
    /// [`HARDWARE_BATCH_EVENTS`], and [`HARDWARE_BATCH_JOBS`] jobs.
    pub fn batch_size_for(
        info: &wgpu::AdapterInfo,
        limits: &wgpu::Limits,
    ) -> Option<(usize, usize)> {
        if info.device_type == wgpu::DeviceType::Cpu {
            return None;
        }
        let cap = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        let events = (cap / 16).min(HARDWARE_BATCH_EVENTS as u64) as usize;
        Some((events.max(1 << 16), HARDWARE_BATCH_JOBS))
    }

    /// Walks back of at most `events` events before a job is flagged (tests: a hardware
    /// adapter's unlimited walk on lavapipe).
    pub fn with_walk_limit(mut self, events: u32) -> Self {
        self.walk_limit = events;
        self
    }

    /// Ranged jobs (the default on hardware adapters) or every job taken on the host (the
    /// default on software ones).
    pub fn with_job_ranges(mut self, on: bool) -> Self {
        self.job_ranges = on;
        self
    }

    /// Whether ranged jobs are taken on the device.
    pub fn job_ranges(&self) -> bool {
        self.job_ranges
    }

    /// Batches of `events` event slots (`--batch-events`), whatever the adapter.
    pub fn with_batch_events(mut self, events: usize) -> Self {
        let jobs = self.batch.map_or(crate::rpm::RpmConfig::default().batch_jobs, |(_, j)| j);
        self.batch = Some((events, jobs));
        self
    }

    /// `N event slots, M jobs per batch`, or what the configuration gives.
    pub fn describe_batches(&self) -> String {
        let batches = match self.batch {
            Some((e, j)) => format!("batches of {e} event slots, {j} jobs"),
            None => {
                let c = crate::rpm::RpmConfig::default();
                format!(
                    "batches as configured (default {} event slots, {} jobs)",
                    c.batch_events, c.batch_jobs
                )
            }
        };
        let taker = if self.job_ranges { "device" } else { "host" };
        format!("{batches}, jobs' events taken on the {taker}")
    }

    /// `NAME (BACKEND, DEVICE TYPE)` of the adapter.
    pub fn adapter(&self) -> String {
        describe(&self.dev.info)
    }

    pub fn info(&self) -> &wgpu::AdapterInfo {
        &self.dev.info
    }

    pub fn limits(&self) -> &wgpu::Limits {
        &self.dev.limits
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

    /// The largest storage binding a group may use.
    pub fn binding_cap(&self) -> u64 {
        let device =
            self.dev.limits.max_storage_buffer_binding_size.min(self.dev.limits.max_buffer_size);
        self.binding_limit.map_or(device, |l| l.min(device))
    }

    /// Time every kernel apart (one submission and wait each) into [`GpuTimings::kernels`],
    /// and measure the cell walks' longest chain.
    pub fn set_profile(&self, on: bool) {
        self.profile.store(on, std::sync::atomic::Ordering::Relaxed);
    }

    fn profiling(&self) -> bool {
        self.profile.load(std::sync::atomic::Ordering::Relaxed)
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
        // Per event slot: the events, both sort buffers and `sorted` (8 bytes each), and the
        // refined method's intervals (16).
        let slot_bytes: u64 = if method == RpmMethod::Refined { 16 } else { 8 };
        let bins = batch.params.bins as u64;
        let rotors = if cfg.per_rotor { cfg.rotors.clamp(1, 254) as u64 } else { 1 };
        // The scan's top level holds TILE block sums: at most TILE² cells, and TILE² sort
        // counts (WG digits per sort tile).
        let (max_cells, max_tiles) = ((TILE as u64).pow(2), (TILE as u64).pow(2) / WG as u64);
        let (mut cells, mut tiles, mut end) = (0u64, 0u64, first);
        while end < batch.len() {
            let d = &batch.jobs[end];
            // A group uploads its jobs' slots from the first job's to the last job's end, the
            // gaps between jobs' events included (see `rpm::jobs`).
            let e = (d.event_offset + d.event_count - batch.jobs[first].event_offset) as u64;
            let c = cells + d.pixels() as u64;
            let t = tiles + d.event_count.div_ceil(TILE) as u64;
            let jobs = (end - first + 1) as u64;
            // The staging buffer holds the larger read-back: τ, H and flags per job, the map,
            // and the refined method's thresholds and counts (with alignment); then, alone,
            // the refined intervals (at most one per event).
            let refined = method == RpmMethod::Refined;
            let first =
                jobs * (16 + 4 * bins + 4) + 4 * c + if refined { jobs * 24 } else { 0 } + 6 * 256;
            let staging = first.max(if refined { 16 * e } else { 0 });
            let fits = e * slot_bytes <= cap
                && t <= max_tiles
                && t * 4 * WG as u64 <= cap
                && c * 8 <= cap
                && c <= max_cells
                && jobs * bins * 4 * rotors <= cap
                && jobs * 4 * SELECT_HIST_WORDS as u64 <= cap
                && staging <= self.dev.limits.max_buffer_size;
            if !fits {
                break;
            }
            (cells, tiles, end) = (c, t, end + 1);
        }
        end
    }

    /// The per-rotor round of a group whose stages just ran: the rotor layout of `splits`,
    /// then the rotor histograms. Returns the histograms, each job's first rotor, and the
    /// round's too-long flags.
    fn rotor_round(
        &self,
        pool: &mut BufferPool,
        jobs: &[JobDesc],
        params: &StageParams,
        splits: &[Option<RotorSplit>],
    ) -> Result<(Vec<u32>, Vec<u32>, Vec<u32>)> {
        let (labels, base, total) = Self::rotor_layout(jobs, splits);
        let (hist, flags) = self.scoped("running the rotor histograms", || {
            let (slots, valid) = (group_slots(jobs), job_slots(jobs));
            self.pass_rotors(pool, jobs.len(), slots, valid, params, &labels, &base, total)
        })?;
        Ok((hist, base, flags))
    }

    /// Run `f` inside validation and out-of-memory error scopes; a captured error is returned
    /// as a runtime error naming the adapter, and so is a lost device.
    fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let oom = self.dev.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.dev.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let errors = [pollster::block_on(validation.pop()), pollster::block_on(oom.pop())];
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

    /// A free buffer pool (a new one when every pool is in use).
    fn checkout_pool(&self) -> Result<BufferPool> {
        let mut free = self
            .pools
            .lock()
            .map_err(|_| Error::Runtime("gpu: buffer pools poisoned by an earlier panic".into()))?;
        Ok(free.pop().unwrap_or_default())
    }

    fn return_pool(&self, pool: BufferPool) {
        if let Ok(mut free) = self.pools.lock() {
            free.push(pool);
        }
    }

    /// Upload the group `range` of `batch` and queue its stages, without waiting for them.
    fn start_group(
        &self,
        batch: &JobBatch,
        range: std::ops::Range<usize>,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<StartedGroup> {
        let input = Self::group_layout(batch, range.clone());
        let want = WantedOutputs {
            map: rpm::needs_split(cfg, method) || cfg.keep_plots,
            sorted: false,
            refined: (method == RpmMethod::Refined).then_some(cfg.refined.percentile),
        };
        let chain = if self.profiling() { longest_piece(batch, range.clone()) } else { 0 };
        let mut pool = self.checkout_pool()?;
        let pending = self.scoped("running the RPM stages", || {
            self.submit_stages(&mut pool, &input, &batch.params, want, chain)
        })?;
        Ok(StartedGroup { range, pool, jobs: input.jobs, pending })
    }

    /// Wait for a started group and finish its jobs' rows.
    fn finish_group(
        &self,
        batch: &JobBatch,
        group: StartedGroup,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        let StartedGroup { range, mut pool, jobs, pending } = group;
        let out = self
            .scoped("running the RPM stages", || self.collect_stages(&mut pool, &jobs, pending))?;
        let thr = |v: [u32; 4]| Threshold { active: v[0], tau: v[1], propeller: v[2] };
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
            Some(self.rotor_round(&mut pool, &jobs, &batch.params, &splits)?)
        } else {
            None
        };
        self.return_pool(pool);
        let too_long: Vec<bool> = match &rotor_hist {
            Some((_, _, flags)) => {
                out.too_long.iter().zip(flags).map(|(&a, &b)| a | b != 0).collect()
            }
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
                    // A walk back past the software adapter's bound: the CPU stages give the row.
                    return rpm::process_job(
                        batch,
                        range.start + k,
                        cfg,
                        method,
                        &mut JobScratch::default(),
                    );
                }
                let rotor_hists =
                    rotor_hist.as_ref().zip(split.as_ref()).map(|((h, base, _), sp)| {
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
                rpm::finish_job(batch, range.start + k, cfg, method, &stage, split, rotor_hists)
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
        let cfg = RpmConfig { per_rotor: rotor_labels.is_some(), ..RpmConfig::default() };
        let method =
            if refined_percentile.is_some() { RpmMethod::Refined } else { RpmMethod::Paper };
        if self.group_end(batch, 0, &cfg, method) < batch.len() {
            return Err(Error::Runtime(
                "gpu: debug_outputs needs a batch that fits the device in one group".into(),
            ));
        }
        let input = Self::group_layout(batch, 0..batch.len());
        let want = WantedOutputs { map: true, sorted: true, refined: refined_percentile };
        let chain = if self.profiling() { longest_piece(batch, 0..batch.len()) } else { 0 };
        let mut pool = self.checkout_pool()?;
        let mut out = self.scoped("running the RPM stages", || {
            self.pass_stages(&mut pool, &input, &batch.params, want, chain)
        })?;
        if let Some(splits) = rotor_labels {
            let splits: Vec<Option<RotorSplit>> = splits.iter().cloned().map(Some).collect();
            let (hist, _, flags) =
                self.rotor_round(&mut pool, &input.jobs, &batch.params, &splits)?;
            out.rotor_hist = Some(hist);
            for (a, b) in out.too_long.iter_mut().zip(flags) {
                *a |= b;
            }
        }
        self.return_pool(pool);
        Ok(out)
    }
}

impl BatchStages for GpuStages {
    fn batch_size(&self) -> Option<(usize, usize)> {
        self.batch
    }

    fn job_ranges(&self) -> bool {
        self.job_ranges
    }

    fn process(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        let started = self.start(batch, cfg, method)?;
        self.finish(batch, started, cfg, method)
    }

    /// Queues the batch's first group (the whole batch, unless it exceeds the device's limits).
    fn start(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Option<StartedBatch>> {
        let end = if batch.is_empty() { 0 } else { self.group_end(batch, 0, cfg, method) };
        if end == 0 {
            return Ok(None);
        }
        let group = self.start_group(batch, 0..end, cfg, method)?;
        Ok(Some(StartedBatch(Box::new(group))))
    }

    fn finish(
        &self,
        batch: &JobBatch,
        started: Option<StartedBatch>,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        let mut rows = Vec::with_capacity(batch.len());
        let mut i = 0;
        if let Some(StartedBatch(group)) = started {
            let group = group
                .downcast::<StartedGroup>()
                .map_err(|_| Error::Runtime("gpu: a batch started by other stages".into()))?;
            i = group.range.end;
            rows.extend(self.finish_group(batch, *group, cfg, method)?);
        }
        while i < batch.len() {
            let end = self.group_end(batch, i, cfg, method);
            if end == i {
                // Too large for any binding of this device: the CPU stages give the same row.
                rows.push(rpm::process_job(batch, i, cfg, method, &mut JobScratch::default()));
                self.add_timings(|t| t.cpu_fallback_jobs += 1);
                i += 1;
                continue;
            }
            let group = self.start_group(batch, i..end, cfg, method)?;
            rows.extend(self.finish_group(batch, group, cfg, method)?);
            i = end;
        }
        Ok(rows)
    }
}
