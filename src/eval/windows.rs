//! Window selection (docs/method.md §4): frame k of a segment is a window for horizon H when frames
//! `k−4 … k` and `k+1 … k+H` are all in the segment. Every method is scored on exactly these.

use crate::fred::annotations::Annotations;
use crate::track::HISTORY;
use std::ops::Range;

/// Segment-relative indices of the window frames of a segment of `len` frames.
pub fn window_range(len: usize, horizon: usize) -> Range<usize> {
    let start = HISTORY - 1;
    let end = len.saturating_sub(horizon).max(start);
    start..end
}

/// Number of windows in a segment: `max(0, len − 4 − H)`.
pub fn count_in_segment(len: usize, horizon: usize) -> usize {
    window_range(len, horizon).len()
}

/// Number of windows over every segment of every track.
pub fn count(annotations: &Annotations, horizon: usize) -> usize {
    annotations
        .tracks
        .iter()
        .flat_map(|t| t.segments())
        .map(|s| count_in_segment(s.len(), horizon))
        .sum()
}
