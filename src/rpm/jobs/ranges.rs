//! Jobs as ranges, the layout a batch for a device has: each track's kept events are copied
//! into the batch once, as one stream per track, and a job is a range of its track's stream
//! (its candidates) plus its box and span, which the device tests (`shaders/job_take.wgsl`).
//! A job's candidates overlap its neighbours' (each event lies in about four windows), so the
//! host copies and uploads a kept event once per batch instead of once per window.
//!
//! A stream is cut into segments whose times are stored after the segment's base (the first
//! job's `t_lo`), in 31 bits with the polarity beside them; a job whose span would pass the
//! segment's range starts a new segment. A job whose candidates step back in time (real EVT 3.0
//! streams do, by a few µs) would need a sort by time after the take: the host takes it as
//! before ([`HOST_TAKEN`]), so every job's events are in (time, file) order on both sides.

use super::layout::{JobBatch, JobDesc, JobEvent};
pub use super::layout::{JobRange, KeptEvent, GAP_PIXEL, HOST_TAKEN};
use super::track_buffer::TrackBuf;
use std::borrow::Cow;

/// Most µs after its segment's base that a kept event's time word holds exactly (31 bits: the
/// lowest bit of the word is the polarity). Earlier times are stored as 0 and later ones as
/// this limit, both outside every span of the segment's jobs, exactly as the true times are.
pub const SEGMENT_TIME_LIMIT: i64 = (1 << 31) - 1;

/// The segment of a stream being extended: stream index `index` holds the track's kept event
/// at position `start`, and the positions up to `end` are copied.
#[derive(Clone, Copy, Debug)]
struct Segment {
    start: usize,
    end: usize,
    index: usize,
    base: i64,
}

/// Writes one track's stream of a batch ([`JobBatch::streams`]): where its segment stands and
/// where its times step back.
#[derive(Clone, Debug, Default)]
pub struct StreamWriter {
    /// Stream indices whose event is earlier than the one before it in the same segment.
    steps_back: Vec<u32>,
    segment: Option<Segment>,
    /// True time of the last event copied (for the step check).
    last_t: i64,
}

impl StreamWriter {
    /// For a new batch's (empty) stream, keeping its buffers.
    pub(super) fn clear(&mut self) {
        self.steps_back.clear();
        self.segment = None;
    }

    /// Make a job's candidates (track-buffer positions `from..to`, absolute) part of `events`,
    /// this writer's stream, copying the kept events it does not hold yet. Returns the job's
    /// range, or `None` when the job must be taken on the host (its candidates step back in
    /// time). `copied` counts the kept events copied.
    pub(super) fn append(
        &mut self,
        events: &mut Vec<KeptEvent>,
        tb: &TrackBuf,
        (from, to): (usize, usize),
        t_lo: i64,
        span: u64,
        copied: &mut u64,
    ) -> Option<JobRange> {
        let fits = |s: &Segment| {
            from >= s.start
                && from <= s.end
                && t_lo >= s.base
                && (t_lo - s.base) as u64 + span < SEGMENT_TIME_LIMIT as u64
        };
        let mut seg = match self.segment {
            Some(s) if fits(&s) => s,
            _ => {
                self.last_t = i64::MIN;
                Segment { start: from, end: from, index: events.len(), base: t_lo }
            }
        };
        if to > seg.end {
            let (a, b) = (seg.end - tb.base, to - tb.base);
            for (t_on, xy) in tb.pieces(a, b) {
                for (&w, &p) in t_on.iter().zip(xy) {
                    let t = w >> 1;
                    if t < self.last_t {
                        self.steps_back.push(events.len() as u32);
                    }
                    self.last_t = t;
                    let rel = t.saturating_sub(seg.base).clamp(0, SEGMENT_TIME_LIMIT) as u32;
                    events.push(KeptEvent { t: rel << 1 | (w & 1) as u32, xy: p });
                }
            }
            *copied += (b - a) as u64;
            seg.end = to;
        }
        self.segment = Some(seg);
        let first = seg.index + (from - seg.start);
        let last = first + (to - from);
        // A step back at index p is between candidates p − 1 and p: inside the job's
        // candidates when first < p < last.
        let back = self.steps_back.partition_point(|&p| p as usize <= first);
        let ascending = self.steps_back.get(back).is_none_or(|&p| p as usize >= last);
        ascending.then_some(JobRange {
            stream: 0,
            first: first as u32,
            time_offset: (t_lo - seg.base) as u32,
        })
    }
}

/// The job event a ranged job's candidate `k` gives, or a gap ([`GAP_PIXEL`]): the box and
/// span test of the host's take (`box_filter::take`) on a stream event. Mirror of `shaders/job_take.wgsl`.
#[inline]
pub fn job_take(job: &JobDesc, time_offset: u32, span: u32, k: KeptEvent) -> JobEvent {
    let lx = (k.xy & 0xffff).wrapping_sub(job.x0);
    let ly = (k.xy >> 16).wrapping_sub(job.y0);
    let rel = (k.t >> 1).wrapping_sub(time_offset);
    if lx < job.width && ly < job.height && rel.wrapping_sub(1) < span {
        JobEvent { t: rel, pixel: (ly * job.width + lx) << 1 | (k.t & 1) }
    } else {
        JobEvent { t: 0, pixel: GAP_PIXEL }
    }
}

impl JobBatch {
    /// Job `i`'s events, in (time, file) order: its slots, or for a ranged job its candidates
    /// that pass the box and span test ([`job_take`], as the device takes them).
    pub fn job_events(&self, i: usize) -> Cow<'_, [JobEvent]> {
        let j = &self.jobs[i];
        let slots = j.event_offset as usize..(j.event_offset + j.event_count) as usize;
        match self.ranges.get(i).filter(|r| !r.is_host()) {
            None => Cow::Borrowed(&self.events[slots]),
            Some(r) => {
                let kept = &self.streams[r.stream as usize];
                let candidates = &kept[r.first as usize..r.first as usize + slots.len()];
                let span = self.params.span;
                Cow::Owned(
                    candidates
                        .iter()
                        .map(|&k| job_take(j, r.time_offset, span, k))
                        .filter(|e| e.pixel != GAP_PIXEL)
                        .collect(),
                )
            }
        }
    }
}

/// Whether a job of this box and span (µs) may be ranged: it has pixels, and fewer than 2³¹
/// (see [`GAP_PIXEL`]), and its span is shorter than a segment's time range, so that a time
/// clamped to [`SEGMENT_TIME_LIMIT`] always lies past it.
pub(super) fn rangeable(width: u32, height: u32, span: u64) -> bool {
    let pixels = width as u64 * height as u64;
    pixels > 0 && pixels < super::plan::MAX_JOB_PIXELS && span < SEGMENT_TIME_LIMIT as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rpm::jobs::track_buffer::{ChunkPool, TrackBuf};

    /// A track buffer that kept events at pixel (1, 2) with these times (all ON).
    fn kept(times: &[i64]) -> TrackBuf {
        let mut tb = TrackBuf::new(ChunkPool::default());
        tb.rect = (0, 0, 8, 8);
        let n = times.len();
        tb.keep_inside(times, &vec![1; n], &vec![2; n], &vec![1; n]);
        tb
    }

    #[test]
    fn a_stream_copies_each_kept_event_once_and_finds_steps_back() {
        let tb = kept(&[10, 20, 15, 30, 40, 50]);
        let (mut s, mut events) = (StreamWriter::default(), Vec::new());
        let mut copied = 0;
        // Candidates 0..3 hold the step back (15 after 20): taken on the host.
        assert_eq!(s.append(&mut events, &tb, (0, 3), 0, 100, &mut copied), None);
        // Candidates 2..6 start at the step: ranged, from the same segment, nothing copied twice.
        let r = s.append(&mut events, &tb, (2, 6), 5, 100, &mut copied).unwrap();
        assert_eq!((r.first, r.time_offset), (2, 5));
        assert_eq!(copied, 6);
        assert_eq!(events.len(), 6);
        // Times after the segment's base (0), doubled, with the polarity.
        assert_eq!(events[3], KeptEvent { t: 30 << 1 | 1, xy: 1 | 2 << 16 });
        let job = JobDesc { x0: 0, y0: 0, width: 8, height: 8, ..JobDesc::default() };
        let taken: Vec<u32> =
            events[2..6].iter().map(|&k| job_take(&job, r.time_offset, 30, k).t).collect();
        // t_lo 5, span 30: 15 → 10, 30 → 25, 40 and 50 past the span.
        assert_eq!(taken, [10, 25, 0, 0]);
    }

    #[test]
    fn a_job_past_the_segments_time_range_starts_a_new_segment() {
        let big = SEGMENT_TIME_LIMIT;
        let tb = kept(&[1, big / 2, big - 10, big + 10]);
        let (mut s, mut events) = (StreamWriter::default(), Vec::new());
        let mut copied = 0;
        let a = s.append(&mut events, &tb, (0, 3), 0, 100, &mut copied).unwrap();
        assert_eq!((a.first, a.time_offset), (0, 0));
        // Its span would pass 2³¹ − 1 µs after the first base: a new segment from t_lo.
        let b = s.append(&mut events, &tb, (1, 4), big - 50, 100, &mut copied).unwrap();
        assert_eq!((b.first, b.time_offset), (3, 0));
        assert_eq!(copied, 3 + 3);
        let job = JobDesc { x0: 0, y0: 0, width: 8, height: 8, ..JobDesc::default() };
        let taken: Vec<u32> =
            events[3..6].iter().map(|&k| job_take(&job, b.time_offset, 100, k).t).collect();
        // t_lo = 2³¹ − 51: the event at 2³⁰ − 1 is before it, the next two inside.
        assert_eq!(taken, [0, 40, 60]);
        // An event before a segment's base is stored as 0 and never taken.
        assert_eq!(events[3].t >> 1, 0);
    }

    #[test]
    fn job_take_tests_box_and_span_as_the_host_take() {
        let job = JobDesc { x0: 10, y0: 20, width: 5, height: 4, ..JobDesc::default() };
        let (off, span) = (100, 50);
        let at = |x: u32, y: u32, t: u32, on: u32| KeptEvent { t: t << 1 | on, xy: x | y << 16 };
        // Inside: local index (2·5 + 3) = 13, time after t_lo 1 and span.
        assert_eq!(job_take(&job, off, span, at(13, 22, 101, 1)), JobEvent { t: 1, pixel: 27 });
        assert_eq!(job_take(&job, off, span, at(10, 20, 150, 0)), JobEvent { t: 50, pixel: 0 });
        // Outside the span (t_lo itself, past the span) and the box (each edge).
        for k in [
            at(13, 22, 100, 1),
            at(13, 22, 151, 1),
            at(13, 22, 0, 1),
            at(15, 22, 120, 1),
            at(9, 22, 120, 1),
            at(13, 24, 120, 1),
            at(13, 19, 120, 1),
        ] {
            assert_eq!(job_take(&job, off, span, k), JobEvent { t: 0, pixel: GAP_PIXEL }, "{k:?}");
        }
    }
}
