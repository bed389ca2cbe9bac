//! Event file formats: Prophesee EVT 3.0, EVT 2.0, EVT 2.1 (both word layouts) `.raw` files
//! and `.dat` files (docs/formats.md). Each has a streaming decoder (an
//! [`crate::events::EventSource`] with bounded memory) and an encoder (an
//! [`crate::events::EventSink`]).
//!
//! - [`open`] detects the format from the header (or the `.dat` extension) and streams events
//!   in batches; [`open_seekable`] does the same and can also restrict the stream to a time
//!   range `[t0, t1)` through a coarse index ([`SeekableSource::seek_range`]).
//! - [`open_bytes`] decodes an in-memory file (tests, fuzzing), [`open_reader`] any
//!   `Read + Seek`; [`format_of`] reads only the header.
//! - [`create`] writes a file; the writers also work on any `Write` (e.g.
//!   [`evt3::Evt3Writer::new`]).
//!
//! Times are µs after the time shift: by default OpenEB's (so times match Metavision tools and
//! FRED's annotations), [`OpenOptions::ts_shift_us`] when a `events.raw.tmp_index` gives one,
//! none with `time_shift: false`.

/// The [`EventSink`](crate::events::EventSink) of a `.raw` writer: batches go to its `write`,
/// triggers are queued in time order in the field named second (its `write` interleaves them
/// with the events), `finish` flushes through `finish_into`.
macro_rules! raw_event_sink {
    ($writer:ident, $($pending:ident).+) => {
        impl<W: std::io::Write> crate::events::EventSink for $writer<W> {
            fn write_batch(&mut self, batch: &crate::events::EventBatch) -> crate::error::Result<()> {
                self.write(batch)
            }
            fn write_triggers(&mut self, triggers: &[crate::events::Trigger]) -> crate::error::Result<()> {
                self.$($pending).+.extend_from_slice(triggers);
                self.$($pending).+.sort_by_key(|t| t.t);
                Ok(())
            }
            fn finish(self: Box<Self>) -> crate::error::Result<()> {
                self.finish_into().map(|_| ())
            }
        }
    };
}
pub(crate) use raw_event_sink;

mod columns;
mod create;
pub mod dat;
pub mod evt2;
pub mod evt21;
pub mod evt3;
pub mod hdf5;
pub mod header;
pub mod index;
mod open;
pub mod parallel;
pub mod stream;
mod timebase;
pub mod validate;

use crate::error::Result;
use crate::events::{EventSource, Geometry};
pub use create::{create, encode_to_vec};
pub use open::{
    detect, format_of, open, open_bytes, open_parallel, open_reader, open_seekable, open_sequential,
};

/// The formats this module reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Format {
    /// Prophesee EVT 3.0 (16-bit words).
    Evt3,
    /// Prophesee EVT 2.0 (32-bit words).
    Evt2,
    /// Prophesee EVT 2.1, GenX320 layout (64-bit little-endian words, mask in the low half).
    Evt21,
    /// Prophesee EVT 2.1, IMX636 layout (`endianness=legacy`: info word, then mask word).
    Evt21Legacy,
    /// Prophesee DAT (8-byte CD records).
    Dat,
    /// Prophesee HDF5 (`/CD/events`, ECF-compressed chunks): FRED's current release.
    Hdf5,
}

impl Format {
    pub fn name(&self) -> &'static str {
        match self {
            Format::Evt3 => "EVT3",
            Format::Evt2 => "EVT2",
            Format::Evt21 => "EVT2.1",
            Format::Evt21Legacy => "EVT2.1 (legacy layout)",
            Format::Dat => "DAT",
            Format::Hdf5 => "HDF5 (ECF)",
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How decoded times are shifted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeShift {
    /// Times as encoded.
    None,
    /// OpenEB's default: EVT3 subtracts `(first_TIME_HIGH − 1) << 12` (nothing when it is 0),
    /// EVT2/2.1 subtract `first_TIME_HIGH << 6`; DAT times are not shifted.
    Default,
    /// Subtract this many µs (a FRED `events.raw.tmp_index`'s `ts_shift_us`).
    Fixed(i64),
}

/// Options for [`open`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OpenOptions {
    /// Apply a time shift (default true): `ts_shift_us` when given, else OpenEB's default.
    pub time_shift: bool,
    /// Sensor geometry (`--geometry WxH`): required when the header gives none; one that
    /// contradicts the header's is [`Error::Usage`](crate::error::Error::Usage).
    pub geometry: Option<Geometry>,
    /// Shift from `events.raw.tmp_index`, used instead of the default shift.
    pub ts_shift_us: Option<i64>,
    /// Signs of damage (see [`validate`]) are an error instead of a [`validate::DamageReport`].
    pub strict: bool,
}

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions { time_shift: true, geometry: None, ts_shift_us: None, strict: false }
    }
}

impl OpenOptions {
    pub fn shift(&self) -> TimeShift {
        match (self.time_shift, self.ts_shift_us) {
            (false, _) => TimeShift::None,
            (true, Some(s)) => TimeShift::Fixed(s),
            (true, None) => TimeShift::Default,
        }
    }
}

/// Summary of a file's coarse time index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IndexSummary {
    pub events: u64,
    pub time_range: Option<(i64, i64)>,
    pub checkpoints: usize,
}

/// An event source that can also stream only the events of a time range.
pub trait SeekableSource: EventSource {
    /// The file's format.
    fn format(&self) -> Format;

    /// Restrict the stream to events with `t0 <= t < t1` (times after the shift). The next
    /// `next_batch` calls yield exactly those events, in file order, then `false`. The first
    /// call builds the time index (one decoding pass over the file); later calls seek through
    /// it. Triggers are not range-filtered; `take_triggers` returns those decoded on the way.
    fn seek_range(&mut self, t0: i64, t1: i64) -> Result<()>;

    /// Stream the whole file again from its start.
    fn rewind(&mut self) -> Result<()>;

    /// Build (once) and summarise the time index.
    fn index_summary(&mut self) -> Result<IndexSummary>;
}
