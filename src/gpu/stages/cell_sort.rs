//! The cell sort that the RPM stages and the detector's frequency map both record: each job's
//! events counted per cell (`freq_map`), the counts scanned into each cell's range of `sorted`,
//! and the stable radix sort by cell (`pixel_sort`, one pass per 8 bits of the largest cell).
//! Its buffers, its uniform passes and its dispatches are defined here once.

use super::record::Step;
use super::{u32s, GpuStages, BATCH_BYTES, PASS_BYTES};
use crate::error::Result;
use crate::gpu::bindings::BindingTable;
use crate::gpu::interface::{self as iface, Batch, Pass, SortTile, ITEMS, NO_OUTPUT, TILE, WG};
use crate::gpu::kernels::Kernel;
use crate::gpu::pool::{SortSlots, UNIFORM_STRIDE};
use crate::rpm::{JobDesc, JobEvent};

/// The sort's uniform passes, as indices into a group's pass list.
pub(super) struct SortPasses {
    /// The scan of the cell counts into each cell's start and end.
    pub scan_cells: u64,
    /// Per sort pass: its own parameters, and those of the scan of its tile counts.
    pub sort: Vec<(u64, u64)>,
    pub n_tiles: usize,
    /// Elements of the tile counts' scan (a digit count per tile and bin).
    pub count_len: usize,
    /// Cells of the map.
    pub map_len: usize,
}

impl SortPasses {
    /// Push the sort's passes into `passes`: a map of `map_len` cells, `n_tiles` sort tiles,
    /// and `largest_cell` the largest cell index of a box with events (none: no sort pass).
    pub(super) fn push(
        passes: &mut Vec<Pass>,
        map_len: usize,
        largest_cell: Option<u32>,
        n_tiles: usize,
    ) -> Self {
        let sort_passes =
            largest_cell.map_or(0, |c| (u32::BITS - c.leading_zeros()).div_ceil(8).max(1));
        let count_len = WG as usize * n_tiles;
        let mut pass_of = |p: Pass| {
            passes.push(p);
            passes.len() as u64 - 1
        };
        // The counts in the second half become the starts (first half) and ends (second half).
        let scan_cells = pass_of(scan_pass(map_len, map_len, 0, map_len as u32));
        let sort = (0..sort_passes)
            .map(|p| {
                let sort = pass_of(Pass {
                    shift: 8 * p,
                    first: (p == 0) as u32,
                    last: (p + 1 == sort_passes) as u32,
                    n_tiles: n_tiles as u32,
                    ..Pass::default()
                });
                let scan = pass_of(scan_pass(count_len, 0, 0, NO_OUTPUT));
                (sort, scan)
            })
            .collect();
        SortPasses { scan_cells, sort, n_tiles, count_len, map_len }
    }
}

/// The parameters of a scan of `len` elements of `scan_data` from `src` into `dst` (and
/// `start + element` into `end`, unless [`NO_OUTPUT`]).
pub(super) fn scan_pass(len: usize, src: usize, dst: usize, end: u32) -> Pass {
    Pass {
        scan_len: len as u32,
        scan_src: src as u32,
        scan_dst: dst as u32,
        scan_end: end,
        scan_blocks: len.div_ceil(TILE as usize) as u32,
        ..Pass::default()
    }
}

/// A group's cell-sort buffers, sized for it, with their bound sizes.
pub(super) struct SortBuffers<'b> {
    pub batch: &'b wgpu::Buffer,
    pub passes: &'b wgpu::Buffer,
    pub jobs: &'b wgpu::Buffer,
    pub events: &'b wgpu::Buffer,
    pub freq: &'b wgpu::Buffer,
    pub offsets: &'b wgpu::Buffer,
    pub pairs: [&'b wgpu::Buffer; 2],
    pub tile_counts: &'b wgpu::Buffer,
    pub block_sums: &'b wgpu::Buffer,
    pub sorted: &'b wgpu::Buffer,
    pub sort_tiles: &'b wgpu::Buffer,
    /// Bytes of the map (`freq`), of the offsets (two words a cell), of an event array.
    pub map_b: u64,
    pub off_b: u64,
    pub ev_b: u64,
    jobs_b: u64,
    counts_b: u64,
    tiles_b: u64,
    n_events: usize,
}

impl<'b> SortBuffers<'b> {
    /// The buffers for `n_jobs` jobs, `n_events` event slots, `n_passes` uniform passes and
    /// the sort's `plan` (its map's cells among them), from `slots` (grown as needed).
    pub(super) fn get(
        slots: &'b mut SortSlots,
        device: &wgpu::Device,
        cap: u64,
        n_jobs: usize,
        n_events: usize,
        n_passes: usize,
        plan: &SortPasses,
    ) -> Self {
        let map_len = plan.map_len;
        let (map_b, off_b, ev_b) = (u32s(map_len), u32s(2 * map_len), 8 * n_events as u64);
        let jobs_b = std::mem::size_of::<JobDesc>() as u64 * n_jobs as u64;
        let (counts_b, tiles_b) =
            (u32s(plan.count_len), std::mem::size_of::<SortTile>() as u64 * plan.n_tiles as u64);
        SortBuffers {
            batch: slots.batch.get(device, BATCH_BYTES, cap),
            passes: slots.passes.get(device, n_passes as u64 * UNIFORM_STRIDE, cap),
            jobs: slots.jobs.get(device, jobs_b, cap),
            events: slots.events.get(device, ev_b, cap),
            freq: slots.freq.get(device, map_b, cap),
            offsets: slots.offsets.get(device, off_b, cap),
            pairs: [slots.pairs_a.get(device, ev_b, cap), slots.pairs_b.get(device, ev_b, cap)],
            tile_counts: slots.tile_counts.get(device, counts_b, cap),
            block_sums: slots.block_sums.get(device, u32s(TILE as usize), cap),
            sorted: slots.sorted.get(device, ev_b, cap),
            sort_tiles: slots.sort_tiles.get(device, tiles_b, cap),
            map_b,
            off_b,
            ev_b,
            jobs_b,
            counts_b,
            tiles_b,
            n_events,
        }
    }

    /// Queue the group's inputs: the batch and pass uniforms, the jobs, the host's event
    /// slots (each run at its first slot) and the sort tiles. Returns the bytes written.
    pub(super) fn upload(
        &self,
        queue: &wgpu::Queue,
        batch: &Batch,
        passes: &[Pass],
        jobs: &[JobDesc],
        events: &[(u64, &[JobEvent])],
        tiles: &[SortTile],
    ) -> u64 {
        queue.write_buffer(self.batch, 0, bytemuck::bytes_of(batch));
        for (k, p) in passes.iter().enumerate() {
            queue.write_buffer(self.passes, k as u64 * UNIFORM_STRIDE, bytemuck::bytes_of(p));
        }
        let mut bytes = BATCH_BYTES + passes.len() as u64 * PASS_BYTES;
        let runs = events.iter().map(|&(at, e)| (self.events, 8 * at, bytemuck::cast_slice(e)));
        for (buffer, at, data) in [
            (self.jobs, 0, bytemuck::cast_slice(jobs)),
            (self.sort_tiles, 0, bytemuck::cast_slice(tiles)),
        ]
        .into_iter()
        .chain(runs)
        {
            if !data.is_empty() {
                queue.write_buffer(buffer, at, data);
                bytes += data.len() as u64;
            }
        }
        bytes
    }

    /// The bindings of the sort's buffers; a stage adds its own.
    pub(super) fn table(&self) -> BindingTable<'b> {
        BindingTable::default()
            .with(iface::BATCH, self.batch, BATCH_BYTES)
            .with(iface::JOBS, self.jobs, self.jobs_b)
            .with(iface::EVENTS, self.events, self.ev_b)
            .with(iface::FREQ, self.freq, self.map_b)
            .with(iface::OFFSETS, self.offsets, self.off_b)
            .with(iface::SORTED, self.sorted, self.ev_b)
            .with(iface::TILE_COUNTS, self.tile_counts, self.counts_b)
            .with(iface::BLOCK_SUMS, self.block_sums, u32s(TILE as usize))
            .with(iface::SORT_TILES, self.sort_tiles, self.tiles_b)
    }

    /// `t` with the uniform pass `k`.
    pub(super) fn on_pass(&self, t: BindingTable<'b>, k: u64) -> BindingTable<'b> {
        t.at(iface::PASS, self.passes, k * UNIFORM_STRIDE, PASS_BYTES)
    }
}

impl GpuStages {
    /// A scan of `len` elements of `data` (a buffer and the bytes bound) with the parameters
    /// of pass `k`.
    pub(super) fn scan_steps<'b>(
        &self,
        steps: &mut Vec<Step>,
        bufs: &SortBuffers<'b>,
        t: BindingTable<'b>,
        data: (&'b wgpu::Buffer, u64),
        len: u64,
        k: u64,
    ) -> Result<()> {
        let t = bufs.on_pass(t, k).with(iface::SCAN_DATA, data.0, data.1);
        let blocks = len.div_ceil(TILE as u64);
        let items = ITEMS as u64;
        steps.push(self.step(Kernel::ScanReduce, &t, blocks, len, items)?);
        steps.push(self.step(Kernel::ScanTop, &t, 1, blocks, items)?);
        steps.push(self.step(Kernel::ScanDown, &t, blocks, len, items)?);
        Ok(())
    }

    /// The cell sort's dispatches over a map of `cells` cells: the counts, their scan into the
    /// cells' ranges, then each sort pass (count, scan, scatter; pass p reads the pairs that
    /// pass p − 1 wrote, the first reads only the events). `t` holds at least
    /// [`SortBuffers::table`]'s bindings.
    pub(super) fn cell_sort_steps<'b>(
        &self,
        bufs: &SortBuffers<'b>,
        t: BindingTable<'b>,
        plan: &SortPasses,
        cells: u64,
    ) -> Result<Vec<Step>> {
        let (n, items) = (bufs.n_events as u64, ITEMS as u64);
        let mut steps = vec![self.step(Kernel::FreqMap, &t, n.div_ceil(WG as u64), n, 1)?];
        self.scan_steps(&mut steps, bufs, t, (bufs.offsets, bufs.off_b), cells, plan.scan_cells)?;
        for (p, &(sort_k, scan_k)) in plan.sort.iter().enumerate() {
            let (from, to) = (bufs.pairs[(p + 1) % 2], bufs.pairs[p % 2]);
            let t = bufs.on_pass(t, sort_k).with(iface::PAIRS_IN, from, bufs.ev_b).with(
                iface::PAIRS_OUT,
                to,
                bufs.ev_b,
            );
            steps.push(self.step(Kernel::SortCount, &t, plan.n_tiles as u64, n, items)?);
            self.scan_steps(
                &mut steps,
                bufs,
                t,
                (bufs.tile_counts, bufs.counts_b),
                plan.count_len as u64,
                scan_k,
            )?;
            steps.push(self.step(Kernel::SortScatter, &t, plan.n_tiles as u64, n, items)?);
        }
        Ok(steps)
    }
}
