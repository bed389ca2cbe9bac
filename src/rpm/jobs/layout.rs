//! The layout both sides read: a job's row in the job table, its events, and a batch of
//! finished jobs, laid out for upload as-is to a GPU (`#[repr(C)]`, `bytemuck::Pod`, plain
//! `u32` fields; `src/gpu/interface.rs` checks the kernels' view of them).

use crate::fred::annotations::BBox;
use crate::rpm::config::StageParams;
use bytemuck::{Pod, Zeroable};

/// One row of the job table.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct JobDesc {
    /// Box origin on the sensor (pixels).
    pub x0: u32,
    pub y0: u32,
    /// Box size after rounding outward and clipping; 0 when the box is empty.
    pub width: u32,
    pub height: u32,
    /// This job's slots are `events[event_offset .. event_offset + event_count]`: its events
    /// when taken on the host; for a ranged job one per candidate, filled by the device
    /// (gaps included; the host reads its events through `JobBatch::job_events`).
    pub event_offset: u32,
    pub event_count: u32,
    /// This job's maps (width × height cells) start here in a batch-wide map buffer.
    pub map_offset: u32,
    pub _pad: u32,
}

impl JobDesc {
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// One event inside a job.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct JobEvent {
    /// µs after the job's look-back start `t_k − window − look-back` (so ≥ 1).
    pub t: u32,
    /// `(local pixel index << 1) | polarity`, local index `(y − y0) · width + (x − x0)`, ON = 1.
    pub pixel: u32,
}

impl JobEvent {
    #[inline]
    pub fn index(self) -> usize {
        (self.pixel >> 1) as usize
    }
    #[inline]
    pub fn is_on(self) -> bool {
        self.pixel & 1 == 1
    }
}

/// What a job is, besides its GPU row.
#[derive(Clone, Debug, PartialEq)]
pub struct JobMeta {
    pub track_id: u32,
    pub k: i64,
    /// Frame time `33333·k` µs.
    pub t_k: i64,
    /// Blades per propeller for this track's class.
    pub blades: u32,
    /// The box as annotated.
    pub bbox: BBox,
}

/// "Taken on the host" in [`JobRange::stream`]: the job's events are in the batch's slots.
pub const HOST_TAKEN: u32 = u32::MAX;

/// The pixel word of a slot that holds no event: a candidate the box or span test rejected.
/// It is the local index 2³¹ − 1 with ON, which no job of fewer than 2³¹ pixels has; a job
/// of exactly 2³¹ pixels is taken on the host.
pub const GAP_PIXEL: u32 = u32::MAX;

/// One kept event of a batch's stream ([`super::ranges`]).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct KeptEvent {
    /// `(t − base) << 1 | on`, `t − base` clamped to `0 ..= SEGMENT_TIME_LIMIT`
    /// ([`super::ranges::SEGMENT_TIME_LIMIT`]), `base` the segment's.
    pub t: u32,
    /// `x | y << 16`, sensor pixels.
    pub xy: u32,
}

/// How one job of a batch takes its events.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct JobRange {
    /// The stream of [`JobBatch::streams`] holding its candidates, or [`HOST_TAKEN`].
    pub stream: u32,
    /// Its first candidate in that stream; the job's `event_count` slots are its candidates.
    pub first: u32,
    /// `t_lo − base` of the candidates' segment, µs.
    pub time_offset: u32,
}

impl JobRange {
    pub const HOST: JobRange = JobRange { stream: HOST_TAKEN, first: 0, time_offset: 0 };

    pub fn is_host(&self) -> bool {
        self.stream == HOST_TAKEN
    }
}

/// A batch of finished jobs, ready for the per-job stages.
///
/// Each job owns the slots `event_offset .. + event_count` of `events`. A job taken on the
/// host (every job, when `ranges` is empty) has its events there. A ranged job (see
/// [`super::ranges`]) has one slot per candidate, a range of its track's stream in `streams`,
/// and the device fills the slots; on the host `JobBatch::job_events` (in `ranges`) takes them.
#[derive(Clone, Debug, Default)]
pub struct JobBatch {
    pub params: StageParams,
    pub jobs: Vec<JobDesc>,
    pub meta: Vec<JobMeta>,
    pub events: Vec<JobEvent>,
    /// Cells of the batch-wide map buffer (Σ width·height).
    pub map_len: usize,
    /// Per job, how it takes its events; empty when every job was taken on the host.
    pub ranges: Vec<JobRange>,
    /// The tracks' kept events that the ranged jobs take from, one stream per track.
    pub streams: Vec<Vec<KeptEvent>>,
}

impl JobBatch {
    pub fn len(&self) -> usize {
        self.jobs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.jobs.is_empty()
    }
    /// Whether some job is ranged (its slots are filled by the device).
    pub fn has_ranges(&self) -> bool {
        self.ranges.iter().any(|r| !r.is_host())
    }
}
