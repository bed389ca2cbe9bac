//! Jobs and job batches: one job per (track, annotated frame k), with its box and time span,
//! built by streaming the events once in time order (docs/method.md §2).
//!
//! A [`JobBatch`] is laid out for upload as-is to a GPU: a job table of [`JobDesc`] rows and one
//! array of [`JobEvent`]s, each job owning the slice `event_offset..+event_count`, all plain
//! `u32` fields (`#[repr(C)]`, `bytemuck::Pod`). Slices are disjoint and in job order; the slots
//! between them (a job's candidates that failed its box or span test) belong to no job and
//! hold stale values, so a stage reads a job's events through its slice only. Times inside a job are µs after the
//! job's look-back start, so they fit `u32`; pixels are indices into the job's box. For a device
//! that takes the jobs' events itself, a job may instead be a range of its track's kept events
//! ([`ranges`]): its slice is then one slot per candidate, filled on the device, and the host
//! reads its events through [`JobBatch::job_events`].
//!
//! Building: per track, the events inside the union box of its live jobs are kept once, in file
//! order; a finishing job takes its own (box and span test) from that buffer, and the prefix no
//! live job needs is dropped.
//!
//! Ordering: a job's events are stably sorted by time, so within a job events run in
//! (time, file order). An event that arrives out of order (real EVT3 streams step back a few
//! µs) still lands in every live job whose box and span contain it, and takes its place by time.
//! A job is finished once the stream's newest time is more than `reorder_slack_us` past `t_k`;
//! an event arriving later than that cannot reach the finished job and is counted in
//! [`BuildStats::late_events`] (events more than the slack behind the newest time).

pub mod box_filter;
mod builder;
mod layout;
mod live_job;
mod plan;
pub mod ranges;
mod take;
#[cfg(test)]
mod tests;
mod track_buffer;

// Parameters live in config.rs (no import circle); re-exported here for existing paths.
pub use super::config::StageParams;
pub use builder::JobBuilder;
pub use layout::{JobBatch, JobDesc, JobEvent, JobMeta, JobRange, KeptEvent};
pub use plan::{check_plan, pixel_box, plan_jobs, JobSpec, MAX_JOB_PIXELS, MAX_PLAN_TIME_US};
pub use track_buffer::{CHUNK, CHUNK_SLOTS, KEEP_STEP, TRACK_SLOT_BYTES};

/// Counters of a job build.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BuildStats {
    /// Events read from the source.
    pub events_seen: u64,
    /// Event copies the host made into jobs (an event in three jobs counts three times);
    /// ranged jobs' events are taken by the device and not counted.
    pub events_assigned: u64,
    /// Candidate slots the host's take wrote (every candidate of a job taken on the host,
    /// those its tests rejected too).
    pub slots_taken: u64,
    /// Kept events copied into batches' streams, for ranged jobs.
    pub kept_copied: u64,
    /// Jobs built as ranges (taken by the device), and ranged-layout jobs taken on the host
    /// because their candidates step back in time.
    pub ranged_jobs: u64,
    pub stepped_back_jobs: u64,
    /// Events that arrived more than the reorder slack behind the newest time seen.
    pub late_events: u64,
    /// Jobs built.
    pub jobs: u64,
    /// Most jobs collecting events at once.
    pub max_live_jobs: usize,
    /// Most events kept by the track buffers at once (all tracks): `K` of docs/host.md's bound.
    pub max_track_kept: usize,
    /// Most event slots allocated by the track buffers at once (whole chunks, all tracks): the
    /// builder's memory besides the batches is [`TRACK_SLOT_BYTES`] per slot, and slots stay
    /// within `9/8 × max_track_kept + 2 × CHUNK_SLOTS × max_live_tracks` (each track: its kept
    /// events in chunks of CHUNK + KEEP_STEP slots and a partly filled last chunk; the emptied
    /// chunks waiting for reuse are counted too, and never take the total past the most chunks
    /// in use at once).
    pub max_track_slots: usize,
    /// Most tracks holding track-buffer memory at once (with live jobs or kept events).
    pub max_live_tracks: usize,
    /// Most event slots allocated by one job batch (its `events` capacity).
    pub max_batch_slots: usize,
    /// Most candidate events one job tested (its track's kept events over its span, ≥ the
    /// events it took): `J` of docs/host.md's bound.
    pub max_job_candidates: usize,
    /// Jobs whose box has more than [`MAX_JOB_PIXELS`] pixels, built as empty (see
    /// [`check_plan`], which rejects such plans up front).
    pub oversized_jobs: u64,
}
