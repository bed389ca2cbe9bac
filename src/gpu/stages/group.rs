//! One group on the device: upload its jobs, events and work lists, record every stage,
//! and read back what the finishing step needs; the rotor histograms' second round.

use super::layout::{cell_tiles, job_intervals, job_local_order, longest_piece, sort_tiles, valid_events};
use super::record::Step;
use super::{u32s, GpuStages, GroupOutputs, Want, BATCH_BYTES, JOB_BYTES, PASS_BYTES};
use crate::error::Result;
use crate::gpu::bindings::Table;
use crate::gpu::interface::{self as iface, Batch, Pass, NO_OUTPUT, SELECT_HIST_WORDS, SELECT_ROUNDS, SELECT_STATE_WORDS, TILE, WG};
use crate::gpu::kernels::Kernel;
use crate::gpu::pool::{padded, Pool, UNIFORM_STRIDE};
use crate::gpu::readback::{read_back, Part};
use crate::rpm::{JobDesc, JobEvent, StageParams};
use std::time::Instant;

impl GpuStages {
    /// Upload a group, run its stages, read back what `want` asks for.
    pub(super) fn pass_stages<'b>(&self, pool: &'b mut Pool, jobs: &[JobDesc], events: &[JobEvent], params: &StageParams, want: Want) -> Result<GroupOutputs> {
        let (device, queue) = (&self.dev.device, &self.dev.queue);
        let cap = self.binding_cap();
        let n_jobs = jobs.len();
        let n = events.len();
        let map_len = jobs.last().map_or(0, |d| d.map_offset as usize + d.pixels());
        let bins = params.bins as usize;
        let tile = TILE as usize;
        let cell_tiles = cell_tiles(jobs);
        // The sort: TILE events of one job per workgroup, one pass per 8 bits of the largest
        // cell index of a box with events.
        let sort_tiles = sort_tiles(jobs);
        let n_tiles = sort_tiles.len();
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
            n_sort_tiles: n_tiles as u32,
            walk_limit: self.walk_limit,
            ..Batch::default()
        };
        let largest_cell = jobs.iter().filter(|d| d.event_count > 0).map(|d| d.pixels() as u32 - 1).max();
        let sort_passes = largest_cell.map_or(0, |c| (u32::BITS - c.leading_zeros()).div_ceil(8).max(1));
        let count_len = WG as usize * n_tiles;
        let mut passes: Vec<Pass> = Vec::new();
        let mut pass_of = |p: Pass| {
            passes.push(p);
            passes.len() as u64 - 1
        };
        // The counts in the second half become the starts (first half) and ends (second half).
        let scan_cells = pass_of(scan_pass(map_len, map_len, 0, map_len as u32));
        let sort: Vec<(u64, u64)> = (0..sort_passes)
            .map(|p| {
                let sort = pass_of(Pass { shift: 8 * p, first: (p == 0) as u32, last: (p + 1 == sort_passes) as u32, n_tiles: n_tiles as u32, ..Pass::default() });
                let scan = pass_of(scan_pass(count_len, 0, 0, NO_OUTPUT));
                (sort, scan)
            })
            .collect();
        let rounds: Vec<u64> = (0..SELECT_ROUNDS).map(|round| pass_of(Pass { round, ..Pass::default() })).collect();
        let walks = [pass_of(Pass::default()), pass_of(Pass { walk_cuts: 1, ..Pass::default() })];
        let scan_intervals = pass_of(scan_pass(n_jobs, 0, n_jobs, NO_OUTPUT));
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
        let jobs_b = JOB_BYTES * n_jobs as u64;
        let jobs_buf = pool.jobs.get(device, jobs_b, cap);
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
            let bytes = BATCH_BYTES + passes.len() as u64 * PASS_BYTES + jobs_b + ev_b + tiles_b + sort_tiles_b;
            self.add_timings(|t| t.upload_bytes += bytes);
            self.upload_time(t_upload)?
        };

        let (enc, compute) = {
            let t = Table::default()
                .with(iface::BATCH, ubatch, BATCH_BYTES)
                .with(iface::JOBS, jobs_buf, jobs_b)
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
    pub(super) fn pass_rotors(&self, pool: &mut Pool, n_jobs: usize, n_events: usize, n_events_valid: u64, params: &StageParams, labels: &[u32], rotor_base: &[u32], n_rotors: usize) -> Result<(Vec<u32>, Vec<u32>)> {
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
        let jobs_buf = pool.jobs.get(device, JOB_BYTES * n_jobs as u64, cap);
        let offsets = pool.offsets.get(device, u32s(2 * map_len), cap);
        let ev_b = 8 * n_events as u64;
        let sorted = pool.sorted.get(device, ev_b, cap);
        let table = Table::default()
            .with(iface::BATCH, ubatch, BATCH_BYTES)
            .with(iface::JOBS, jobs_buf, JOB_BYTES * n_jobs as u64)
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
