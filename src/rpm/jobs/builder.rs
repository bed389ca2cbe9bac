//! The job builder: streams the events once, keeps each track's in its buffer, starts and
//! retires jobs in plan order, and hands out batches of finished jobs.

use super::layout::{JobBatch, JobDesc, JobEvent, JobRange};
use super::live_job::LiveJob;
use super::plan::{JobSpec, MAX_JOB_PIXELS};
use super::ranges::{rangeable, StreamWriter};
use super::take::take_events;
use super::track_buffer::*;
use super::BuildStats;
use crate::events::EventBatch;
use crate::rpm::config::{RpmConfig, StageParams};

/// A job on its way into a batch.
pub(super) struct Retiring {
    job: LiveJob,
    /// Its box size, pixels.
    width: u32,
    height: u32,
    /// The events it tests: the slots it owns in the batch.
    candidates: usize,
}

/// Streams events once and hands out batches of finished jobs, in plan order.
///
/// Memory: per track, the events inside the union box of its live jobs since the oldest live
/// job started, plus the batch being built; events outside every live box are dropped at once.
pub struct JobBuilder {
    pub(super) params: StageParams,
    pub(super) window_us: i64,
    pub(super) lookback_us: i64,
    pub(super) slack: i64,
    pub(super) batch_events: usize,
    pub(super) batch_jobs: usize,
    pub(super) plan: std::vec::IntoIter<JobSpec>,
    pub(super) next_planned: Option<JobSpec>,
    pub(super) live: Vec<LiveJob>,
    pub(super) tracks: Vec<TrackBuf>,
    /// The tracks' emptied chunks.
    pub(super) pool: ChunkPool,
    /// Track id → index into `tracks`.
    pub(super) track_index: std::collections::HashMap<u32, usize>,
    /// Jobs past their end, in plan order, not yet retired: they retire when a batch is
    /// taken, a batch's worth at a time, so that jobs finishing together (one per drone) do
    /// not all hold copies of their events at once.
    pub(super) finished: std::collections::VecDeque<LiveJob>,
    /// Finished jobs, appended as they retire.
    pub(super) building: Option<JobBatch>,
    /// Slots of `building.events` in use; past them its buffer holds stale events of an
    /// earlier batch (the buffer is reused without clearing, see `append_group`).
    pub(super) building_used: usize,
    /// Full batches (u32 offsets would overflow) waiting to be taken, before `building`.
    pub(super) sealed: std::collections::VecDeque<JobBatch>,
    pub(super) max_t: i64,
    pub(super) next_change: i64,
    pub(super) stats: BuildStats,
    pub(super) spare_batch: Option<JobBatch>,
    /// Build jobs as ranges of their track's stream ([`super::ranges`]) for a device.
    pub(super) ranges: bool,
    /// Per track, the writer of its stream in the batch being built.
    stream_writers: Vec<StreamWriter>,
}

/// Event × track tests in a segment above which tracks take their events in parallel.
pub(super) const PAR_KEEP_WORK: usize = 1 << 15;

/// Fewest events of a segment in one part of a track's parallel keep
/// ([`TrackBuf::keep_inside_par`]).
pub(super) const KEEP_PART: usize = 1 << 13;

/// Tracks with live boxes from which a segment's events are kept row by row
/// ([`keep_by_rows`]) instead of track by track.
pub(super) const ROW_BIN_TRACKS: usize = 4;

/// Candidates of a group of finishing jobs above which they take their events in parallel.
pub(super) const PAR_TAKE_WORK: usize = 1 << 14;

/// Fewest candidates in a parallel piece of one job's take ([`take_events`]).
pub(super) const TAKE_PIECE: usize = 1 << 13;

impl JobBuilder {
    pub fn new(plan: Vec<JobSpec>, cfg: &RpmConfig) -> Self {
        let mut track_index = std::collections::HashMap::new();
        let mut tracks = Vec::new();
        let pool = ChunkPool::default();
        for j in &plan {
            track_index.entry(j.meta.track_id).or_insert_with(|| {
                tracks.push(TrackBuf::new(pool.clone()));
                tracks.len() - 1
            });
        }
        let mut plan = plan.into_iter();
        let next_planned = plan.next();
        let mut b = JobBuilder {
            params: StageParams::new(cfg),
            window_us: cfg.window_us,
            lookback_us: cfg.lookback_us,
            slack: cfg.reorder_slack_us,
            batch_events: cfg.batch_events.max(1),
            batch_jobs: cfg.batch_jobs.max(1),
            plan,
            next_planned,
            live: Vec::new(),
            tracks,
            pool,
            track_index,
            building: None,
            building_used: 0,
            finished: Default::default(),
            sealed: Default::default(),
            max_t: i64::MIN,
            next_change: i64::MIN,
            stats: BuildStats::default(),
            spare_batch: None,
            ranges: false,
            stream_writers: Vec::new(),
        };
        b.next_change = b.compute_next_change();
        b
    }

    /// Build jobs as ranges of their track's kept events, taken by the device
    /// ([`super::ranges`]), instead of taking each job's events on the host.
    pub fn set_job_ranges(&mut self, on: bool) {
        self.ranges = on;
    }

    pub fn stats(&self) -> BuildStats {
        self.stats
    }

    /// Assign a batch of events (in file order) to the live jobs that contain them.
    pub fn push(&mut self, ev: &EventBatch) {
        self.stats.events_seen += ev.len() as u64;
        let n = ev.len();
        let (t, x, y, p) = (&ev.t[..n], &ev.x[..n], &ev.y[..n], &ev.p[..n]);
        let mut i = 0;
        while i < n {
            // The live set only changes when the newest time reaches `next_change`, so the
            // events before that see fixed track boxes: find that segment, then keep its events
            // track by track in tight loops.
            let (len, max_t, late) =
                scan_segment(&t[i..], self.next_change, self.slack, self.max_t);
            let end = i + len;
            self.max_t = max_t;
            self.stats.late_events += late;
            // Tracks are independent: on a long segment they take their events in parallel
            // (the same events per track whatever the thread count).
            let (seg_t, seg_x, seg_y, seg_p) = (&t[i..end], &x[i..end], &y[i..end], &p[i..end]);
            let active = self.tracks.iter().filter(|tb| tb.rect.2 > 0).count();
            if active >= ROW_BIN_TRACKS {
                // Many drones: each event meets only the boxes on its row. Groups of tracks
                // scan the segment in parallel (each group's tracks get the same events).
                use rayon::prelude::*;
                let mut act: Vec<&mut TrackBuf> =
                    self.tracks.iter_mut().filter(|tb| tb.rect.2 > 0).collect();
                let groups = rayon::current_num_threads().clamp(1, active / ROW_BIN_TRACKS);
                let size = active.div_ceil(groups);
                act.par_chunks_mut(size).for_each(|g| keep_by_rows(g, seg_t, seg_x, seg_y, seg_p));
            } else if (end - i) * active >= PAR_KEEP_WORK && rayon::current_num_threads() > 1 {
                // Each track on the threads it can have (a drone or two on many cores: the
                // tracks' events cut into parts too).
                use rayon::prelude::*;
                let parts = (rayon::current_num_threads() / active).min((end - i) / KEEP_PART);
                self.tracks.par_iter_mut().filter(|tb| tb.rect.2 > 0).for_each(|tb| {
                    if parts >= 2 {
                        tb.keep_inside_par(seg_t, seg_x, seg_y, seg_p, parts);
                    } else {
                        tb.keep_inside(seg_t, seg_x, seg_y, seg_p);
                    }
                });
            } else {
                for tb in self.tracks.iter_mut().filter(|tb| tb.rect.2 > 0) {
                    tb.keep_inside(seg_t, seg_x, seg_y, seg_p);
                }
            }
            self.note_track_memory();
            if end < n {
                // `next_change > max_t`, so this event is the newest: it moves the live set.
                self.max_t = t[end];
                self.update_live();
            }
            i = end;
        }
    }

    /// End of stream: every remaining job (also those never reached) is finished.
    pub fn finish(&mut self) {
        let rest: Vec<JobSpec> =
            self.next_planned.take().into_iter().chain(self.plan.by_ref()).collect();
        for spec in rest {
            let job = self.new_live(spec);
            self.live.push(job);
        }
        let all = std::mem::take(&mut self.live);
        self.mark_finished(all);
        for tb in &mut self.tracks {
            tb.rect = (0, 0, 0, 0);
        }
        self.next_change = i64::MAX;
    }

    /// A batch of finished jobs when enough have gathered (or any, with `force`). Finished
    /// jobs retire here, until the batch is full.
    pub fn take_batch(&mut self, force: bool) -> Option<JobBatch> {
        if let Some(b) = self.sealed.pop_front() {
            return Some(b);
        }
        if self.fill_batch() {
            // A batch sealed while filling (u32 offsets) holds earlier jobs: it goes first.
            return self.sealed.pop_front().or_else(|| self.take_building());
        }
        match &self.building {
            Some(b) if force && !b.is_empty() => self.take_building(),
            _ => None,
        }
    }

    /// The batch being built, its events cut after its last job's.
    pub(super) fn take_building(&mut self) -> Option<JobBatch> {
        let mut b = self.building.take()?;
        let end = b.jobs.last().map_or(0, |d| (d.event_offset + d.event_count) as usize);
        b.events.truncate(end);
        self.building_used = 0;
        Some(b)
    }

    /// Retire finished jobs into the batch being built until it is full (true) or none are
    /// left (false); a full batch waits for [`JobBuilder::take_batch`]. The streaming loops
    /// call this beside the decoding of the next events, so retiring overlaps with reading.
    pub fn fill_batch(&mut self) -> bool {
        loop {
            if !self.sealed.is_empty() {
                return true;
            }
            let (events, jobs) =
                self.building.as_ref().map_or((0, 0), |b| (self.building_used, b.len()));
            if jobs > 0 && (events >= self.batch_events || jobs >= self.batch_jobs) {
                return true;
            }
            if self.finished.is_empty() {
                return false;
            }
            // The next jobs whose candidates fit the batch's room (at least one).
            let room = self.batch_events - events;
            let (mut n, mut cand) = (0, 0);
            for j in self.finished.iter().take(self.batch_jobs - jobs) {
                let c = j.candidates(&self.tracks[j.track]);
                if n > 0 && cand + c > room {
                    break;
                }
                (n, cand) = (n + 1, cand + c);
            }
            let group: Vec<LiveJob> = self.finished.drain(..n).collect();
            self.retire_all(group);
        }
    }

    /// Jobs past their end: they take the events kept until now when they retire.
    pub(super) fn mark_finished(&mut self, jobs: Vec<LiveJob>) {
        for mut j in jobs {
            let tb = &self.tracks[j.track];
            j.end = tb.base + tb.fill;
            self.finished.push_back(j);
        }
    }

    /// Hand back a processed batch so its buffers serve the next one.
    pub fn recycle(&mut self, batch: JobBatch) {
        self.spare_batch = Some(batch);
    }

    pub(super) fn new_live(&mut self, spec: JobSpec) -> LiveJob {
        let track = self.track_index.get(&spec.meta.track_id).copied().unwrap_or(0);
        let tb = &self.tracks[track];
        LiveJob {
            t_lo: spec.meta.t_k - self.window_us - self.lookback_us,
            start: tb.base + tb.fill,
            end: usize::MAX,
            track,
            spec,
        }
    }

    /// The box a job indexes: its clipped box, or empty (counted) when it has more pixels than
    /// a [`JobEvent::pixel`] can index.
    pub(super) fn job_box(&mut self, s: &JobSpec) -> (u32, u32) {
        let (width, height) = (s.x1 - s.x0, s.y1 - s.y0);
        if width as u64 * height as u64 > MAX_JOB_PIXELS {
            self.stats.oversized_jobs += 1;
            return (0, 0);
        }
        (width, height)
    }

    /// Retire finished jobs in plan order: each takes its events from its track buffer (box
    /// and span test, sorted by time, stable) straight into the batch being built, in parallel
    /// when there is enough work (disjoint slices, the same batches for any thread count).
    pub(super) fn retire_all(&mut self, jobs: Vec<LiveJob>) {
        let mut group: Vec<Retiring> = Vec::with_capacity(jobs.len());
        let (mut events_end, mut map_end) = self
            .building
            .as_ref()
            .map_or((0, 0), |b| (self.building_used as u64, b.map_len as u64));
        for job in jobs {
            let dims = self.job_box(&job.spec);
            let cand = job.candidates(&self.tracks[job.track]);
            // Offsets into the batch's events and maps are u32: a batch that cannot take this
            // job whole is sealed (after the jobs before it) and a new one started.
            events_end += cand as u64;
            map_end += dims.0 as u64 * dims.1 as u64;
            let has_jobs =
                !group.is_empty() || self.building.as_ref().is_some_and(|b| !b.is_empty());
            if has_jobs && (events_end > u32::MAX as u64 || map_end > u32::MAX as u64) {
                self.append_group(std::mem::take(&mut group));
                let full = self.take_building();
                self.sealed.extend(full);
                (events_end, map_end) = (cand as u64, dims.0 as u64 * dims.1 as u64);
            }
            group.push(Retiring { job, width: dims.0, height: dims.1, candidates: cand });
        }
        self.append_group(group);
    }

    /// Append jobs that fit the batch being built (u32 offsets checked by the caller).
    pub(super) fn append_group(&mut self, group: Vec<Retiring>) {
        if group.is_empty() {
            return;
        }
        let params = self.params;
        let batch_events = self.batch_events;
        let fresh = self.building.is_none();
        let batch = self.building.get_or_insert_with(|| {
            let mut b = self.spare_batch.take().unwrap_or_default();
            b.params = params;
            b.jobs.clear();
            b.meta.clear();
            // `events` is not cleared: every slot a job owns is written before it is read, so
            // the reused buffer is zeroed only where it grows (no memset per batch).
            b.map_len = 0;
            b.ranges.clear();
            for k in &mut b.streams {
                k.clear();
            }
            b
        });
        if fresh {
            for w in &mut self.stream_writers {
                w.clear();
            }
        }
        if self.ranges {
            let n = self.tracks.len();
            if batch.streams.len() < n {
                batch.streams.resize_with(n, Default::default);
            }
            if self.stream_writers.len() < n {
                self.stream_writers.resize_with(n, Default::default);
            }
        }
        let base = self.building_used;
        let total: usize = group.iter().map(|g| g.candidates).sum();
        // Capacity is reserved exactly: one batch's worth up front, more only for a group that
        // runs past it, so a batch holds at most `batch_events + J` slots (no doubling).
        let need = base + total;
        if batch.events.len() < need {
            if batch.events.capacity() < need {
                let want = need.max(batch_events.min(u32::MAX as usize));
                batch.events.reserve_exact(want - batch.events.len());
            }
            batch.events.resize(need, JobEvent::default());
        }
        let mut slices: Vec<&mut [JobEvent]> = Vec::with_capacity(group.len());
        let mut rest = &mut batch.events[base..need];
        for g in &group {
            let (mine, tail) = rest.split_at_mut(g.candidates);
            slices.push(mine);
            rest = tail;
        }
        let tracks = &self.tracks;
        // Ranged jobs first, in plan order (each extends its track's stream): their slots are
        // the device's to fill, the host takes only the others.
        let ranged: Vec<Option<JobRange>> = group
            .iter()
            .map(|g| {
                let span = (g.job.spec.meta.t_k - g.job.t_lo) as u64;
                if !(self.ranges && g.candidates > 0 && rangeable(g.width, g.height, span)) {
                    return None;
                }
                let tb = &tracks[g.job.track];
                let (from, to) = g.job.range_in(tb);
                let r = self.stream_writers[g.job.track].append(
                    &mut batch.streams[g.job.track],
                    tb,
                    (tb.base + from, tb.base + to),
                    g.job.t_lo,
                    span,
                    &mut self.stats.kept_copied,
                );
                match r {
                    Some(_) => self.stats.ranged_jobs += 1,
                    None => self.stats.stepped_back_jobs += 1,
                }
                r.map(|r| JobRange { stream: g.job.track as u32, ..r })
            })
            .collect();
        // The jobs that finish together are few (one per drone): on several threads each job's
        // candidates are cut into pieces too (about two per thread over the group, none under
        // TAKE_PIECE), so that a thread that comes free mid-group (e.g. from decoding) shares them.
        let threads = rayon::current_num_threads();
        let parallel = total >= PAR_TAKE_WORK && threads > 1;
        let per_job = if parallel { (2 * threads).div_ceil(group.len()) } else { 1 };
        let take = |((r, dst), ranged): ((&Retiring, &mut [JobEvent]), &Option<JobRange>)| {
            if ranged.is_some() {
                // One slot per candidate, filled by the device.
                return r.candidates;
            }
            take_events(
                &r.job,
                r.width,
                r.height,
                &tracks[r.job.track],
                dst,
                per_job.min(r.candidates / TAKE_PIECE).max(1),
            )
        };
        let counts: Vec<usize> = if parallel {
            use rayon::prelude::*;
            group.par_iter().zip(slices.into_par_iter()).zip(&ranged).map(take).collect()
        } else {
            group.iter().zip(slices).zip(&ranged).map(take).collect()
        };
        // Each job keeps the slots it was given: the candidates its box and span tests rejected
        // leave a gap after its events, so nothing is moved.
        let mut at = base;
        for ((Retiring { job, width, height, candidates: cand }, count), ranged) in
            group.into_iter().zip(counts).zip(ranged)
        {
            if self.ranges {
                batch.ranges.push(ranged.unwrap_or(JobRange::HOST));
            }
            if ranged.is_none() {
                self.stats.events_assigned += count as u64;
                self.stats.slots_taken += cand as u64;
            }
            batch.jobs.push(JobDesc {
                x0: job.spec.x0,
                y0: job.spec.y0,
                width,
                height,
                event_offset: at as u32,
                event_count: count as u32,
                map_offset: batch.map_len as u32,
                _pad: 0,
            });
            batch.map_len += width as usize * height as usize;
            batch.meta.push(job.spec.meta);
            self.stats.jobs += 1;
            self.stats.max_job_candidates = self.stats.max_job_candidates.max(cand);
            at += cand;
        }
        self.building_used = need;
        self.stats.max_batch_slots = self.stats.max_batch_slots.max(batch.events.capacity());
    }

    /// The stream's newest time passed a job start or a job finish: update the live set, the
    /// tracks' union boxes, and drop kept events no live job can need.
    pub(super) fn update_live(&mut self) {
        while let Some(spec) = self.next_planned.take() {
            let t_lo = spec.meta.t_k - self.window_us - self.lookback_us;
            if t_lo >= self.max_t {
                self.next_planned = Some(spec);
                break;
            }
            let job = self.new_live(spec);
            self.live.push(job);
            self.next_planned = self.plan.next();
        }
        // Live jobs are in plan order, so those past their end form a prefix.
        let done =
            self.live.iter().take_while(|j| self.max_t > j.spec.meta.t_k + self.slack).count();
        let finished: Vec<LiveJob> = self.live.drain(..done).collect();
        self.mark_finished(finished);
        self.stats.max_live_jobs = self.stats.max_live_jobs.max(self.live.len());
        for (k, tb) in self.tracks.iter_mut().enumerate() {
            let mut u = (u32::MAX, u32::MAX, 0, 0);
            let mut oldest = tb.base + tb.fill;
            // Finished jobs not yet retired still need their events.
            for j in self.finished.iter().filter(|j| j.track == k) {
                oldest = oldest.min(j.start);
            }
            for j in self.live.iter().filter(|j| j.track == k) {
                oldest = oldest.min(j.start);
                let s = &j.spec;
                if s.x1 > s.x0 && s.y1 > s.y0 {
                    u = (u.0.min(s.x0), u.1.min(s.y0), u.2.max(s.x1), u.3.max(s.y1));
                }
            }
            tb.rect = if u.2 > 0 { (u.0, u.1, u.2 - u.0, u.3 - u.1) } else { (0, 0, 0, 0) };
            tb.drop_before(oldest);
        }
        self.note_track_memory();
        self.next_change = self.compute_next_change();
    }

    /// Record the track buffers' current fill and capacity in the stats' maxima.
    pub(super) fn note_track_memory(&mut self) {
        let (kept, slots, live) = self.tracks.iter().fold((0, 0, 0), |(k, s, n), tb| {
            (k + tb.fill, s + tb.slots(), n + (tb.slots() > 0) as usize)
        });
        let slots = slots + self.pool.slots();
        self.stats.max_track_kept = self.stats.max_track_kept.max(kept);
        self.stats.max_live_tracks = self.stats.max_live_tracks.max(live);
        self.stats.max_track_slots = self.stats.max_track_slots.max(slots);
    }

    /// The smallest newest-time at which the live set changes.
    pub(super) fn compute_next_change(&self) -> i64 {
        let start = self
            .next_planned
            .as_ref()
            .map(|s| s.meta.t_k - self.window_us - self.lookback_us + 1)
            .unwrap_or(i64::MAX);
        let end = self.live.first().map(|j| j.spec.meta.t_k + self.slack + 1).unwrap_or(i64::MAX);
        start.min(end)
    }
}
