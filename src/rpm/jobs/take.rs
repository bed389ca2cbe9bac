//! Taking a finishing job's events from its track buffer: the box and span test over its
//! candidates, in parallel pieces for a large job, then a sort by time where one stepped back.

use super::box_filter;
use super::layout::JobEvent;
use super::live_job::LiveJob;
use super::track_buffer::*;

/// Write a job's events into `dst` (one slot per candidate) and return how many: the
/// candidates of its track buffer inside its box (`width × height` at the spec's origin) and
/// span, job-relative, stably sorted by time. With `pieces > 1` the candidates are taken in
/// that many parallel pieces, whose events are then moved together (a copy of those past the
/// first piece): the same events.
pub(super) fn take_events(
    job: &LiveJob,
    width: u32,
    height: u32,
    tb: &TrackBuf,
    dst: &mut [JobEvent],
    pieces: usize,
) -> usize {
    if width == 0 || height == 0 {
        return 0;
    }
    let s = &job.spec;
    // width·height ≤ 2³¹ (job_box), as box_filter::take needs.
    let b = box_filter::TakeBox {
        x0: s.x0,
        y0: s.y0,
        width,
        height,
        t_lo: job.t_lo,
        span: (s.meta.t_k - job.t_lo) as u64,
    };
    let (from, to) = job.range_in(tb);
    let dst = &mut dst[..to - from];
    let (fill, ascending) = if pieces <= 1 {
        take_range(&b, tb, from, to, i64::MIN, dst)
    } else {
        use rayon::prelude::*;
        let step = (to - from).div_ceil(pieces).max(1);
        let filled: Vec<(usize, bool)> = dst
            .par_chunks_mut(step)
            .enumerate()
            .map(|(p, d)| {
                let a = from + p * step;
                // A piece after the first checks its order from its predecessor's last
                // candidate, so that the pieces together check every neighbouring pair.
                let before = if p > 0 { tb.time_word(a - 1) } else { i64::MIN };
                take_range(&b, tb, a, a + d.len(), before, d)
            })
            .collect();
        // Piece p's events start at slot p·step: close the gaps (piece 0 stays in place).
        let (mut fill, mut ascending) = (0, true);
        for (p, (n, asc)) in filled.into_iter().enumerate() {
            dst.copy_within(p * step..p * step + n, fill);
            fill += n;
            ascending &= asc;
        }
        (fill, ascending)
    };
    // Candidates in time order give events in time order (a subsequence, job-relative times
    // below 2³² µs): only a job with a backward step among its candidates (or, never with a
    // validated configuration, a span past 2³² µs) is checked and sorted.
    if !(ascending && b.span <= u32::MAX as u64) {
        sort_by_time(&mut dst[..fill]);
    }
    fill
}

/// Write the candidates at track-buffer positions `from..to` that lie inside `b` into `dst`
/// (one slot per candidate), job-relative and in file order; return how many, and whether the
/// candidates (after the time word `before`, `i64::MIN` for none) run in time order.
pub(super) fn take_range(
    b: &box_filter::TakeBox,
    tb: &TrackBuf,
    from: usize,
    to: usize,
    before: i64,
    dst: &mut [JobEvent],
) -> (usize, bool) {
    let mut fill = 0;
    let mut order = box_filter::CandidateOrder::after(before);
    let dst = &mut dst[..to - from];
    for (t_on, xy) in tb.pieces(from, to) {
        // What a piece takes starts at `fill`, with a slot for each of its candidates.
        fill += box_filter::take(b, t_on, xy, &mut dst[fill..fill + t_on.len()], &mut order);
    }
    (fill, order.ascending)
}

/// A job's events stably sorted by time (they arrive nearly sorted; most jobs are already).
pub(super) fn sort_by_time(mine: &mut [JobEvent]) {
    if !mine.is_sorted_by_key(|e| e.t) {
        mine.sort_by_key(|e| e.t);
    }
}
