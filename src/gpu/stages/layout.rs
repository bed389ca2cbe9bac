//! A group's layout on the host: the jobs rebased to the group, the rotor labels, the work
//! lists the kernels take, and the read-back results put back into each job's own layout.

use super::GpuStages;
use crate::error::{Error, Result};
use crate::gpu::interface::{SortTile, HOST_TAKEN, TILE, WALK_SEGMENT};
use crate::rpm::refined::Interval;
use crate::rpm::rotors::{RotorSplit, NONE};
use crate::rpm::{JobBatch, JobDesc, JobEvent, KeptEvent};

/// A group's inputs as the device takes them: its jobs rebased to the group, the host's event
/// slots to upload (device slot, events), and for ranged jobs their take rows and the kept
/// events they take from.
pub(super) struct GroupInput<'a> {
    pub jobs: Vec<JobDesc>,
    pub host_events: Vec<(u64, &'a [JobEvent])>,
    /// Per job `[first candidate in kept, t_lo − base]` ([`HOST_TAKEN`] first: host), empty
    /// when no job is ranged.
    pub takes: Vec<[u32; 2]>,
    pub kept: Vec<&'a [KeptEvent]>,
    pub kept_len: usize,
}

impl GpuStages {
    /// The group `range` of `batch`, rebased to start at its first job's slots and cells.
    pub(super) fn group_layout(batch: &JobBatch, range: std::ops::Range<usize>) -> GroupInput<'_> {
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
        let n_slots = group_slots(&jobs);
        let slots = |from: usize, to: usize| &batch.events[e0 as usize + from..e0 as usize + to];
        // A group of host-taken jobs only (or of a batch built without ranges) uploads its
        // slots in one write and dispatches no take.
        let ranges = batch.ranges.get(range.clone()).filter(|r| r.iter().any(|r| !r.is_host()));
        let Some(ranges) = ranges else {
            let host_events = if n_slots > 0 { vec![(0, slots(0, n_slots))] } else { vec![] };
            return GroupInput { jobs, host_events, takes: vec![], kept: vec![], kept_len: 0 };
        };
        // Each stream's candidates the group's jobs take (from the first one's to the last
        // one's), uploaded one after another: (stream, first, end, where it goes up).
        let mut spans: Vec<(u32, usize, usize, usize)> = Vec::new();
        for (d, r) in jobs.iter().zip(ranges).filter(|(_, r)| !r.is_host()) {
            let (a, b) = (r.first as usize, r.first as usize + d.event_count as usize);
            match spans.iter_mut().find(|s| s.0 == r.stream) {
                Some(s) => (s.1, s.2) = (s.1.min(a), s.2.max(b)),
                None => spans.push((r.stream, a, b, 0)),
            }
        }
        let (mut kept, mut kept_len) = (Vec::with_capacity(spans.len()), 0usize);
        for (stream, a, b, at) in &mut spans {
            kept.push(&batch.streams[*stream as usize][*a..*b]);
            *at = kept_len;
            kept_len += *b - *a;
        }
        let mut host_events: Vec<(u64, &[JobEvent])> = Vec::new();
        let mut takes = Vec::with_capacity(jobs.len());
        let mut after_host = false;
        for (d, r) in jobs.iter().zip(ranges) {
            let (from, to) = (d.event_offset as usize, (d.event_offset + d.event_count) as usize);
            if r.is_host() {
                takes.push([HOST_TAKEN, 0]);
                if from < to {
                    // Host jobs one after another go up in one write (with the gaps between),
                    // never over a ranged job's slots.
                    match host_events.last_mut() {
                        Some((at, e)) if after_host => *e = slots(*at as usize, to),
                        _ => host_events.push((from as u64, slots(from, to))),
                    }
                    after_host = true;
                }
                continue;
            }
            after_host = false;
            // Every ranged job's stream has a span, which starts at or before its first.
            let (_, a, _, at) = spans.iter().find(|s| s.0 == r.stream).copied().unwrap_or_default();
            takes.push([(at + r.first as usize - a) as u32, r.time_offset]);
        }
        GroupInput { jobs, host_events, takes, kept, kept_len }
    }

    /// Labels of every cell of a group (255 where none) and each job's first rotor index.
    pub(super) fn rotor_layout(
        jobs: &[JobDesc],
        splits: &[Option<RotorSplit>],
    ) -> (Vec<u32>, Vec<u32>, usize) {
        let map_len = group_cells(jobs);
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
}

/// The GPU's batch-wide order (cells in job order, each job's sorted events from its first
/// cell's start) in the layout of the CPU mirror: each job's offsets from 0, its sorted events
/// in its own slots.
pub(super) fn job_local_order(
    jobs: &[JobDesc],
    map_len: usize,
    n: usize,
    offsets: Vec<u32>,
    sorted: Vec<u32>,
) -> (Vec<u32>, Vec<[u32; 2]>) {
    let mut local = offsets.clone();
    let mut out = vec![[0u32; 2]; n];
    for d in jobs {
        let cells = d.map_offset as usize..d.map_offset as usize + d.pixels();
        let Some(&base) = offsets.get(cells.start).filter(|_| !cells.is_empty()) else {
            continue;
        };
        // The job's events: its cells' (a ranged job's slots hold gaps too).
        let count = offsets[map_len + cells.end - 1] - base;
        for c in cells {
            local[c] -= base;
            local[map_len + c] -= base;
        }
        for q in 0..count as usize {
            let g = 2 * (base as usize + q);
            out[d.event_offset as usize + q] = [sorted[g], sorted[g + 1]];
        }
    }
    (local, out)
}

/// Each job's burst intervals, in the CPU walk's order, from the compacted read-back: `counts`
/// holds each job's count, then its start.
pub(super) fn job_intervals(
    jobs: &[JobDesc],
    counts: &[u32],
    raw: &[u32],
) -> Result<Vec<Vec<Interval>>> {
    let n = jobs.len();
    jobs.iter()
        .enumerate()
        .map(|(k, d)| {
            let (count, base) = (counts[k] as usize, counts[n + k] as usize);
            // A job has at most one interval per event: more is a broken readback.
            let region = (count <= d.event_count as usize)
                .then(|| raw.get(4 * base..4 * (base + count)))
                .flatten();
            let region = region.ok_or_else(|| {
                Error::Runtime(format!(
                    "gpu: read back {count} intervals at {base} for a job of {} events",
                    d.event_count
                ))
            })?;
            let mut mine: Vec<[u32; 4]> =
                region.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
            // The closing OFF's index in the job is the CPU walk's emission order.
            mine.sort_unstable_by_key(|iv| iv[0]);
            Ok(mine
                .iter()
                .map(|iv| Interval {
                    t: iv[1] as f64 * 0.5,
                    delta: iv[2] as f64 * 0.5,
                    pixel: iv[3],
                })
                .collect())
        })
        .collect()
}

/// Event slots of a group, rebased to its first job: the gaps between and inside jobs included.
pub(super) fn group_slots(jobs: &[JobDesc]) -> usize {
    jobs.last().map_or(0, |d| (d.event_offset + d.event_count) as usize)
}

/// Map cells of a group, rebased to its first job.
pub(super) fn group_cells(jobs: &[JobDesc]) -> usize {
    jobs.last().map_or(0, |d| d.map_offset as usize + d.pixels())
}

/// The slots of a group's jobs (the slots between them left out): its events, or more where
/// ranged jobs' slots hold gaps.
pub(super) fn job_slots(jobs: &[JobDesc]) -> u64 {
    jobs.iter().map(|d| d.event_count as u64).sum()
}

/// The threshold's work list: `[job, first cell]` for each TILE cells of one job.
pub(super) fn cell_tiles(jobs: &[JobDesc]) -> Vec<[u32; 2]> {
    let tile = TILE as usize;
    jobs.iter()
        .enumerate()
        .flat_map(|(j, d)| {
            (0..d.pixels().div_ceil(tile)).map(move |k| [j as u32, (k * tile) as u32])
        })
        .collect()
}

/// The sort's work list: TILE slots of one job per tile, each job's tiles together.
pub(super) fn sort_tiles(jobs: &[JobDesc]) -> Vec<SortTile> {
    let mut out = Vec::new();
    for (j, d) in jobs.iter().enumerate() {
        let job_tiles = d.event_count.div_ceil(TILE);
        let job_first_tile = out.len() as u32;
        out.extend((0..job_tiles).map(|k| SortTile {
            job: j as u32,
            first: k * TILE,
            job_first_tile,
            job_tiles,
        }));
    }
    out
}

/// The cell walks' longest serial chain: the most events of one cell in any of `batch`'s jobs
/// `range`, cut at [`WALK_SEGMENT`] (the walk back to a piece's start state comes on top, a
/// few events).
pub(super) fn longest_piece(batch: &JobBatch, range: std::ops::Range<usize>) -> u64 {
    let (mut counts, mut best) = (Vec::new(), 0u32);
    for i in range {
        counts.clear();
        counts.resize(batch.jobs[i].pixels(), 0u32);
        for e in batch.job_events(i).iter() {
            let c = &mut counts[e.index()];
            *c += 1;
            best = best.max(*c);
        }
    }
    best.min(WALK_SEGMENT) as u64
}
