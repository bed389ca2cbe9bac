//! [`Columns`]: the unsafe append-only writer through which every word decoder stores events
//! (re-exported as `formats::stream::Columns`).

use crate::events::EventBatch;

/// Append-only columns with capacity reserved up front, so the decoders' hot loops write
/// without per-push capacity checks on the `Vec`s.
///
/// Sound by construction: the only way to lengthen the columns is [`Columns::push`] (or
/// [`Columns::push_unchecked`], whose caller promises room), each of which writes the slot
/// before counting it, so `Drop` never declares an unwritten slot initialised. There is no
/// way from safe code to set the length directly:
///
/// ```compile_fail
/// // Would expose four uninitialised events (the soundness hole of earlier versions).
/// let mut b = rotorcast::events::EventBatch::default();
/// rotorcast::formats::stream::Columns::new(&mut b, 4).set_len(4);
/// ```
///
/// ```
/// let mut b = rotorcast::events::EventBatch::default();
/// let mut c = rotorcast::formats::stream::Columns::new(&mut b, 4);
/// c.push(7, 1, 2, 1);
/// drop(c);
/// assert_eq!(b.t, [7]);
/// ```
pub struct Columns<'a> {
    out: &'a mut EventBatch,
    // Cached column pointers: the hot loops keep them in registers instead of reloading the
    // `Vec` headers after every store. Valid while `out` is borrowed (nothing reallocates).
    t: *mut i64,
    x: *mut u16,
    y: *mut u16,
    p: *mut u8,
    n: usize,
    limit: usize,
}

impl<'a> Columns<'a> {
    pub fn new(out: &'a mut EventBatch, limit: usize) -> Self {
        let n = out.len();
        // Columns of unequal length (a caller's bug) are cut to the shortest, so that every
        // slot below `n` is initialised in all four.
        let n = n.min(out.x.len()).min(out.y.len()).min(out.p.len());
        out.truncate(n);
        let extra = limit.saturating_sub(n);
        out.t.reserve(extra);
        out.x.reserve(extra);
        out.y.reserve(extra);
        out.p.reserve(extra);
        let limit = limit
            .max(n)
            .min(out.t.capacity())
            .min(out.x.capacity())
            .min(out.y.capacity())
            .min(out.p.capacity());
        Columns {
            t: out.t.as_mut_ptr(),
            x: out.x.as_mut_ptr(),
            y: out.y.as_mut_ptr(),
            p: out.p.as_mut_ptr(),
            out,
            n,
            limit,
        }
    }

    /// True when `k` more events fit.
    #[inline(always)]
    pub fn room(&self, k: usize) -> bool {
        self.n + k <= self.limit
    }

    /// Slots still free (`limit - len`).
    #[inline(always)]
    pub fn spare(&self) -> usize {
        self.limit - self.n
    }

    /// Write one event; a push past the limit is skipped (debug builds assert).
    #[inline(always)]
    pub fn push(&mut self, t: i64, x: u16, y: u16, p: u8) {
        debug_assert!(self.n < self.limit);
        if self.n < self.limit {
            // SAFETY: n < limit <= capacity of every column.
            unsafe { self.write(t, x, y, p) }
        }
    }

    /// Write one event without the limit check, for hot loops that check room once per word.
    ///
    /// # Safety
    /// The caller guarantees `self.len() < limit`, e.g. through `room(k)` before `k` pushes.
    #[inline(always)]
    pub unsafe fn push_unchecked(&mut self, t: i64, x: u16, y: u16, p: u8) {
        debug_assert!(self.n < self.limit);
        // SAFETY: the caller guarantees `n < limit`, which is all `write` requires.
        unsafe { self.write(t, x, y, p) }
    }

    /// # Safety
    /// `self.n < self.limit`.
    #[inline(always)]
    unsafe fn write(&mut self, t: i64, x: u16, y: u16, p: u8) {
        // SAFETY: n < limit <= capacity of every column, so each slot is inside its
        // allocation; the slot is written before `n` counts it.
        unsafe {
            self.t.add(self.n).write(t);
            self.x.add(self.n).write(x);
            self.y.add(self.n).write(y);
            self.p.add(self.n).write(p);
        }
        self.n += 1;
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
}

impl Drop for Columns<'_> {
    fn drop(&mut self) {
        // SAFETY: n <= limit <= capacity of every column (nothing reallocated them: `out` stays
        // borrowed), and every slot below n was initialised before `new` (which cut the columns
        // to their common length) or written by `write` before n counted it.
        unsafe {
            self.out.t.set_len(self.n);
            self.out.x.set_len(self.n);
            self.out.y.set_len(self.n);
            self.out.p.set_len(self.n);
        }
    }
}

#[cfg(test)]
mod columns_tests {
    use super::*;

    #[test]
    fn dropping_unwritten_columns_adds_nothing() {
        let mut b = EventBatch::default();
        drop(Columns::new(&mut b, 4));
        assert!(b.is_empty());
        assert!(b.t.capacity() >= 4);
    }

    #[test]
    fn pushes_append_after_existing_events_and_stop_at_the_limit() {
        let mut b: EventBatch =
            [crate::events::Event { t: 1, x: 2, y: 3, p: 1 }].into_iter().collect();
        let mut c = Columns::new(&mut b, 3);
        assert_eq!(c.len(), 1);
        assert!(c.room(2) && !c.room(3));
        c.push(4, 5, 6, 0);
        // SAFETY: len 2 < limit 3.
        unsafe { c.push_unchecked(7, 8, 9, 1) };
        assert!(!c.room(1));
        drop(c);
        assert_eq!(b.t, [1, 4, 7]);
        assert_eq!(b.x, [2, 5, 8]);
        assert_eq!(b.y, [3, 6, 9]);
        assert_eq!(b.p, [1, 0, 1]);
    }

    /// Every decoder writes through `Columns` (EVT 3.0 through `push_unchecked`); small enough
    /// to run under Miri.
    #[test]
    fn every_format_round_trips_through_columns() {
        use crate::events::{Event, Geometry};
        use crate::formats::{encode_to_vec, open_bytes, Format, OpenOptions};
        let events: EventBatch = (0..300u16)
            .map(|i| Event {
                t: 10 + i as i64 * 7,
                x: (i * 13) % 640,
                y: (i * 7) % 480,
                p: (i % 2) as u8,
            })
            .collect();
        for format in [Format::Evt3, Format::Evt2, Format::Evt21, Format::Evt21Legacy, Format::Dat]
        {
            let bytes = encode_to_vec(format, Geometry::GEN3, &events, &[]).unwrap();
            let name = if format == Format::Dat { "t.dat" } else { "t.raw" };
            let opts = OpenOptions { time_shift: false, ..OpenOptions::default() };
            let mut src = open_bytes(std::path::Path::new(name), bytes, &opts).unwrap();
            let mut got = EventBatch::default();
            let mut b = EventBatch::default();
            // Small batches: the limit check runs on many calls.
            while src.next_batch(&mut b, 64).unwrap() {
                got.extend_from(&b);
            }
            assert_eq!(got, events, "{format}");
            assert!(!src.damage().unwrap().is_damaged(), "{format}");
        }
    }

    #[test]
    fn unequal_columns_are_cut_to_the_shortest_before_writing() {
        let mut b = EventBatch::default();
        b.t.extend([1, 2, 3]);
        b.x.extend([1, 2]);
        b.y.extend([1, 2, 3]);
        b.p.extend([1, 2, 3]);
        let mut c = Columns::new(&mut b, 4);
        c.push(9, 9, 9, 1);
        drop(c);
        assert_eq!(b.t, [1, 2, 9]);
        assert_eq!(b.x, [1, 2, 9]);
    }
}
