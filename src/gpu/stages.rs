//! The RPM stages of a job batch on the GPU: upload once, run every stage kernel over every job
//! of the batch, read back the integer results, and finish each job on the CPU with the same
//! code as the CPU path ([`rpm::finish_job`]).
//!
//! Batches larger than the device's limits (largest storage binding: 128 MiB on lavapipe) are
//! split into groups of whole jobs. A single job that alone exceeds a limit (a full-sensor box
//! with hundreds of millions of events in its span) is run by the CPU stages, which give the
//! same row; [`GpuTimings::cpu_fallback_jobs`] counts them.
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
//! | histograms | `period_hist` (`rotor_hist` in a second round), `burst_intervals` | one invocation per cell |
//!
//! The copies of the results into a staging buffer go in the same submission, which the host
//! waits for once (profiling waits for each kernel instead, to time it). With
//! `--per-rotor` the rotor labels (k-means on the CPU, from the read-back map) go up and
//! `rotor_hist` runs in a second round. [`GpuTimings`] splits the host's time into upload
//! (queueing the writes), compute (the wait for the dispatches and copies) and readback
//! (copying the mapped results out).

use super::bindings::Table;
use super::device::{describe, GpuDevice, Need};
use super::interface::{self as iface, Batch, Pass, SortTile, NO_OUTPUT, WALK_SEGMENT, SELECT_HIST_WORDS, SELECT_ROUNDS, SELECT_STATE_WORDS, TILE, WG};
use super::kernels::{Kernel, KernelWork, Pipelines};
use super::pool::{padded, Pool, UNIFORM_STRIDE};
use super::readback::{read_back, Part};
use crate::error::{Error, Result};
use crate::rpm::cpu::Threshold;
use crate::rpm::refined::Interval;
use crate::rpm::rotors::{RotorSplit, NONE};
use crate::rpm::{self, BatchStages, JobBatch, JobDesc, JobEvent, JobScratch, RpmConfig, RpmEstimate, RpmMethod, StageOutputs, StageParams};
use rayon::prelude::*;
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
    /// Jobs too large for the device, or with a cell too long for one invocation's walk, run
    /// by the CPU stages instead.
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
    /// `(events, jobs)` per batch, from the device (see [`GpuStages::batch_size_for`]) or `--batch-events`.
    batch: Option<(usize, usize)>,
}

/// Jobs per batch on a hardware adapter: enough that a batch of small boxes still fills the
/// device (each job is at least one workgroup of the sort and of the select).
pub const HARDWARE_BATCH_JOBS: usize = 1 << 16;
/// The most event slots per batch on a hardware adapter: 16 M slots are 128 MiB of job events
/// on the host and about 1 GiB on the device, which every data-centre GPU holds.
pub const HARDWARE_BATCH_EVENTS: usize = 1 << 24;

const BATCH_BYTES: u64 = std::mem::size_of::<Batch>() as u64;
const PASS_BYTES: u64 = std::mem::size_of::<Pass>() as u64;

fn u32s(n: usize) -> u64 {
    4 * n as u64
}

/// One recorded dispatch: its kernel, bind group, workgroup grid and what it covers.
struct Step {
    kernel: Kernel,
    group: wgpu::BindGroup,
    grid: (u32, u32),
    work: KernelWork,
}

/// Bit length of `n` (0 for 0).
fn bits(n: u32) -> u32 {
    32 - n.leading_zeros()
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
        Ok(GpuStages {
            dev,
            pipes,
            pool: Mutex::new(Pool::new()),
            timings: Mutex::new(GpuTimings::default()),
            binding_limit: None,
            profile: std::sync::atomic::AtomicBool::new(false),
            batch,
        })
    }

    /// The batch size for an adapter: a software adapter keeps the configuration's (small
    /// batches: it runs on the CPU's cores), a hardware one takes as many event slots as its
    /// largest binding holds at 16 bytes a slot (the refined method's intervals), up to
    /// [`HARDWARE_BATCH_EVENTS`], and [`HARDWARE_BATCH_JOBS`] jobs.
    pub fn batch_size_for(info: &wgpu::AdapterInfo, limits: &wgpu::Limits) -> Option<(usize, usize)> {
        if info.device_type == wgpu::DeviceType::Cpu {
            return None;
        }
        let cap = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        let events = (cap / 16).min(HARDWARE_BATCH_EVENTS as u64) as usize;
        Some((events.max(1 << 16), HARDWARE_BATCH_JOBS))
    }

    /// Batches of `events` event slots (`--batch-events`), whatever the adapter.
    pub fn with_batch_events(mut self, events: usize) -> Self {
        let jobs = self.batch.map_or(crate::rpm::RpmConfig::default().batch_jobs, |(_, j)| j);
        self.batch = Some((events, jobs));
        self
    }

    /// `N event slots, M jobs per batch`, or what the configuration gives.
    pub fn describe_batches(&self) -> String {
        match self.batch {
            Some((e, j)) => format!("batches of {e} event slots, {j} jobs"),
            None => {
                let c = crate::rpm::RpmConfig::default();
                format!("batches as configured (default {} event slots, {} jobs)", c.batch_events, c.batch_jobs)
            }
        }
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
        let device = self.dev.limits.max_storage_buffer_binding_size.min(self.dev.limits.max_buffer_size);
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
    fn group_end(&self, batch: &JobBatch, first: usize, cfg: &RpmConfig, method: RpmMethod) -> usize {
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
            // What one readback copies into the staging buffer: τ, H and flags per job, the
            // map, and the refined method's thresholds, counts and intervals.
            let staging = jobs * (16 + 4 * bins + 4) + 4 * c + if method == RpmMethod::Refined { jobs * 20 + 16 * e } else { 0 } + 6 * 256;
            let fits = e * slot_bytes <= cap
                && t <= max_tiles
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

    /// Run `f` inside validation and out-of-memory error scopes; a captured error is returned
    /// as a runtime error naming the adapter, and so is a lost device.
    fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let oom = self.dev.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.dev.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let errors = [pollster::block_on(validation.pop()), pollster::block_on(oom.pop())];
        if let Some(e) = errors.into_iter().flatten().next() {
            return Err(Error::Runtime(format!("gpu: {what} on {}: {e}", describe(&self.dev.info))));
        }
        self.dev.check_lost()?;
        out
    }

    fn wait_timed(&self) -> Result<Duration> {
        let t = Instant::now();
        self.dev.wait()?;
        Ok(t.elapsed())
    }

    fn step(&self, kernel: Kernel, table: &Table, grid_of: u64, items: u64, chain: u64) -> Result<Step> {
        let p = self.pipes.get(kernel);
        let group = table.bind(&self.dev.device, kernel.entry(), &p.layout)?;
        Ok(Step { kernel, group, grid: grid(grid_of), work: KernelWork { dispatches: 1, workgroups: grid_of, items, longest_chain: chain } })
    }

    /// A cell walk's two dispatches: one invocation per cell for each cell's first piece
    /// (`cells`), one per cut of `sorted` for the pieces that start inside a cell (`cuts`).
    fn walk_steps(&self, kernel: Kernel, cells: &Table, cuts: &Table, n_cells: u64, n_events: u64, chain: u64) -> Result<[Step; 2]> {
        let n_cuts = n_events.saturating_sub(1) / WALK_SEGMENT as u64;
        Ok([
            self.step(kernel, cells, n_cells.div_ceil(WG as u64), n_cells, chain)?,
            self.step(kernel, cuts, n_cuts.div_ceil(WG as u64), n_cuts, chain)?,
        ])
    }

    /// The host time of a group's uploads since `t`. Uploads are queued with the group's work
    /// and need no wait of their own; profiling waits for them, to time them apart.
    fn upload_time(&self, t: Instant) -> Result<Duration> {
        if self.profiling() {
            self.dev.queue.submit([]);
            self.dev.wait()?;
        }
        Ok(t.elapsed())
    }

    /// Record `steps` into `enc`, which the read-back submits with its copies (one wait for
    /// both); profiling, submit each step alone, wait for it and time it, and hand back a fresh
    /// encoder and the compute time.
    fn run_steps(&self, enc: wgpu::CommandEncoder, steps: &[Step]) -> Result<(wgpu::CommandEncoder, Duration)> {
        let record = |enc: &mut wgpu::CommandEncoder, steps: &[Step]| {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("rpm stages"), timestamp_writes: None });
            for s in steps {
                if s.grid.0 > 0 {
                    pass.set_pipeline(&self.pipes.get(s.kernel).pipeline);
                    pass.set_bind_group(0, &s.group, &[]);
                    pass.dispatch_workgroups(s.grid.0, s.grid.1, 1);
                }
            }
        };
        let queue = &self.dev.queue;
        self.add_timings(|t| {
            for s in steps {
                t.work[s.kernel as usize].add(&s.work);
            }
        });
        if self.profiling() {
            queue.submit([enc.finish()]);
            let mut total = self.wait_timed()?;
            for s in steps {
                let mut enc = self.dev.device.create_command_encoder(&Default::default());
                record(&mut enc, std::slice::from_ref(s));
                queue.submit([enc.finish()]);
                let dt = self.wait_timed()?;
                total += dt;
                self.add_timings(|t| t.kernels[s.kernel as usize] += dt);
            }
            Ok((self.dev.device.create_command_encoder(&Default::default()), total))
        } else {
            let mut enc = enc;
            record(&mut enc, steps);
            Ok((enc, Duration::ZERO))
        }
    }

    /// Upload a group, run its stages, read back what `want` asks for.
    fn pass_stages<'b>(&self, pool: &'b mut Pool, jobs: &[JobDesc], events: &[JobEvent], params: &StageParams, want: Want) -> Result<GroupOutputs> {
        let (device, queue) = (&self.dev.device, &self.dev.queue);
        let cap = self.binding_cap();
        let n_jobs = jobs.len();
        let n = events.len();
        let map_len = jobs.last().map_or(0, |d| d.map_offset as usize + d.pixels());
        let bins = params.bins as usize;
        let tile = TILE as usize;
        // The threshold's work list: TILE cells of one job per workgroup.
        let cell_tiles: Vec<[u32; 2]> = jobs
            .iter()
            .enumerate()
            .flat_map(|(j, d)| (0..d.pixels().div_ceil(tile)).map(move |k| [j as u32, (k * tile) as u32]))
            .collect();
        let batch = Batch {
            window_start: params.window_start,
            span: params.span,
            bins: params.bins,
            bin_us: params.bin_us,
            percentile: params.percentile,
            percentile_refined: want.refined.unwrap_or(params.percentile),
            refined: want.refined.is_some() as u32,
            min_samples: params.min_samples,
            n_jobs: n_jobs as u32,
            n_events: n as u32,
            map_len: map_len as u32,
            n_cell_tiles: cell_tiles.len() as u32,
            n_sort_tiles: 0,
            ..Batch::default()
        };
        // The sort: TILE events of one job per workgroup, one pass per 8 bits of the largest
        // cell index of a box.
        let sort_tiles = sort_tiles(jobs);
        let n_tiles = sort_tiles.len();
        let batch = Batch { n_sort_tiles: n_tiles as u32, ..batch };
        let largest_cell = jobs.iter().filter(|d| d.event_count > 0).map(|d| d.pixels() as u32 - 1).max();
        let sort_passes = largest_cell.map_or(0, |c| bits(c).div_ceil(8).max(1));
        let cell_blocks = map_len.div_ceil(tile);
        let count_len = WG as usize * n_tiles;
        let count_blocks = count_len.div_ceil(tile);
        let mut passes: Vec<Pass> = Vec::new();
        let mut pass_of = |p: Pass| {
            passes.push(p);
            passes.len() as u64 - 1
        };
        let scan_cells = pass_of(Pass {
            scan_len: map_len as u32,
            scan_src: map_len as u32,
            scan_dst: 0,
            scan_end: map_len as u32,
            scan_blocks: cell_blocks as u32,
            ..Pass::default()
        });
        let sort: Vec<(u64, u64)> = (0..sort_passes)
            .map(|p| {
                let sort = pass_of(Pass { shift: 8 * p, first: (p == 0) as u32, last: (p + 1 == sort_passes) as u32, n_tiles: n_tiles as u32, ..Pass::default() });
                let scan = pass_of(Pass { scan_len: count_len as u32, scan_end: NO_OUTPUT, scan_blocks: count_blocks as u32, ..Pass::default() });
                (sort, scan)
            })
            .collect();
        let rounds: Vec<u64> = (0..SELECT_ROUNDS).map(|round| pass_of(Pass { round, ..Pass::default() })).collect();
        let walks = [pass_of(Pass::default()), pass_of(Pass { walk_cuts: 1, ..Pass::default() })];
        let scan_intervals = pass_of(Pass {
            scan_len: n_jobs as u32,
            scan_dst: n_jobs as u32,
            scan_end: NO_OUTPUT,
            scan_blocks: n_jobs.div_ceil(tile) as u32,
            ..Pass::default()
        });
        let total_events = valid_events(jobs);

        let (map_b, off_b, ev_b) = (u32s(map_len), u32s(2 * map_len), 8 * n as u64);
        let (thr_b, hist_b) = (16 * n_jobs as u64, u32s(n_jobs * bins));
        let (state_b, shist_b) = (u32s(n_jobs * SELECT_STATE_WORDS as usize), u32s(n_jobs * SELECT_HIST_WORDS as usize));
        let (counts_b, sums_b, tiles_b) = (u32s(count_len), u32s(tile), 8 * cell_tiles.len() as u64);
        let sort_tiles_b = std::mem::size_of_val(sort_tiles.as_slice()) as u64;
        let iv_b = if want.refined.is_some() { 16 * n as u64 } else { 0 };
        let pass_b = passes.len() as u64 * UNIFORM_STRIDE;
        let ubatch = pool.batch.get(device, BATCH_BYTES, cap);
        let upass = pool.passes.get(device, pass_b, cap);
        let jobs_buf = pool.jobs.get(device, 32 * n_jobs as u64, cap);
        let ev_buf = pool.events.get(device, ev_b, cap);
        let freq = pool.freq.get(device, map_b, cap);
        let offsets = pool.offsets.get(device, off_b, cap);
        let pairs = [pool.pairs_a.get(device, ev_b, cap), pool.pairs_b.get(device, ev_b, cap)];
        let tile_counts = pool.tile_counts.get(device, counts_b, cap);
        let block_sums = pool.block_sums.get(device, sums_b, cap);
        let sorted = pool.sorted.get(device, ev_b, cap);
        let tiles_buf = pool.cell_tiles.get(device, tiles_b, cap);
        let sort_tiles_buf = pool.sort_tiles.get(device, sort_tiles_b, cap);
        let state = pool.select_state.get(device, state_b, cap);
        let shist = pool.select_hist.get(device, shist_b, cap);
        let thr_a = pool.thr.get(device, thr_b, cap);
        let thr_r = pool.thr_refined.get(device, thr_b, cap);
        let hist = pool.hist.get(device, hist_b, cap);
        let icount = pool.interval_count.get(device, u32s(2 * n_jobs), cap);
        let compact = pool.intervals_compact.get(device, iv_b, cap);
        let intervals = pool.intervals.get(device, iv_b, cap);
        let too_long = pool.too_long.get(device, u32s(n_jobs), cap);

        let t_upload = Instant::now();
        let upload = {
            queue.write_buffer(ubatch, 0, bytemuck::bytes_of(&batch));
            for (k, p) in passes.iter().enumerate() {
                queue.write_buffer(upass, k as u64 * UNIFORM_STRIDE, bytemuck::bytes_of(p));
            }
            queue.write_buffer(jobs_buf, 0, bytemuck::cast_slice(jobs));
            if !events.is_empty() {
                queue.write_buffer(ev_buf, 0, bytemuck::cast_slice(events));
            }
            if !cell_tiles.is_empty() {
                queue.write_buffer(tiles_buf, 0, bytemuck::cast_slice(&cell_tiles));
            }
            if !sort_tiles.is_empty() {
                queue.write_buffer(sort_tiles_buf, 0, bytemuck::cast_slice(&sort_tiles));
            }
            let bytes = BATCH_BYTES + passes.len() as u64 * PASS_BYTES + 32 * n_jobs as u64 + ev_b + tiles_b + sort_tiles_b;
            self.add_timings(|t| t.upload_bytes += bytes);
            self.upload_time(t_upload)?
        };

        let compute = {
            let t = Table::default()
                .with(iface::BATCH, ubatch, BATCH_BYTES)
                .with(iface::JOBS, jobs_buf, 32 * n_jobs as u64)
                .with(iface::EVENTS, ev_buf, ev_b)
                .with(iface::FREQ, freq, map_b)
                .with(iface::OFFSETS, offsets, off_b)
                .with(iface::SORTED, sorted, ev_b)
                .with(iface::THR, thr_a, thr_b)
                .with(iface::THR_REFINED, thr_r, thr_b)
                .with(iface::HIST, hist, hist_b)
                .with(iface::INTERVAL_COUNT, icount, u32s(2 * n_jobs))
                .with(iface::INTERVALS_COMPACT, compact, iv_b)
                .with(iface::INTERVALS, intervals, iv_b)
                .with(iface::TOO_LONG, too_long, u32s(n_jobs))
                .with(iface::CELL_TILES, tiles_buf, tiles_b)
                .with(iface::SELECT_STATE, state, state_b)
                .with(iface::SELECT_HIST, shist, shist_b)
                .with(iface::TILE_COUNTS, tile_counts, counts_b)
                .with(iface::BLOCK_SUMS, block_sums, sums_b)
                .with(iface::SORT_TILES, sort_tiles_buf, sort_tiles_b);
            let with_pass = |t: Table<'b>, k: u64| -> Table<'b> { t.at(iface::PASS, upass, k * UNIFORM_STRIDE, PASS_BYTES) };
            let (nn, cells, items) = (n as u64, map_len as u64, iface::ITEMS as u64);
            let mut steps = vec![self.step(Kernel::FreqMap, &t, nn.div_ceil(WG as u64), nn, 1)?];
            // A scan of `len` elements over `data` with the parameters of pass `k`.
            let scan = |steps: &mut Vec<Step>, data: &wgpu::Buffer, bytes: u64, len: u64, k: u64| -> Result<()> {
                let t = with_pass(t, k).with(iface::SCAN_DATA, data, bytes);
                let blocks = len.div_ceil(TILE as u64);
                steps.push(self.step(Kernel::ScanReduce, &t, blocks, len, items)?);
                steps.push(self.step(Kernel::ScanTop, &t, 1, blocks, items)?);
                steps.push(self.step(Kernel::ScanDown, &t, blocks, len, items)?);
                Ok(())
            };
            scan(&mut steps, offsets, off_b, cells, scan_cells)?;
            for (p, &(sort_k, scan_k)) in sort.iter().enumerate() {
                // Pass p reads the pairs pass p - 1 wrote (the first reads only the events).
                let (from, to) = (pairs[(p + 1) % 2], pairs[p % 2]);
                let t = with_pass(t, sort_k).with(iface::PAIRS_IN, from, ev_b).with(iface::PAIRS_OUT, to, ev_b);
                steps.push(self.step(Kernel::SortCount, &t, n_tiles as u64, nn, items)?);
                scan(&mut steps, tile_counts, counts_b, count_len as u64, scan_k)?;
                steps.push(self.step(Kernel::SortScatter, &t, n_tiles as u64, nn, items)?);
            }
            let n_ct = cell_tiles.len() as u64;
            steps.push(self.step(Kernel::ThresholdStats, &t, n_ct, cells, items)?);
            for &k in &rounds {
                let t = with_pass(t, k);
                steps.push(self.step(Kernel::ThresholdHist, &t, n_ct, cells, items)?);
                steps.push(self.step(Kernel::ThresholdSelect, &t, n_jobs as u64, n_jobs as u64 * WG as u64, 1)?);
            }
            let chain = if self.profiling() { longest_piece(jobs, events) } else { 0 };
            let t_refined = t.with(iface::THR, thr_r, thr_b);
            for (kernel, t) in std::iter::once((Kernel::PeriodHist, t)).chain(want.refined.map(|_| (Kernel::BurstIntervals, t_refined))) {
                // The refined method's cells are those of its own threshold.
                steps.extend(self.walk_steps(kernel, &with_pass(t, walks[0]), &with_pass(t, walks[1]), cells, total_events, chain)?);
            }
            if want.refined.is_some() {
                // Each job's intervals from its start in the compacted buffer: a scan of the counts.
                scan(&mut steps, icount, u32s(2 * n_jobs), n_jobs as u64, scan_intervals)?;
                steps.push(self.step(Kernel::CompactIntervals, &t, n_tiles as u64, total_events, items)?);
            }
            let mut enc = device.create_command_encoder(&Default::default());
            for (buf, bytes) in [(freq, map_b), (offsets, off_b), (state, state_b), (shist, shist_b), (hist, hist_b), (icount, u32s(2 * n_jobs)), (too_long, u32s(n_jobs))] {
                enc.clear_buffer(buf, 0, Some(padded(bytes)));
            }
            self.run_steps(enc, &steps)?
        };
        let (enc, compute) = compute;

        let mut parts: Vec<(Part, &wgpu::Buffer, u64)> = vec![(Part::Thr, thr_a, thr_b), (Part::Hist, hist, hist_b), (Part::TooLong, too_long, u32s(n_jobs))];
        if want.map {
            parts.push((Part::Map, freq, map_b));
        }
        if want.sorted {
            parts.extend([(Part::Offsets, offsets, off_b), (Part::Sorted, sorted, ev_b)]);
        }
        if want.refined.is_some() {
            parts.extend([(Part::ThrRefined, thr_r, thr_b), (Part::IntervalCount, icount, u32s(2 * n_jobs))]);
        }
        let (mut got, times) = read_back(&self.dev, &mut pool.staging, enc, &parts)?;
        self.add_timings(|t| {
            t.upload += upload;
            t.compute += compute + times.wait;
            t.readback += times.copy_out;
            t.groups += 1;
            t.jobs += n_jobs as u64;
            t.events += n as u64;
        });
        let mut out = GroupOutputs { thr: got.take_quads(Part::Thr)?, hist: got.take(Part::Hist)?, too_long: got.take(Part::TooLong)?, ..Default::default() };
        if want.map {
            out.map = Some(got.take(Part::Map)?);
        }
        if want.sorted {
            let (offsets, sorted) = job_local_order(jobs, map_len, n, got.take(Part::Offsets)?, got.take(Part::Sorted)?);
            (out.offsets, out.sorted) = (Some(offsets), Some(sorted));
        }
        if want.refined.is_some() {
            out.thr_refined = Some(got.take_quads(Part::ThrRefined)?);
            // Only now is the intervals' total known: a second read-back of just those.
            let counts = got.take(Part::IntervalCount)?;
            let total = counts.last().map_or(0, |&base| base as u64 + counts[n_jobs - 1] as u64);
            let enc = device.create_command_encoder(&Default::default());
            let (mut more, times) = read_back(&self.dev, &mut pool.staging, enc, &[(Part::IntervalsCompact, compact, 16 * total)])?;
            self.add_timings(|t| {
                t.compute += times.wait;
                t.readback += times.copy_out;
            });
            out.intervals = Some(job_intervals(jobs, &counts, &more.take(Part::IntervalsCompact)?)?);
        }
        Ok(out)
    }

    /// Per (job, rotor) histograms of a group whose stages just ran (its sorted events and
    /// offsets are still on the device). `labels` covers the group's map cells ([`NONE`]: none).
    #[allow(clippy::too_many_arguments)] // the group's sizes and its rotor layout
    fn pass_rotors(&self, pool: &mut Pool, n_jobs: usize, n_events: usize, n_events_valid: u64, params: &StageParams, labels: &[u32], rotor_base: &[u32], n_rotors: usize) -> Result<(Vec<u32>, Vec<u32>)> {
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
        self.add_timings(|t| t.upload_bytes += u32s(map_len) + u32s(n_jobs));
        let upload = self.upload_time(t)?;
        let ubatch = pool.batch.get(device, BATCH_BYTES, cap);
        let jobs_buf = pool.jobs.get(device, 32 * n_jobs as u64, cap);
        let offsets = pool.offsets.get(device, u32s(2 * map_len), cap);
        let ev_b = 8 * n_events as u64;
        let sorted = pool.sorted.get(device, ev_b, cap);
        let table = Table::default()
            .with(iface::BATCH, ubatch, BATCH_BYTES)
            .with(iface::JOBS, jobs_buf, 32 * n_jobs as u64)
            .with(iface::OFFSETS, offsets, u32s(2 * map_len))
            .with(iface::SORTED, sorted, ev_b)
            .with(iface::HIST, hist, hist_b)
            .with(iface::LABELS, lab, u32s(map_len))
            .with(iface::ROTOR_BASE, base, u32s(n_jobs))
            .with(iface::TOO_LONG, too_long, u32s(n_jobs));
        // This pass's own walk parameters, over the stage pass's (which has finished).
        let upass = pool.passes.get(device, 2 * UNIFORM_STRIDE, cap);
        for (k, walk_cuts) in [0u32, 1].into_iter().enumerate() {
            queue.write_buffer(upass, k as u64 * UNIFORM_STRIDE, bytemuck::bytes_of(&Pass { walk_cuts, ..Pass::default() }));
        }
        let on_pass = |k: u64| table.at(iface::PASS, upass, k * UNIFORM_STRIDE, PASS_BYTES);
        let steps = self.walk_steps(Kernel::RotorHist, &on_pass(0), &on_pass(1), map_len as u64, n_events_valid, 0)?;
        let mut enc = device.create_command_encoder(&Default::default());
        enc.clear_buffer(hist, 0, Some(padded(hist_b)));
        let (enc, compute) = self.run_steps(enc, &steps)?;
        // The flags still hold the stage pass's, so this is their union.
        let (mut got, times) = read_back(&self.dev, &mut pool.staging, enc, &[(Part::RotorHist, hist, hist_b), (Part::TooLong, too_long, u32s(n_jobs))])?;
        self.add_timings(|t| {
            t.upload += upload;
            t.compute += compute + times.wait;
            t.readback += times.copy_out;
        });
        Ok((got.take(Part::RotorHist)?, got.take(Part::TooLong)?))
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
                    valid_events(&jobs),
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
                self.pass_rotors(&mut pool, jobs.len(), events.len(), valid_events(&jobs), &batch.params, &labels, &base, total)
            })?;
            out.rotor_hist = Some(hist);
            for (a, b) in out.too_long.iter_mut().zip(flags) {
                *a |= b;
            }
        }
        Ok(out)
    }
}


/// The GPU's batch-wide order (cells in job order, each job's sorted events from its first
/// cell's start) in the layout of the CPU mirror: each job's offsets from 0, its sorted events
/// in its own slots.
fn job_local_order(jobs: &[JobDesc], map_len: usize, n: usize, offsets: Vec<u32>, sorted: Vec<u32>) -> (Vec<u32>, Vec<[u32; 2]>) {
    let mut local = offsets.clone();
    let mut out = vec![[0u32; 2]; n];
    for d in jobs {
        let cells = d.map_offset as usize..d.map_offset as usize + d.pixels();
        let Some(&base) = offsets.get(cells.start).filter(|_| !cells.is_empty()) else {
            continue;
        };
        for c in cells {
            local[c] -= base;
            local[map_len + c] -= base;
        }
        for q in 0..d.event_count as usize {
            let g = 2 * (base as usize + q);
            out[d.event_offset as usize + q] = [sorted[g], sorted[g + 1]];
        }
    }
    (local, out)
}

/// Each job's burst intervals, in the CPU walk's order, from the compacted read-back: `counts`
/// holds each job's count, then its start.
fn job_intervals(jobs: &[JobDesc], counts: &[u32], raw: &[u32]) -> Result<Vec<Vec<Interval>>> {
    let n = jobs.len();
    jobs.iter()
        .enumerate()
        .map(|(k, d)| {
            let (count, base) = (counts[k] as usize, counts[n + k] as usize);
            // A job has at most one interval per event: more is a broken readback.
            let region = (count <= d.event_count as usize).then(|| raw.get(4 * base..4 * (base + count))).flatten();
            let region = region.ok_or_else(|| Error::Runtime(format!("gpu: read back {count} intervals at {base} for a job of {} events", d.event_count)))?;
            let mut mine: Vec<[u32; 4]> = region.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
            // The closing OFF's index in the job is the CPU walk's emission order.
            mine.sort_unstable_by_key(|iv| iv[0]);
            Ok(mine.iter().map(|iv| Interval { t: iv[1] as f64 * 0.5, delta: iv[2] as f64 * 0.5, pixel: iv[3] }).collect())
        })
        .collect()
}

/// The events of a group's jobs (the slots between them left out).
fn valid_events(jobs: &[JobDesc]) -> u64 {
    jobs.iter().map(|d| d.event_count as u64).sum()
}

/// The sort's work list: TILE events of one job per tile, each job's tiles together.
fn sort_tiles(jobs: &[JobDesc]) -> Vec<SortTile> {
    let (mut out, mut compact_base) = (Vec::new(), 0u32);
    for (j, d) in jobs.iter().enumerate() {
        let job_tiles = d.event_count.div_ceil(TILE);
        let job_first_tile = out.len() as u32;
        out.extend((0..job_tiles).map(|k| SortTile { job: j as u32, first: k * TILE, job_first_tile, job_tiles, compact_base, ..SortTile::default() }));
        compact_base += d.event_count;
    }
    out
}

/// The cell walks' longest serial chain: the most events of one cell in any job, cut at
/// [`WALK_SEGMENT`] (the walk back to a piece's start state comes on top, a few events).
fn longest_piece(jobs: &[JobDesc], events: &[JobEvent]) -> u64 {
    let (mut counts, mut best) = (Vec::new(), 0u32);
    for d in jobs {
        counts.clear();
        counts.resize(d.pixels(), 0u32);
        for e in &events[d.event_offset as usize..(d.event_offset + d.event_count) as usize] {
            let c = &mut counts[e.index()];
            *c += 1;
            best = best.max(*c);
        }
    }
    best.min(WALK_SEGMENT) as u64
}

/// `groups` workgroups as a grid `(x, y)` with `x ≤ 65 535` (the kernels index them as
/// `y · x + x`, and those past `groups` do nothing).
fn grid(groups: u64) -> (u32, u32) {
    let groups = groups as u32;
    if groups == 0 {
        return (0, 0);
    }
    let x = groups.min(65_535);
    (x, groups.div_ceil(x))
}

impl BatchStages for GpuStages {
    fn batch_size(&self) -> Option<(usize, usize)> {
        self.batch
    }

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
