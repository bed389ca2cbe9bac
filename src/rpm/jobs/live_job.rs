//! A planned job while it collects events: from the newest time passing its span's start
//! until it retires into a batch, as positions in its track's buffer.

use super::plan::JobSpec;
use super::track_buffer::TrackBuf;

/// A planned job from the newest time passing its span's start until it retires into a batch.
pub(super) struct LiveJob {
    pub(super) spec: JobSpec,
    /// Exclusive start of the job's span (`t_k − window − look-back`).
    pub(super) t_lo: i64,
    /// Index into the builder's track buffers.
    pub(super) track: usize,
    /// Stream position in its track buffer when the job started: no earlier kept event can
    /// belong to it (each had `t ≤` the newest time then, which was `≤ t_lo`).
    pub(super) start: usize,
    /// Stream position when the job finished (`usize::MAX` while live): it takes the events
    /// kept before this, however late it is retired.
    pub(super) end: usize,
}

impl LiveJob {
    /// The job's candidates as positions relative to its track buffer's `base`.
    pub(super) fn range_in(&self, tb: &TrackBuf) -> (usize, usize) {
        let to = self.end.saturating_sub(tb.base).min(tb.fill);
        (self.start.saturating_sub(tb.base).min(to), to)
    }

    /// How many candidates the job tests when it retires.
    pub(super) fn candidates(&self, tb: &TrackBuf) -> usize {
        let (from, to) = self.range_in(tb);
        to - from
    }
}
