//! A coarse time index over an event file, built in one decoding pass.
//!
//! Every [`DEFAULT_BATCH`](crate::events::DEFAULT_BATCH) events the index keeps a checkpoint:
//! the byte offset, a copy of the decoder's state there (so decoding can resume exactly), and
//! the time range of the events that follow until the next checkpoint. Real files are not
//! strictly time-sorted (EVT3 TIME_LOW steps back a few µs), so the index does not assume it:
//! a range query `[t0, t1)` starts at the last checkpoint before which *every* event is
//! earlier than `t0`, and stops at the first checkpoint after which *every* event is at or
//! after `t1`. Both bounds are exact for any order; for nearly sorted files they cost at most
//! one extra segment each. Memory: one small entry per ~131 k events (≈ 800 entries for 100 M).

/// One checkpoint: decoding from `offset` with `decoder` yields the segment's events.
#[derive(Clone, Debug)]
pub struct IndexEntry<D> {
    pub offset: u64,
    pub decoder: D,
    /// Largest event time before this checkpoint (`i64::MIN` for the first).
    pub max_t_before: i64,
    /// Smallest and largest time in this segment (`MAX`/`MIN` when it is empty).
    pub min_t: i64,
    pub max_t: i64,
    pub events: u64,
}

/// The checkpoints of one file, in file order.
#[derive(Clone, Debug)]
pub struct TimeIndex<D> {
    entries: Vec<IndexEntry<D>>,
    /// `suffix_min[i]` = smallest event time at or after checkpoint i.
    suffix_min: Vec<i64>,
}

impl<D: Clone> TimeIndex<D> {
    pub fn new(entries: Vec<IndexEntry<D>>) -> Self {
        let mut suffix_min = vec![i64::MAX; entries.len()];
        let mut m = i64::MAX;
        for (i, e) in entries.iter().enumerate().rev() {
            m = m.min(e.min_t);
            suffix_min[i] = m;
        }
        TimeIndex { entries, suffix_min }
    }

    pub fn entries(&self) -> &[IndexEntry<D>] {
        &self.entries
    }

    /// Total events in the file.
    pub fn events(&self) -> u64 {
        self.entries.iter().map(|e| e.events).sum()
    }

    /// Smallest and largest event time in the file, `None` when it has no events.
    pub fn time_range(&self) -> Option<(i64, i64)> {
        let lo = self.entries.iter().map(|e| e.min_t).min()?;
        let hi = self.entries.iter().map(|e| e.max_t).max()?;
        (lo <= hi).then_some((lo, hi))
    }

    /// Where to start decoding for events at or after `t0`.
    pub fn checkpoint_for(&self, t0: i64) -> (u64, D) {
        let p = self.entries.partition_point(|e| e.max_t_before < t0);
        let e = &self.entries[p.saturating_sub(1).min(self.entries.len() - 1)];
        (e.offset, e.decoder.clone())
    }

    /// True when no event at or after byte `offset` is earlier than `t1`.
    pub fn nothing_before_after(&self, offset: u64, t1: i64) -> bool {
        let p = self.entries.partition_point(|e| e.offset <= offset);
        p > 0 && self.suffix_min[p - 1] >= t1
    }
}
