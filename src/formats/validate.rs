//! Signs of damaged data, found the way OpenEB's stream validators find them, from
//! what a decoder hands out rather than inside it: the decoded times, and the decoders' own
//! counters of ignored words and out-of-sensor events.
//!
//! A clean recording is almost time-sorted (Gen4.1 EVT3 TIME_LOW steps back a few µs, never
//! more than one TIME_HIGH period of 4 096 µs), has events inside its sensor and words of known
//! types. Random bytes break all three: a random TIME_HIGH moves time by up to 16.7 s either
//! way (and a backward one counts as a wrap, +16.7 s for good), many random words are of
//! undefined types, and random addresses fall outside the sensor. So a file is *damaged* when
//! any of these counts is non-zero:
//!
//! - `time_jumps`: a step forward between consecutive events longer than both
//!   [`JUMP_MIN_US`] and [`JUMP_RATE_FACTOR`] mean inter-event gaps so far (a quiet scene
//!   may pause for seconds; a stream does not pause for 10 000 of its own mean gaps);
//! - `time_reversals`: a step back longer than [`BACK_TOLERANCE_US`];
//! - `out_of_sensor`: events the decoder dropped for lying outside the geometry;
//! - `truncated`: the file ends inside a word, record or chunk (every event before the cut
//!   was handed out; the reader's [`Error::Truncated`] becomes this, an error only with
//!   `strict`);
//! - `invalid_words`: words of types the format does not define (not the OTHERS/CONTINUED
//!   words cameras write for monitoring: the EVK4 fixture has 0.38 of those per event) beyond
//!   [`INVALID_SLACK`] + [`INVALID_PER_EVENT`] per decoded event (5 of 16 random EVT 3.0
//!   words are of undefined types).
//!
//! [`Validated`] wraps any [`SeekableSource`] and keeps a [`DamageReport`]; with `strict` the
//! first damaged batch is an error naming the file and byte range instead.

use super::{IndexSummary, SeekableSource, TimeShift};
use crate::error::{Error, Result};
pub use crate::events::damage::{
    plural, DamageReport, Truncation, BACK_TOLERANCE_US, INVALID_PER_EVENT, INVALID_SLACK,
};
use crate::events::{DecodeStats, EventBatch, EventSource};
use std::path::{Path, PathBuf};

/// Shortest forward step counted as a jump, µs: one EVT 3.0 time-base period (2^24 µs),
/// longer than any pause in the clean fixtures (the longest, 2^23 + 1 µs, is a deliberate gap
/// in the `b_multichunk_2M` HDF5 fixture). Random EVT 3.0 words move time by less than this,
/// but they also step back, which [`BACK_TOLERANCE_US`] catches; random EVT 2.0/DAT/HDF5
/// times jump by hours.
pub const JUMP_MIN_US: i64 = 1 << 24;
/// A jump must also exceed this many mean inter-event gaps (sparse synthetic scenes).
pub const JUMP_RATE_FACTOR: i64 = 10_000;
// The per-event filter in `Checker::observe` relies on both.
const _: () = assert!(JUMP_MIN_US >= 1 << 24 && BACK_TOLERANCE_US < 1 << 23);
/// With a fixed time shift, a first event earlier than this after the shift means the shift
/// is larger than the file's times (the annotations start at 0).
pub const NEGATIVE_START_LIMIT_US: i64 = -1_000_000;

/// Running state of the checks.
#[derive(Clone, Copy, Debug, Default)]
struct Checker {
    report: DamageReport,
    t_first: Option<i64>,
    prev: Option<i64>,
    /// Decoder counters at the last batch, for deltas.
    last_stats: DecodeStats,
}

impl Checker {
    /// Fold in one batch; returns whether this batch made the report damaged for the first time.
    fn observe(&mut self, b: &EventBatch, stats: DecodeStats, bytes: Option<(u64, u64)>) -> bool {
        let was = self.report.is_damaged();
        let first_index = self.report.events;
        let mut first_bad = None;
        let n_batch = b.len() as u64;
        let r = &mut self.report;
        r.out_of_sensor += stats.out_of_sensor.saturating_sub(self.last_stats.out_of_sensor);
        r.invalid_words += stats.invalid_words.saturating_sub(self.last_stats.invalid_words);
        self.last_stats = stats;
        if let Some(&t0) = b.t.first() {
            let start = *self.t_first.get_or_insert(t0);
            let mut prev = self.prev.unwrap_or(t0);
            // Threshold from the mean gap over everything so far including this batch (a
            // first batch must know its own rate); one jump among many events barely moves it.
            let n = r.events + b.len() as u64;
            let end = b.t[b.len() - 1].max(prev);
            let gap = if n > 1 { (end.saturating_sub(start) / (n as i64 - 1)).max(0) } else { 0 };
            let jump = JUMP_MIN_US.max(gap.saturating_mul(JUMP_RATE_FACTOR)).min(i64::MAX / 4);
            // This runs on every decoded event, so first a filter that vectorises (sub, add,
            // or): `d + BACK` as u64 has a bit ≥ 24 set iff d < −BACK or d ≥ 2^24 − BACK, a
            // superset of the steps counted below (jump ≥ 2^24). Only a batch it flags is
            // counted exactly. Wrapping differences are exact for |t| < 2^62.
            let key = |d: i64| d.wrapping_add(BACK_TOLERANCE_US) as u64;
            let mut acc = key(t0.wrapping_sub(prev));
            for (&a, &c) in b.t.iter().zip(&b.t[1..]) {
                acc |= key(c.wrapping_sub(a));
            }
            if acc >> 24 != 0 {
                for (i, &t) in b.t.iter().enumerate() {
                    let d = t.saturating_sub(prev);
                    let (j, back) = (d > jump, d < -BACK_TOLERANCE_US);
                    if (j || back) && first_bad.is_none() {
                        first_bad = Some(i);
                    }
                    r.time_jumps += j as u64;
                    r.time_reversals += back as u64;
                    prev = t;
                }
            }
            self.prev = b.t.last().copied();
            r.events += b.len() as u64;
        }
        let now = r.is_damaged();
        if now && !was {
            r.first_bytes = bytes;
            r.first_event = Some(first_index);
            if let Some(i) = first_bad {
                r.first_event = Some(first_index + i as u64);
                r.first_byte_near = bytes.map(|(a, e)| {
                    a + (e.saturating_sub(a) as u128 * i as u128 / n_batch.max(1) as u128) as u64
                });
            }
        }
        now && !was
    }

    /// A seek or rewind: the next event does not follow the last one.
    fn discontinuity(&mut self) {
        self.prev = None;
    }
}

/// A source that checks what it hands out for damage (module docs).
pub struct Validated<S: ?Sized = dyn SeekableSource> {
    inner: Box<S>,
    path: PathBuf,
    strict: bool,
    shift: TimeShift,
    checker: Checker,
    start_checked: bool,
    /// The inner reader met the file's cut end: the stream is over.
    cut: bool,
}

impl<S: EventSource + ?Sized> Validated<S> {
    pub fn new(inner: Box<S>, path: &Path, strict: bool, shift: TimeShift) -> Self {
        Validated {
            inner,
            path: path.to_path_buf(),
            strict,
            shift,
            checker: Checker { last_stats: DecodeStats::default(), ..Checker::default() },
            start_checked: false,
            cut: false,
        }
    }

    pub fn report(&self) -> DamageReport {
        self.checker.report
    }

    /// The `--strict` error for the damage seen so far, at its first byte offset.
    fn strict_error(&self) -> Error {
        let r = self.checker.report;
        Error::corrupt(
            &self.path,
            r.first_offset().unwrap_or(0),
            format!("data looks damaged (--strict): {}", r.describe()),
        )
    }

    /// A fixed shift that puts the file's first event far before 0 is a wrong shift, not data.
    fn check_start(&mut self, b: &EventBatch) -> Result<()> {
        let (TimeShift::Fixed(s), Some(&t)) = (self.shift, b.t.first()) else { return Ok(()) };
        self.start_checked = true;
        if t < NEGATIVE_START_LIMIT_US {
            return Err(Error::Usage(format!(
                "{}: the time shift of {s} µs (--event-time-offset-us, or the sequence's ts_shift_us) \
                 puts the first event at {t} µs, before time 0 where annotations start: the shift is \
                 larger than the file's times (its first event is at {} µs unshifted)",
                self.path.display(),
                t.saturating_add(s)
            )));
        }
        Ok(())
    }
}

impl<S: EventSource + ?Sized> EventSource for Validated<S> {
    crate::events::forward_source!(inner: geometry, take_triggers, stats, byte_offset);

    fn next_batch(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool> {
        if self.cut {
            batch.clear();
            return Ok(false);
        }
        let from = self.inner.byte_offset();
        let more = match self.inner.next_batch(batch, max) {
            // The reader handed out every event before the cut: a truncated file is damage,
            // reported like the other signs.
            Err(Error::Truncated { offset, unit, stray, .. }) => {
                batch.clear();
                self.cut = true;
                let was = self.checker.report.is_damaged();
                self.checker.report.truncated =
                    Some(Truncation { offset, unit, stray_bytes: stray });
                if self.strict && !was {
                    return Err(self.strict_error());
                }
                return Ok(false);
            }
            other => other?,
        };
        if !self.start_checked {
            self.check_start(batch)?;
        }
        let bytes = from.zip(self.inner.byte_offset());
        let newly = self.checker.observe(batch, self.inner.stats(), bytes);
        if newly && self.strict {
            return Err(self.strict_error());
        }
        Ok(more)
    }

    fn damage(&self) -> Option<DamageReport> {
        Some(self.checker.report)
    }
}

impl<S: SeekableSource + ?Sized> SeekableSource for Validated<S> {
    fn format(&self) -> super::Format {
        self.inner.format()
    }
    fn seek_range(&mut self, t0: i64, t1: i64) -> Result<()> {
        self.checker.discontinuity();
        self.cut = false;
        self.inner.seek_range(t0, t1)
    }
    fn rewind(&mut self) -> Result<()> {
        self.checker.discontinuity();
        self.cut = false;
        self.inner.rewind()
    }
    fn index_summary(&mut self) -> Result<IndexSummary> {
        self.inner.index_summary()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(ts: &[i64]) -> EventBatch {
        ts.iter().map(|&t| crate::events::Event { t, x: 0, y: 0, p: 0 }).collect()
    }

    #[test]
    fn sorted_times_with_small_steps_back_are_clean() {
        let mut c = Checker::default();
        let ts: Vec<i64> =
            (0..10_000).map(|i| i * 10 - if i % 7 == 0 { 4_000 } else { 0 }).collect();
        assert!(!c.observe(&batch(&ts), DecodeStats::default(), Some((0, 10))));
        assert!(!c.report.is_damaged(), "{:?}", c.report);
    }

    #[test]
    fn a_jump_a_reversal_and_out_of_sensor_events_are_each_damage() {
        let mut c = Checker::default();
        assert!(!c.observe(&batch(&[0, 10, 20]), DecodeStats::default(), Some((0, 6))));
        assert!(c.observe(&batch(&[20_000_000, 30]), DecodeStats::default(), Some((6, 10))));
        assert_eq!((c.report.time_jumps, c.report.time_reversals), (1, 1));
        assert_eq!(c.report.first_bytes, Some((6, 10)));
        assert_eq!(c.report.first_event, Some(3));
        assert_eq!(c.report.first_byte_near, Some(6));
        assert!(
            c.report.describe().starts_with(
                "first sign in bytes 6..10 (near byte 6, event 3); 1 time jump, 1 step back"
            ),
            "{}",
            c.report.describe()
        );
        let mut c = Checker::default();
        let s = DecodeStats { out_of_sensor: 1, ..DecodeStats::default() };
        assert!(c.observe(&batch(&[0]), s, None));
        assert!(c.report.describe().contains("first sign at event 0"));
    }

    #[test]
    fn sparse_streams_raise_the_jump_threshold() {
        let mut c = Checker::default();
        // One event every 20 s: a 30 s gap is that stream's rate, not a jump.
        let ts: Vec<i64> = (0..50).map(|i| i * 20_000_000).collect();
        c.observe(&batch(&ts), DecodeStats::default(), None);
        c.observe(&batch(&[1_010_000_000]), DecodeStats::default(), None);
        assert!(!c.report.is_damaged(), "{:?}", c.report);
        // A dense stream may still pause 8.4 s (as the b_multichunk_2M fixture does).
        let mut c = Checker::default();
        let ts: Vec<i64> = (0..10_000).chain([10_000 + (1 << 23)]).collect();
        c.observe(&batch(&ts), DecodeStats::default(), None);
        assert!(!c.report.is_damaged(), "{:?}", c.report);
    }

    #[test]
    fn a_few_undefined_words_are_tolerated_many_are_not() {
        let mut c = Checker::default();
        let ts: Vec<i64> = (0..10_000).collect();
        let s = DecodeStats { unknown_words: 5_000, invalid_words: 100, ..DecodeStats::default() };
        c.observe(&batch(&ts), s, None);
        assert!(!c.report.is_damaged());
        let s = DecodeStats { invalid_words: 1_000, ..DecodeStats::default() };
        assert!(c.observe(&batch(&[10_000]), s, None));
    }
}
