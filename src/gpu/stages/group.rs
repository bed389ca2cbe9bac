//! One group on the device: upload its jobs, events and work lists, record every stage,
//! and read back what the finishing step needs; the rotor histograms' second round.

use super::cell_sort::{scan_pass, SortBuffers, SortPasses};
use super::layout::{
    cell_tiles, group_cells, group_slots, job_intervals, job_local_order, job_slots, sort_tiles,
    GroupInput,
};
use super::{u32s, GpuStages, GroupOutputs, WantedOutputs, BATCH_BYTES, JOB_BYTES, PASS_BYTES};
use crate::error::Result;
use crate::gpu::bindings::BindingTable;
use crate::gpu::interface::{
    self as iface, Batch, Pass, NO_OUTPUT, SELECT_HIST_WORDS, SELECT_ROUNDS, SELECT_STATE_WORDS, WG,
};
use crate::gpu::kernels::Kernel;
use crate::gpu::pool::{padded, BufferPool, UNIFORM_STRIDE};
use crate::gpu::readback::{read_back, submit_read_back, Part, PendingReadback};
use crate::rpm::{JobDesc, StageParams};
use std::time::{Duration, Instant};

/// A group whose stages are submitted, with the read-back of their results, and not waited
/// for yet.
pub(super) struct PendingGroup {
    readback: PendingReadback,
    want: WantedOutputs,
    /// The refined method's compacted intervals, read back once their total is known.
    compact: wgpu::Buffer,
    upload: Duration,
    compute: Duration,
}

impl GpuStages {
    /// Upload a group, run its stages, read back what `want` asks for. `chain` is the cell
    /// walks' longest chain (measured by the caller when profiling, 0 otherwise).
    pub(super) fn pass_stages(
        &self,
        pool: &mut BufferPool,
        input: &GroupInput,
        params: &StageParams,
        want: WantedOutputs,
        chain: u64,
    ) -> Result<GroupOutputs> {
        let pending = self.submit_stages(pool, input, params, want, chain)?;
        self.collect_stages(pool, &input.jobs, pending)
    }

    /// [`GpuStages::pass_stages`] up to the submission: the group's uploads, dispatches and
    /// read-back copies are queued, and the host is free to upload the next group (into
    /// another pool) while the device runs this one.
    pub(super) fn submit_stages<'b>(
        &self,
        pool: &'b mut BufferPool,
        input: &GroupInput,
        params: &StageParams,
        want: WantedOutputs,
        chain: u64,
    ) -> Result<PendingGroup> {
        let (device, queue) = (&self.dev.device, &self.dev.queue);
        let cap = self.binding_cap();
        let jobs = &input.jobs[..];
        let n_jobs = jobs.len();
        let (n, map_len) = (group_slots(jobs), group_cells(jobs));
        let bins = params.bins as usize;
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
        let largest_cell =
            jobs.iter().filter(|d| d.event_count > 0).map(|d| d.pixels() as u32 - 1).max();
        let mut passes: Vec<Pass> = Vec::new();
        let plan = SortPasses::push(&mut passes, map_len, largest_cell, n_tiles);
        let mut pass_of = |p: Pass| {
            passes.push(p);
            passes.len() as u64 - 1
        };
        let rounds: Vec<u64> =
            (0..SELECT_ROUNDS).map(|round| pass_of(Pass { round, ..Pass::default() })).collect();
        let walks = [pass_of(Pass::default()), pass_of(Pass { walk_cuts: 1, ..Pass::default() })];
        let scan_intervals = pass_of(scan_pass(n_jobs, 0, n_jobs, NO_OUTPUT));
        let total_events = job_slots(jobs);

        let (thr_bytes, hist_b) = (16 * n_jobs as u64, u32s(n_jobs * bins));
        let (state_b, shist_b) =
            (u32s(n_jobs * SELECT_STATE_WORDS as usize), u32s(n_jobs * SELECT_HIST_WORDS as usize));
        let tiles_b = 8 * cell_tiles.len() as u64;
        let iv_b = if want.refined.is_some() { 16 * n as u64 } else { 0 };
        let bufs = SortBuffers::get(&mut pool.sort, device, cap, n_jobs, n, passes.len(), &plan);
        let (map_b, off_b, ev_b) = (bufs.map_b, bufs.off_b, bufs.ev_b);
        let tiles_buf = pool.cell_tiles.get(device, tiles_b, cap);
        let state = pool.select_state.get(device, state_b, cap);
        let shist = pool.select_hist.get(device, shist_b, cap);
        let thr_paper = pool.thr.get(device, thr_bytes, cap);
        let thr_refined = pool.thr_refined.get(device, thr_bytes, cap);
        let hist = pool.hist.get(device, hist_b, cap);
        let icount = pool.interval_count.get(device, u32s(2 * n_jobs), cap);
        let compact = pool.intervals_compact.get(device, iv_b, cap);
        let intervals = pool.intervals.get(device, iv_b, cap);
        let too_long = pool.too_long.get(device, u32s(n_jobs), cap);
        let (kept_b, takes_b) = (8 * input.kept_len as u64, 8 * input.takes.len() as u64);
        let kept = pool.kept.get(device, kept_b, cap);
        let takes = pool.job_takes.get(device, takes_b, cap);

        let t_upload = Instant::now();
        let upload = {
            let mut bytes =
                bufs.upload(queue, &batch, &passes, jobs, &input.host_events, &sort_tiles);
            if !cell_tiles.is_empty() {
                queue.write_buffer(tiles_buf, 0, bytemuck::cast_slice(&cell_tiles));
                bytes += tiles_b;
            }
            let mut at = 0;
            for k in &input.kept {
                queue.write_buffer(kept, at, bytemuck::cast_slice(k));
                at += 8 * k.len() as u64;
            }
            if !input.takes.is_empty() {
                queue.write_buffer(takes, 0, bytemuck::cast_slice(&input.takes));
            }
            bytes += kept_b + takes_b;
            self.add_timings(|t| t.upload_bytes += bytes);
            self.upload_time(t_upload)?
        };

        let (enc, compute) = {
            let t = bufs
                .table()
                .with(iface::THR, thr_paper, thr_bytes)
                .with(iface::THR_REFINED, thr_refined, thr_bytes)
                .with(iface::HIST, hist, hist_b)
                .with(iface::INTERVAL_COUNT, icount, u32s(2 * n_jobs))
                .with(iface::INTERVALS_COMPACT, compact, iv_b)
                .with(iface::INTERVALS, intervals, iv_b)
                .with(iface::TOO_LONG, too_long, u32s(n_jobs))
                .with(iface::CELL_TILES, tiles_buf, tiles_b)
                .with(iface::SELECT_STATE, state, state_b)
                .with(iface::SELECT_HIST, shist, shist_b)
                .with(iface::KEPT, kept, kept_b)
                .with(iface::JOB_TAKES, takes, takes_b);
            let with_pass = |t: BindingTable<'b>, k: u64| bufs.on_pass(t, k);
            let (cells, items) = (map_len as u64, iface::ITEMS as u64);
            let mut steps = Vec::new();
            if !input.takes.is_empty() {
                // Ranged jobs' slots from their candidates, before anything reads the slots.
                let slots = n as u64;
                steps.push(self.step(Kernel::JobTake, &t, slots.div_ceil(WG as u64), slots, 1)?);
            }
            steps.extend(self.cell_sort_steps(&bufs, t, &plan, cells)?);
            let n_ct = cell_tiles.len() as u64;
            steps.push(self.step(Kernel::ThresholdStats, &t, n_ct, cells, items)?);
            for &k in &rounds {
                let t = with_pass(t, k);
                steps.push(self.step(Kernel::ThresholdHist, &t, n_ct, cells, items)?);
                steps.push(self.step(
                    Kernel::ThresholdSelect,
                    &t,
                    n_jobs as u64,
                    n_jobs as u64 * WG as u64,
                    1,
                )?);
            }
            let t_refined = t.with(iface::THR, thr_refined, thr_bytes);
            for (kernel, t) in std::iter::once((Kernel::PeriodHist, t))
                .chain(want.refined.map(|_| (Kernel::BurstIntervals, t_refined)))
            {
                // The refined method's cells are those of its own threshold.
                steps.extend(self.walk_steps(
                    kernel,
                    &with_pass(t, walks[0]),
                    &with_pass(t, walks[1]),
                    cells,
                    total_events,
                    chain,
                )?);
            }
            if want.refined.is_some() {
                // Each job's intervals from its start in the compacted buffer: a scan of the counts.
                self.scan_steps(
                    &mut steps,
                    &bufs,
                    t,
                    (icount, u32s(2 * n_jobs)),
                    n_jobs as u64,
                    scan_intervals,
                )?;
                steps.push(self.step(
                    Kernel::CompactIntervals,
                    &t,
                    n_tiles as u64,
                    total_events,
                    items,
                )?);
            }
            let mut enc = device.create_command_encoder(&Default::default());
            for (buf, bytes) in [
                (bufs.freq, map_b),
                (bufs.offsets, off_b),
                (state, state_b),
                (shist, shist_b),
                (hist, hist_b),
                (icount, u32s(2 * n_jobs)),
                (too_long, u32s(n_jobs)),
            ] {
                enc.clear_buffer(buf, 0, Some(padded(bytes)));
            }
            self.run_steps(enc, &steps)?
        };

        let mut parts: Vec<(Part, &wgpu::Buffer, u64)> = vec![
            (Part::Thr, thr_paper, thr_bytes),
            (Part::Hist, hist, hist_b),
            (Part::TooLong, too_long, u32s(n_jobs)),
        ];
        if want.map {
            parts.push((Part::Map, bufs.freq, map_b));
        }
        if want.sorted {
            parts.extend([(Part::Offsets, bufs.offsets, off_b), (Part::Sorted, bufs.sorted, ev_b)]);
        }
        if want.refined.is_some() {
            parts.extend([
                (Part::ThrRefined, thr_refined, thr_bytes),
                (Part::IntervalCount, icount, u32s(2 * n_jobs)),
            ]);
        }
        // The submission counts as compute: a software adapter may run the work inside it.
        let t_submit = Instant::now();
        let readback = submit_read_back(&self.dev, &mut pool.staging, enc, &parts);
        Ok(PendingGroup {
            readback,
            want,
            compact: compact.clone(),
            upload,
            compute: compute + t_submit.elapsed(),
        })
    }

    /// Wait for a submitted group (`jobs`: its jobs, as submitted) and put its results in
    /// each job's layout; the refined intervals come in a second read-back.
    pub(super) fn collect_stages(
        &self,
        pool: &mut BufferPool,
        jobs: &[JobDesc],
        pending: PendingGroup,
    ) -> Result<GroupOutputs> {
        let PendingGroup { readback, want, compact, upload, compute } = pending;
        let (n_jobs, n, map_len) = (jobs.len(), group_slots(jobs), group_cells(jobs));
        let (mut got, times) = readback.wait(&self.dev)?;
        self.add_timings(|t| {
            t.upload += upload;
            t.compute += compute + times.wait;
            t.readback += times.copy_out;
            t.groups += 1;
            t.jobs += n_jobs as u64;
            t.events += n as u64;
        });
        let mut out = GroupOutputs {
            thr: got.take_quads(Part::Thr)?,
            hist: got.take(Part::Hist)?,
            too_long: got.take(Part::TooLong)?,
            ..Default::default()
        };
        if want.map {
            out.map = Some(got.take(Part::Map)?);
        }
        if want.sorted {
            let (offsets, sorted) = job_local_order(
                jobs,
                map_len,
                n,
                got.take(Part::Offsets)?,
                got.take(Part::Sorted)?,
            );
            (out.offsets, out.sorted) = (Some(offsets), Some(sorted));
        }
        if want.refined.is_some() {
            out.thr_refined = Some(got.take_quads(Part::ThrRefined)?);
            // Only now is the intervals' total known: a second read-back of just those.
            let counts = got.take(Part::IntervalCount)?;
            let total = counts.last().map_or(0, |&base| base as u64 + counts[n_jobs - 1] as u64);
            let enc = self.dev.device.create_command_encoder(&Default::default());
            let (mut more, times) = read_back(
                &self.dev,
                &mut pool.staging,
                enc,
                &[(Part::IntervalsCompact, &compact, 16 * total)],
            )?;
            self.add_timings(|t| {
                t.compute += times.wait;
                t.readback += times.copy_out;
            });
            out.intervals =
                Some(job_intervals(jobs, &counts, &more.take(Part::IntervalsCompact)?)?);
        }
        Ok(out)
    }

    /// Per (job, rotor) histograms of a group whose stages just ran (its sorted events and
    /// offsets are still on the device). `labels` covers the group's map cells ([`NONE`]: none).
    #[allow(clippy::too_many_arguments)] // the group's sizes and its rotor layout
    pub(super) fn pass_rotors(
        &self,
        pool: &mut BufferPool,
        n_jobs: usize,
        n_events: usize,
        n_events_valid: u64,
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
        self.add_timings(|t| t.upload_bytes += u32s(map_len) + u32s(n_jobs));
        let upload = self.upload_time(t)?;
        let ubatch = pool.sort.batch.get(device, BATCH_BYTES, cap);
        let jobs_buf = pool.sort.jobs.get(device, JOB_BYTES * n_jobs as u64, cap);
        let offsets = pool.sort.offsets.get(device, u32s(2 * map_len), cap);
        let ev_b = 8 * n_events as u64;
        let sorted = pool.sort.sorted.get(device, ev_b, cap);
        let table = BindingTable::default()
            .with(iface::BATCH, ubatch, BATCH_BYTES)
            .with(iface::JOBS, jobs_buf, JOB_BYTES * n_jobs as u64)
            .with(iface::OFFSETS, offsets, u32s(2 * map_len))
            .with(iface::SORTED, sorted, ev_b)
            .with(iface::HIST, hist, hist_b)
            .with(iface::LABELS, lab, u32s(map_len))
            .with(iface::ROTOR_BASE, base, u32s(n_jobs))
            .with(iface::TOO_LONG, too_long, u32s(n_jobs));
        // This pass's own walk parameters, over the stage pass's (which has finished).
        let upass = pool.sort.passes.get(device, 2 * UNIFORM_STRIDE, cap);
        for (k, walk_cuts) in [0u32, 1].into_iter().enumerate() {
            queue.write_buffer(
                upass,
                k as u64 * UNIFORM_STRIDE,
                bytemuck::bytes_of(&Pass { walk_cuts, ..Pass::default() }),
            );
        }
        let on_pass = |k: u64| table.at(iface::PASS, upass, k * UNIFORM_STRIDE, PASS_BYTES);
        let steps = self.walk_steps(
            Kernel::RotorHist,
            &on_pass(0),
            &on_pass(1),
            map_len as u64,
            n_events_valid,
            0,
        )?;
        let mut enc = device.create_command_encoder(&Default::default());
        enc.clear_buffer(hist, 0, Some(padded(hist_b)));
        let (enc, compute) = self.run_steps(enc, &steps)?;
        // The flags still hold the stage pass's, so this is their union.
        let (mut got, times) = read_back(
            &self.dev,
            &mut pool.staging,
            enc,
            &[(Part::RotorHist, hist, hist_b), (Part::TooLong, too_long, u32s(n_jobs))],
        )?;
        self.add_timings(|t| {
            t.upload += upload;
            t.compute += compute + times.wait;
            t.readback += times.copy_out;
        });
        Ok((got.take(Part::RotorHist)?, got.take(Part::TooLong)?))
    }
}
