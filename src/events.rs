//! The event types every stage shares: a struct-of-arrays batch of CD (change-detection)
//! events, external triggers, sensor geometry, and the streaming source/sink traits that the
//! format decoders and encoders implement.
//!
//! Times are integer microseconds after the file's time shift. Polarity is 1 for ON (brighter)
//! and 0 for OFF. A source yields events in file order; real files are almost but not exactly
//! time-sorted (EVT3 TIME_LOW may step back a few µs), so consumers must not assume strict order.

pub mod damage;

use crate::error::Result;
pub use damage::DamageReport;
use serde::Serialize;

/// Sensor size in pixels. Valid pixels are `0..width` × `0..height`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct Geometry {
    pub width: u32,
    pub height: u32,
}

impl Geometry {
    pub const GEN3: Geometry = Geometry { width: 640, height: 480 };
    pub const GEN41: Geometry = Geometry { width: 1280, height: 720 };

    pub fn contains(&self, x: u32, y: u32) -> bool {
        x < self.width && y < self.height
    }

    /// Longest side accepted from a header or `--geometry`: 8× the largest event sensor sold
    /// (IMX636, 1280×720), far past what any format's coordinates can address (EVT 3.0/2.x:
    /// 11 bits).
    pub const MAX_SIDE: u32 = 1 << 14;
    /// Most pixels accepted: `2·width·height < 2³¹`, so per-pixel, per-polarity indices fit in
    /// an `i32`/`u32` and a per-pixel map of 8-byte cells stays ≤ 256 MiB.
    pub const MAX_PIXELS: u64 = 1 << 25;
    pub const LIMIT_TEXT: &'static str =
        "each side must be 1..=16384 and width·height ≤ 33554432 (2^25, so 2·width·height < 2^31)";

    /// True when the geometry is within [`Geometry::MAX_SIDE`] and [`Geometry::MAX_PIXELS`].
    pub fn is_supported(&self) -> bool {
        (1..=Self::MAX_SIDE).contains(&self.width)
            && (1..=Self::MAX_SIDE).contains(&self.height)
            && self.width as u64 * self.height as u64 <= Self::MAX_PIXELS
    }
}

impl std::fmt::Display for Geometry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// One CD event, for code that prefers rows to columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Event {
    pub t: i64,
    pub x: u16,
    pub y: u16,
    pub p: u8,
}

/// An external trigger edge; kept apart from CD events.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct Trigger {
    pub t: i64,
    pub id: u8,
    pub value: u8,
}

/// A batch of CD events as parallel columns, in file order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EventBatch {
    pub t: Vec<i64>,
    pub x: Vec<u16>,
    pub y: Vec<u16>,
    pub p: Vec<u8>,
}

impl EventBatch {
    pub fn with_capacity(n: usize) -> Self {
        EventBatch {
            t: Vec::with_capacity(n),
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            p: Vec::with_capacity(n),
        }
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    pub fn clear(&mut self) {
        self.t.clear();
        self.x.clear();
        self.y.clear();
        self.p.clear();
    }

    #[inline]
    pub fn push(&mut self, e: Event) {
        self.t.push(e.t);
        self.x.push(e.x);
        self.y.push(e.y);
        self.p.push(e.p);
    }

    #[inline]
    pub fn get(&self, i: usize) -> Event {
        Event { t: self.t[i], x: self.x[i], y: self.y[i], p: self.p[i] }
    }

    pub fn iter(&self) -> impl ExactSizeIterator<Item = Event> + '_ {
        (0..self.len()).map(move |i| self.get(i))
    }

    pub fn extend_from(&mut self, other: &EventBatch) {
        self.t.extend_from_slice(&other.t);
        self.x.extend_from_slice(&other.x);
        self.y.extend_from_slice(&other.y);
        self.p.extend_from_slice(&other.p);
    }

    pub fn truncate(&mut self, n: usize) {
        self.t.truncate(n);
        self.x.truncate(n);
        self.y.truncate(n);
        self.p.truncate(n);
    }

    /// Drop the first `n` events (used when a seek lands inside a batch).
    pub fn drain_front(&mut self, n: usize) {
        let n = n.min(self.len());
        self.t.drain(..n);
        self.x.drain(..n);
        self.y.drain(..n);
        self.p.drain(..n);
    }
}

impl FromIterator<Event> for EventBatch {
    fn from_iter<I: IntoIterator<Item = Event>>(iter: I) -> Self {
        let mut b = EventBatch::default();
        for e in iter {
            b.push(e);
        }
        b
    }
}

/// Counters a decoder keeps while it streams (for `info` and for honest reporting).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DecodeStats {
    /// Words of a type this decoder does not know, or known types it ignores (e.g. OTHERS).
    pub unknown_words: u64,
    /// The part of `unknown_words` the format does not define at all (not OTHERS/CONTINUED,
    /// which cameras write): out-of-protocol words, a sign of damage (`formats::validate`).
    pub invalid_words: u64,
    /// Events dropped because they lie outside the sensor geometry.
    pub out_of_sensor: u64,
    /// Times the time base wrapped.
    pub time_wraps: u64,
}

/// Default number of events per batch: large enough to amortise per-batch work, small enough
/// (~1.5 MB in columns) that peak memory does not depend on the file size.
pub const DEFAULT_BATCH: usize = 1 << 17;

/// A streaming reader of CD events. Implementations hold bounded memory regardless of file size.
pub trait EventSource: Send {
    /// Sensor geometry from the header (or the user's override).
    fn geometry(&self) -> Geometry;

    /// Clear `batch` and fill it with up to `max` next events in file order. Returns `Ok(false)`
    /// once the stream is exhausted (then `batch` is empty). Corrupt data is an error naming
    /// the file and byte offset.
    fn next_batch(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool>;

    /// Drain the triggers decoded so far (they arrive interleaved with the events).
    fn take_triggers(&mut self) -> Vec<Trigger>;

    /// Decoder counters so far.
    fn stats(&self) -> DecodeStats {
        DecodeStats::default()
    }

    /// File offset of the next byte the decoder will read (word-stream formats only), so that
    /// damage can be reported where it is.
    fn byte_offset(&self) -> Option<u64> {
        None
    }

    /// Signs of damage seen so far, when the source checks for them (files opened through
    /// [`crate::formats`] do; see [`crate::formats::validate`]).
    fn damage(&self) -> Option<DamageReport> {
        None
    }
}

/// Inside an `impl EventSource`: the named methods, each passed on to the source in field
/// `$inner` (a wrapper writes only what it changes): `forward_source!(inner: geometry, stats);`.
macro_rules! forward_source {
    ($inner:tt: $($method:ident),+ $(,)?) => {
        $(crate::events::forward_source!(@ $inner $method);)+
    };
    (@ $inner:tt geometry) => {
        fn geometry(&self) -> crate::events::Geometry {
            self.$inner.geometry()
        }
    };
    (@ $inner:tt next_batch) => {
        fn next_batch(&mut self, batch: &mut crate::events::EventBatch, max: usize) -> crate::error::Result<bool> {
            self.$inner.next_batch(batch, max)
        }
    };
    (@ $inner:tt take_triggers) => {
        fn take_triggers(&mut self) -> Vec<crate::events::Trigger> {
            self.$inner.take_triggers()
        }
    };
    (@ $inner:tt stats) => {
        fn stats(&self) -> crate::events::DecodeStats {
            self.$inner.stats()
        }
    };
    (@ $inner:tt byte_offset) => {
        fn byte_offset(&self) -> Option<u64> {
            self.$inner.byte_offset()
        }
    };
    (@ $inner:tt damage) => {
        fn damage(&self) -> Option<crate::events::DamageReport> {
            self.$inner.damage()
        }
    };
}
pub(crate) use forward_source;

/// Where encoders write. `finish` flushes and reports I/O errors that a drop would hide.
pub trait EventSink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()>;
    fn write_triggers(&mut self, triggers: &[Trigger]) -> Result<()>;
    fn finish(self: Box<Self>) -> Result<()>;
}

/// An in-memory source, for tests and for the synthetic generator.
pub struct VecSource {
    geometry: Geometry,
    events: EventBatch,
    triggers: Vec<Trigger>,
    pos: usize,
}

impl VecSource {
    pub fn new(geometry: Geometry, events: EventBatch, triggers: Vec<Trigger>) -> Self {
        VecSource { geometry, events, triggers, pos: 0 }
    }
}

impl EventSource for VecSource {
    fn geometry(&self) -> Geometry {
        self.geometry
    }

    fn next_batch(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool> {
        batch.clear();
        let end = (self.pos + max.max(1)).min(self.events.len());
        batch.t.extend_from_slice(&self.events.t[self.pos..end]);
        batch.x.extend_from_slice(&self.events.x[self.pos..end]);
        batch.y.extend_from_slice(&self.events.y[self.pos..end]);
        batch.p.extend_from_slice(&self.events.p[self.pos..end]);
        self.pos = end;
        Ok(!batch.is_empty())
    }

    fn take_triggers(&mut self) -> Vec<Trigger> {
        std::mem::take(&mut self.triggers)
    }
}

/// Counts what passes through a source: events, and the first and last time seen (for event
/// rates per sequence; FRED has heavily subsampled files that users need to see).
pub struct Metered<'a> {
    inner: &'a mut dyn EventSource,
    pub events: u64,
    pub t_first: Option<i64>,
    pub t_last: Option<i64>,
}

impl<'a> Metered<'a> {
    pub fn new(inner: &'a mut dyn EventSource) -> Self {
        Metered { inner, events: 0, t_first: None, t_last: None }
    }

    /// Mean events per second between the first and last event (`None` below two distinct times).
    pub fn rate_per_s(&self) -> Option<f64> {
        match (self.t_first, self.t_last) {
            (Some(a), Some(b)) if b > a => Some(self.events as f64 / ((b - a) as f64 / 1e6)),
            _ => None,
        }
    }
}

impl EventSource for Metered<'_> {
    forward_source!(inner: geometry, take_triggers, stats, byte_offset, damage);

    fn next_batch(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool> {
        let more = self.inner.next_batch(batch, max)?;
        if let (Some(&a), Some(&b)) = (batch.t.first(), batch.t.last()) {
            self.t_first.get_or_insert(a);
            self.t_last = Some(b);
            self.events += batch.len() as u64;
        }
        Ok(more)
    }
}

/// Read a whole source into memory. Only for tests and small files: the pipeline streams.
pub fn read_all(source: &mut dyn EventSource) -> Result<(EventBatch, Vec<Trigger>)> {
    let mut all = EventBatch::default();
    let mut batch = EventBatch::with_capacity(DEFAULT_BATCH);
    let mut triggers = Vec::new();
    while source.next_batch(&mut batch, DEFAULT_BATCH)? {
        all.extend_from(&batch);
        triggers.extend(source.take_triggers());
    }
    triggers.extend(source.take_triggers());
    Ok((all, triggers))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vec_source_yields_events_in_batches_of_the_requested_size() {
        let events: EventBatch = (0..10)
            .map(|i| Event { t: i, x: i as u16, y: 2 * i as u16, p: (i % 2) as u8 })
            .collect();
        let mut src = VecSource::new(Geometry::GEN3, events.clone(), vec![]);
        let mut b = EventBatch::default();
        let mut sizes = vec![];
        while src.next_batch(&mut b, 4).unwrap() {
            sizes.push(b.len());
        }
        assert_eq!(sizes, vec![4, 4, 2]);
        let mut src = VecSource::new(Geometry::GEN3, events.clone(), vec![]);
        assert_eq!(read_all(&mut src).unwrap().0, events);
    }

    #[test]
    fn metered_source_counts_events_and_their_time_span() {
        let events: EventBatch =
            (0..=1000).map(|i| Event { t: 1000 * i, x: 0, y: 0, p: 1 }).collect();
        let mut inner = VecSource::new(Geometry::GEN3, events, vec![]);
        let mut m = Metered::new(&mut inner);
        let (all, _) = read_all(&mut m).unwrap();
        assert_eq!((m.events, m.t_first, m.t_last), (1001, Some(0), Some(1_000_000)));
        assert_eq!(m.rate_per_s(), Some(1001.0));
        assert_eq!(all.len(), 1001);
    }
}
