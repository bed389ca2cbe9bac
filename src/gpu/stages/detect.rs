//! The event-only detector's frequency map on the GPU ([`GpuFrequencyMap`]), bit-exact with
//! [`FrequencyMap`]: the same `accumulate` / `advance` calls, the per-pixel state, the window
//! slots and the tile flags kept on the device, and read back on demand.
//!
//! Per `accumulate` (one frame block's events, or part of one), one submission: the events go
//! up as one RPM job whose box is the whole tile-major map, `freq_map` + the scan give each
//! cell's range, the stable radix sort (`pixel_sort`) orders the events by (cell, file order),
//! and `detect_walk` (one invocation per cell) applies [`step`](crate::detect::freq_map::step)
//! to each cell's events in order (`shaders/detect_freq_map.wgsl`). `advance` clears the new
//! current slot and its tile flags with two buffer fills: a slot's cells outside its flagged
//! tiles are zero already (only a recorded period writes a slot), so this equals the CPU's
//! clearing of flagged tiles only.

use super::cell_sort::{SortBuffers, SortPasses};
use super::layout::sort_tiles;
use super::{u32s, GpuStages};
use crate::detect::freq_map::{PixelState, Slot, StepParams};
use crate::detect::DetectConfig;
use crate::error::{Error, Result};
use crate::events::Geometry;
use crate::gpu::interface::{self as iface, Batch, DetectParams, WG};
use crate::gpu::kernels::Kernel;
use crate::gpu::pool::{padded, BufferPool};
use crate::gpu::readback::{read_back, Part};
use crate::rpm::{JobDesc, JobEvent};
use std::sync::Mutex;

const DETECT_BYTES: u64 = std::mem::size_of::<DetectParams>() as u64;

/// What the device holds, read back: the arrays of [`FrequencyMap`] in its layout.
///
/// [`FrequencyMap`]: crate::detect::freq_map::FrequencyMap
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GpuMapSnapshot {
    /// Per cell ([`FrequencyMap::index`](crate::detect::freq_map::FrequencyMap::index) order).
    pub states: Vec<PixelState>,
    /// `window` slots of all cells, slot-major.
    pub slots: Vec<Slot>,
    /// Per slot and tile: 1 where the slot recorded a period.
    pub tile_flags: Vec<u32>,
    pub current_slot: usize,
    pub periods_recorded: u64,
}

/// The detector's frequency map on the device (module doc).
pub struct GpuFrequencyMap<'g> {
    gpu: &'g GpuStages,
    geometry: Geometry,
    params: StepParams,
    window: usize,
    cur: usize,
    cells: usize,
    tiles: usize,
    tile_shift: u32,
    tiles_w: u32,
    state: wgpu::Buffer,
    slots: wgpu::Buffer,
    flags: wgpu::Buffer,
    periods: wgpu::Buffer,
    too_long: wgpu::Buffer,
    uniform: wgpu::Buffer,
    /// The block's events as the sort takes them, reused across calls.
    events: Vec<JobEvent>,
    /// The sort's buffers and the staging buffer, this map's own (blocks are queued one after
    /// another into the same buffers; the queue runs them in order).
    pool: Mutex<BufferPool>,
}

impl<'g> GpuFrequencyMap<'g> {
    /// The map of `cfg` for a sensor of `geometry` on `gpu`'s device, all zero (as
    /// [`FrequencyMap::new`](crate::detect::freq_map::FrequencyMap::new)).
    pub fn new(gpu: &'g GpuStages, geometry: Geometry, cfg: &DetectConfig) -> Result<Self> {
        let window = cfg.window_frames.max(1) as usize;
        // The CPU map's layout: whole tiles of a power-of-two side, tile-major.
        let tile_shift = cfg.tile_px.max(1).ilog2();
        let tile_px = 1u32 << tile_shift;
        let tiles_w = geometry.width.div_ceil(tile_px);
        let tiles = tiles_w as usize * geometry.height.div_ceil(tile_px) as usize;
        let cells = tiles << (2 * tile_shift);
        let cap = gpu.binding_cap();
        let slot_bytes = 8 * (cells * window) as u64;
        if slot_bytes > cap || cells as u64 >= 1 << 31 {
            return Err(Error::Runtime(format!("gpu: a {}x{} frequency map of {window} slots ({slot_bytes} bytes) exceeds the device's largest binding ({cap} bytes)", geometry.width, geometry.height)));
        }
        let device = &gpu.dev.device;
        let buffer = |label: &'static str, bytes: u64, usage: wgpu::BufferUsages| {
            // wgpu zero-fills new buffers: the map starts empty, as the CPU's.
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: padded(bytes),
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let out = U::STORAGE | U::COPY_SRC | U::COPY_DST;
        Ok(GpuFrequencyMap {
            gpu,
            geometry,
            params: StepParams::new(cfg),
            window,
            cur: 0,
            cells,
            tiles,
            tile_shift,
            tiles_w,
            state: buffer("detect state", 12 * cells as u64, out),
            slots: buffer("detect slots", slot_bytes, out),
            flags: buffer("detect tile flags", u32s(tiles * window), out),
            periods: buffer("detect periods", 8, out),
            too_long: buffer("detect too long", 4, out),
            uniform: buffer("detect params", DETECT_BYTES, U::UNIFORM | U::COPY_DST),
            events: Vec::new(),
            pool: Mutex::new(BufferPool::new()),
        })
    }

    pub fn geometry(&self) -> Geometry {
        self.geometry
    }

    /// Feed events (columns of an [`crate::events::EventBatch`], in file order) into the
    /// current slot, as [`FrequencyMap::accumulate`](crate::detect::freq_map::FrequencyMap::accumulate).
    /// The work is queued; [`GpuFrequencyMap::read`] waits for it.
    pub fn accumulate(&mut self, t: &[i64], x: &[u16], y: &[u16], p: &[u8]) -> Result<()> {
        let n = t.len().min(x.len()).min(y.len()).min(p.len());
        let (w, h) = (self.geometry.width, self.geometry.height);
        let (shift, tiles_w) = (self.tile_shift, self.tiles_w);
        let mask = (1u32 << shift) - 1;
        self.events.clear();
        for i in 0..n {
            let (xi, yi) = (x[i] as u32, y[i] as u32);
            if xi >= w || yi >= h {
                continue;
            }
            let tile = (yi >> shift) * tiles_w + (xi >> shift);
            let cell = (tile << (2 * shift)) | ((yi & mask) << shift) | (xi & mask);
            self.events.push(JobEvent { t: t[i] as u32, pixel: (cell << 1) | (p[i] != 0) as u32 });
        }
        // Pieces that fit the device's bindings (8 bytes an event, the scan's block sums);
        // pieces run in order, so a pixel's events still meet its state in file order.
        let piece = ((self.gpu.binding_cap() / 8) as usize).clamp(1, 1 << 24);
        let events = std::mem::take(&mut self.events);
        let r = events.chunks(piece).try_for_each(|c| self.submit_block(c));
        self.events = events;
        r
    }

    /// One submission: group `events` by cell with the RPM sort, then walk each cell.
    fn submit_block(&self, events: &[JobEvent]) -> Result<()> {
        let gpu = self.gpu;
        let (device, queue) = (&gpu.dev.device, &gpu.dev.queue);
        let cap = gpu.binding_cap();
        let n = events.len();
        let cells = self.cells;
        let job = JobDesc {
            x0: 0,
            y0: 0,
            width: cells as u32,
            height: 1,
            event_offset: 0,
            event_count: n as u32,
            map_offset: 0,
            _pad: 0,
        };
        let jobs = [job];
        let tiles = sort_tiles(&jobs);
        let n_tiles = tiles.len();
        // `freq` is never counted (no event is after `window_start`): only the offsets are used.
        let batch = Batch {
            n_jobs: 1,
            n_events: n as u32,
            map_len: cells as u32,
            n_sort_tiles: n_tiles as u32,
            window_start: u32::MAX,
            walk_limit: gpu.walk_limit,
            ..Batch::default()
        };
        let detect = DetectParams {
            min_period: self.params.min_period,
            max_period: self.params.max_period,
            tol_permille: self.params.tol_permille,
            cells: cells as u32,
            slot_base: (self.cur * cells) as u32,
            flag_base: (self.cur * self.tiles) as u32,
            tile_cell_shift: 2 * self.tile_shift,
            walk_limit: gpu.walk_limit,
        };
        let mut passes = Vec::new();
        let plan = SortPasses::push(
            &mut passes,
            cells,
            Some((cells as u32).saturating_sub(1)),
            tiles.len(),
        );

        let mut pool = self
            .pool
            .lock()
            .map_err(|_| Error::Runtime("gpu: the buffer pool's lock is poisoned".into()))?;
        let bufs =
            SortBuffers::get(&mut pool.sort, device, cap, jobs.len(), n, passes.len(), &plan);
        let mut bytes = bufs.upload(queue, &batch, &passes, &jobs, &[(0, events)], &tiles);
        queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&detect));
        bytes += DETECT_BYTES;

        let t = bufs
            .table()
            .with(iface::TOO_LONG, &self.too_long, 4)
            .with(iface::DETECT, &self.uniform, DETECT_BYTES)
            .with(iface::PX_STATE, &self.state, 12 * cells as u64)
            .with(iface::PX_SLOTS, &self.slots, 8 * (cells * self.window) as u64)
            .with(iface::TILE_FLAGS, &self.flags, u32s(self.tiles * self.window))
            .with(iface::DETECT_PERIODS, &self.periods, 8);
        let nn = n as u64;
        let mut steps = gpu.cell_sort_steps(&bufs, t, &plan, cells as u64)?;
        // The longest chain is one pixel's events in the block: counted only when profiling.
        let chain = if gpu.profiling() { longest_cell(events, cells) } else { 0 };
        steps.push(gpu.step(
            Kernel::DetectWalk,
            &t,
            (cells as u64).div_ceil(WG as u64),
            cells as u64,
            chain,
        )?);
        let mut enc = device.create_command_encoder(&Default::default());
        enc.clear_buffer(bufs.offsets, 0, Some(padded(bufs.off_b)));
        let (enc, compute) = gpu.run_steps(enc, &steps)?;
        queue.submit([enc.finish()]);
        gpu.add_timings(|tm| {
            tm.upload_bytes += bytes;
            tm.events += nn;
            tm.groups += 1;
            tm.compute += compute;
        });
        Ok(())
    }

    /// Close the current frame block: the oldest slot is cleared and becomes current (as
    /// [`FrequencyMap::advance`](crate::detect::freq_map::FrequencyMap::advance)).
    pub fn advance(&mut self) {
        self.cur = (self.cur + 1) % self.window;
        let (slot_b, flag_b) = (8 * self.cells as u64, u32s(self.tiles));
        let mut enc = self.gpu.dev.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.slots, self.cur as u64 * slot_b, Some(slot_b));
        enc.clear_buffer(&self.flags, self.cur as u64 * flag_b, Some(flag_b));
        self.gpu.dev.queue.submit([enc.finish()]);
    }

    /// Wait for the queued work and read the map back. `Err` when, on a software adapter, a
    /// pixel had more events in one block than a walk may take (its state would be partial).
    pub fn read(&self) -> Result<GpuMapSnapshot> {
        let gpu = self.gpu;
        let mut pool = self
            .pool
            .lock()
            .map_err(|_| Error::Runtime("gpu: the buffer pool's lock is poisoned".into()))?;
        let enc = gpu.dev.device.create_command_encoder(&Default::default());
        let parts = [
            (Part::DetectState, &self.state, 12 * self.cells as u64),
            (Part::DetectSlots, &self.slots, 8 * (self.cells * self.window) as u64),
            (Part::DetectFlags, &self.flags, u32s(self.tiles * self.window)),
            (Part::DetectPeriods, &self.periods, 8),
            (Part::TooLong, &self.too_long, 4),
        ];
        let (mut got, times) = read_back(&gpu.dev, &mut pool.staging, enc, &parts)?;
        gpu.add_timings(|t| {
            t.compute += times.wait;
            t.readback += times.copy_out;
        });
        if got.take(Part::TooLong)?.first().copied().unwrap_or(0) != 0 {
            return Err(Error::Runtime(format!("gpu: a pixel had more than {} events in one frame block, more than a walk may take on {}", gpu.walk_limit, gpu.adapter())));
        }
        let words = |v: Vec<u32>, k: usize| -> Vec<u32> { v.into_iter().take(k).collect() };
        let st = words(got.take(Part::DetectState)?, 3 * self.cells);
        let sl = words(got.take(Part::DetectSlots)?, 2 * self.cells * self.window);
        let periods = got.take(Part::DetectPeriods)?;
        Ok(GpuMapSnapshot {
            states: st
                .chunks_exact(3)
                .map(|c| PixelState { on: c[0], hit: c[1], prev_flags: c[2] })
                .collect(),
            slots: sl.chunks_exact(2).map(|c| Slot { counts: c[0], sum: c[1] }).collect(),
            tile_flags: words(got.take(Part::DetectFlags)?, self.tiles * self.window),
            current_slot: self.cur,
            periods_recorded: periods.first().copied().unwrap_or(0) as u64
                | (periods.get(1).copied().unwrap_or(0) as u64) << 32,
        })
    }
}

/// The most events of one cell among `events`.
fn longest_cell(events: &[JobEvent], cells: usize) -> u64 {
    let mut counts = vec![0u32; cells];
    let mut best = 0;
    for e in events {
        if let Some(c) = counts.get_mut(e.index()) {
            *c += 1;
            best = best.max(*c);
        }
    }
    best as u64
}
