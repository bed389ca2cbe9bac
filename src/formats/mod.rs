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

/// The [`EventSink`] of a `.raw` writer: batches go to its `write`, triggers are queued in time
/// order in the field named second (its `write` interleaves them with the events), `finish`
/// flushes through `finish_into`.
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
pub mod dat;
pub mod evt2;
pub mod evt21;
pub mod evt3;
pub mod hdf5;
pub mod header;
pub mod index;
pub mod parallel;
pub mod stream;
mod timebase;
pub mod validate;

use crate::error::{Error, Result};
use crate::events::{EventBatch, EventSink, EventSource, Geometry, Trigger};
use header::Header;
use std::fs::File;
use std::io::{BufWriter, Cursor, Read, Seek};
use std::path::Path;
use stream::{WordDecoder, WordReader};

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
    /// contradicts the header's is [`Error::Usage`].
    pub geometry: Option<Geometry>,
    /// Shift from `events.raw.tmp_index`, used instead of the default shift.
    pub ts_shift_us: Option<i64>,
    /// Signs of damage (see [`validate`]) are an error instead of a [`validate::DamageReport`].
    pub strict: bool,
}

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions {
            time_shift: true,
            geometry: None,
            ts_shift_us: None,
            strict: false,
        }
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

struct Reader<D: WordDecoder, R: Read + Seek + Send> {
    format: Format,
    inner: WordReader<D, R>,
}

impl<D: WordDecoder, R: Read + Seek + Send> EventSource for Reader<D, R> {
    crate::events::forward_source!(inner: geometry, next_batch, take_triggers, stats);
    fn byte_offset(&self) -> Option<u64> {
        Some(self.inner.offset())
    }
}

impl<D: WordDecoder, R: Read + Seek + Send> SeekableSource for Reader<D, R> {
    fn format(&self) -> Format {
        self.format
    }
    fn seek_range(&mut self, t0: i64, t1: i64) -> Result<()> {
        self.inner.seek_range(t0, t1)
    }
    fn rewind(&mut self) -> Result<()> {
        self.inner.rewind()
    }
    fn index_summary(&mut self) -> Result<IndexSummary> {
        let ix = self.inner.time_index()?;
        Ok(IndexSummary {
            events: ix.events(),
            time_range: ix.time_range(),
            checkpoints: ix.entries().len(),
        })
    }
}

/// The HDF5 reader behind the [`SeekableSource`] interface, with an optional fixed time shift
/// (`--event-time-offset-us`, or a sequence's `ts_shift_us`).
struct Hdf5Seekable {
    inner: hdf5::Hdf5Source,
    shift: i64,
}

impl EventSource for Hdf5Seekable {
    crate::events::forward_source!(inner: geometry, stats);
    fn next_batch(&mut self, batch: &mut EventBatch, max: usize) -> Result<bool> {
        let more = self.inner.next_batch(batch, max)?;
        if self.shift != 0 {
            batch.t.iter_mut().for_each(|t| *t = t.saturating_sub(self.shift));
        }
        Ok(more)
    }
    fn take_triggers(&mut self) -> Vec<Trigger> {
        let mut tr = self.inner.take_triggers();
        tr.iter_mut().for_each(|x| x.t = x.t.saturating_sub(self.shift));
        tr
    }
}

impl SeekableSource for Hdf5Seekable {
    fn format(&self) -> Format {
        Format::Hdf5
    }
    fn seek_range(&mut self, t0: i64, t1: i64) -> Result<()> {
        self.inner.seek(t0.saturating_add(self.shift))?;
        self.inner.set_end_time(Some(t1.saturating_add(self.shift)));
        Ok(())
    }
    fn rewind(&mut self) -> Result<()> {
        self.inner.seek_event(0);
        self.inner.set_end_time(None);
        Ok(())
    }
    fn index_summary(&mut self) -> Result<IndexSummary> {
        Ok(IndexSummary {
            events: self.inner.len(),
            time_range: self
                .inner
                .time_span()?
                .map(|(a, b)| (a.saturating_sub(self.shift), b.saturating_sub(self.shift))),
            checkpoints: self.inner.container().index.as_ref().map_or(0, |ix| ix.ids.len()),
        })
    }
}

/// Open an event file, detecting its format from the header (`% format …`, `% evt …`) or, for
/// DAT, the `.dat` extension. Word formats decode on all rayon threads
/// ([`parallel::ParallelReader`]: the sequential reader's events, counters and errors).
pub fn open(path: &Path, opts: &OpenOptions) -> Result<Box<dyn EventSource>> {
    if is_hdf5(path) || path.is_dir() {
        return Ok(open_seekable(path, opts)?);
    }
    let f = File::open(path).map_err(|e| Error::read(path, e))?;
    open_parallel(path, f, opts, parallel::CHUNK_BYTES, 0)
}

/// The sequential reader behind [`open`] as it was before parallel decoding (benches, tests).
pub fn open_sequential(path: &Path, opts: &OpenOptions) -> Result<Box<dyn EventSource>> {
    Ok(open_seekable(path, opts)?)
}

/// A parallel reader of a word-format stream over any `Read + Seek`: rounds of `chunks`
/// chunks of `chunk_bytes` (0 chunks: chosen from the thread count).
pub fn open_parallel<R: Read + Seek + Send + 'static>(
    path: &Path,
    mut r: R,
    opts: &OpenOptions,
    chunk_bytes: usize,
    chunks: usize,
) -> Result<Box<dyn EventSource>> {
    let h = header::read_header(&mut r, path)?;
    let format = detect(path, &h)?;
    let shift = opts.shift();
    let checks = (opts.strict, shift);
    #[allow(clippy::too_many_arguments)] // the reader's parts, each passed once
    fn boxed<D: parallel::SplitDecoder + 'static, R: Read + Seek + Send + 'static>(
        path: &Path,
        mut r: R,
        start: u64,
        g: Geometry,
        d: D,
        chunk_bytes: usize,
        chunks: usize,
        (strict, shift): (bool, TimeShift),
    ) -> Result<Box<dyn EventSource>> {
        r.seek(std::io::SeekFrom::Start(start)).map_err(|e| Error::read(path, e))?;
        let reader = parallel::ParallelReader::new(path, r, start, g, d, chunk_bytes, chunks);
        // The same damage checks as every other opened file.
        Ok(Box::new(validate::Validated::new(Box::new(reader), path, strict, shift)))
    }
    match format {
        Format::Evt3 => {
            let g = need_geometry(path, header::raw_geometry(&h), opts)?;
            boxed(path, r, h.len, g, evt3::Evt3Decoder::new(g, shift), chunk_bytes, chunks, checks)
        }
        Format::Evt2 => {
            let g = need_geometry(path, header::raw_geometry(&h), opts)?;
            boxed(path, r, h.len, g, evt2::Evt2Decoder::new(g, shift), chunk_bytes, chunks, checks)
        }
        Format::Evt21 | Format::Evt21Legacy => {
            let g = need_geometry(path, header::raw_geometry(&h), opts)?;
            let d = evt21::Evt21Decoder::new(g, shift, format == Format::Evt21Legacy);
            boxed(path, r, h.len, g, d, chunk_bytes, chunks, checks)
        }
        Format::Dat => {
            let g = need_geometry(path, header::dat_geometry(&h), opts)?;
            let start = dat::read_preamble(&mut r, path, h.len)?;
            boxed(path, r, start, g, dat::DatDecoder::new(g, shift), chunk_bytes, chunks, checks)
        }
        Format::Hdf5 => Err(Error::unsupported(
            path,
            "HDF5 is read from a file path (formats::open), not from a byte stream",
        )),
    }
}

/// As [`open`], with time-range seeking.
pub fn open_seekable(path: &Path, opts: &OpenOptions) -> Result<Box<dyn SeekableSource>> {
    if is_hdf5(path) {
        return Ok(checked(open_hdf5(path, opts)?, path, opts));
    }
    if path.is_dir() {
        return Err(Error::read(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a folder, not an event file"),
        ));
    }
    let f = File::open(path).map_err(|e| Error::read(path, e))?;
    open_reader(path, f, opts)
}

/// Every opened file goes through the damage checks (`validate`).
fn checked(inner: Box<dyn SeekableSource>, path: &Path, opts: &OpenOptions) -> Box<dyn SeekableSource> {
    Box::new(validate::Validated::new(inner, path, opts.strict, opts.shift()))
}

fn open_hdf5(path: &Path, opts: &OpenOptions) -> Result<Box<dyn SeekableSource>> {
    let mut s = hdf5::open(path)?;
    if let Some(g) = opts.geometry {
        agree_geometry(path, g, s.container().geometry_from_file.then(|| s.geometry()))?;
        s.set_geometry(g);
    }
    // HDF5 times are used as stored (docs/formats.md, "Prophesee HDF5"); only an explicit shift applies.
    let shift = match opts.shift() {
        TimeShift::Fixed(s) => s,
        TimeShift::None | TimeShift::Default => 0,
    };
    check_geometry(path, s.geometry())?;
    Ok(Box::new(Hdf5Seekable { inner: s, shift }))
}

/// The format of an event file, from its header (or `.dat` extension) alone.
pub fn format_of(path: &Path) -> Result<Format> {
    if is_hdf5(path) {
        return Ok(Format::Hdf5);
    }
    let mut f = File::open(path).map_err(|e| Error::read(path, e))?;
    let h = header::read_header(&mut f, path)?;
    detect(path, &h)
}

/// Decode an in-memory file; `label` names it in errors and decides DAT by its extension.
pub fn open_bytes(label: &Path, bytes: Vec<u8>, opts: &OpenOptions) -> Result<Box<dyn SeekableSource>> {
    open_reader(label, Cursor::new(bytes), opts)
}

fn is_hdf5(path: &Path) -> bool {
    matches!(
        path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()),
        Some(e) if e == "hdf5" || e == "h5"
    )
}

fn is_dat(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("dat"))
}

/// The format a header declares, if any.
pub fn detect(path: &Path, h: &Header) -> Result<Format> {
    let legacy = h
        .format_option("endianness")
        .or_else(|| h.get("endianness"))
        .is_some_and(|v| v.eq_ignore_ascii_case("legacy"));
    let evt21 = if legacy {
        Format::Evt21Legacy
    } else {
        Format::Evt21
    };
    if let Some(name) = h.format_name() {
        return match name.to_ascii_uppercase().as_str() {
            "EVT3" | "EVT3.0" | "EVT30" => Ok(Format::Evt3),
            "EVT2" | "EVT2.0" | "EVT20" => Ok(Format::Evt2),
            "EVT21" | "EVT2.1" => Ok(evt21),
            other => Err(Error::header(path, format!("unknown `% format {other}`"))),
        };
    }
    if let Some(v) = h.get("evt") {
        return match v.trim() {
            "3.0" | "3" => Ok(Format::Evt3),
            "2.0" | "2" => Ok(Format::Evt2),
            "2.1" => Ok(evt21),
            other => Err(Error::header(path, format!("unknown `% evt {other}`"))),
        };
    }
    if is_dat(path) {
        return Ok(Format::Dat);
    }
    Err(Error::header(
        path,
        if h.lines.is_empty() {
            "no `% ` header lines: not a Prophesee .raw file (or its header is missing)".to_string()
        } else {
            "header has no `% format` or `% evt` line, cannot tell the event format".to_string()
        },
    ))
}

fn need_geometry(path: &Path, found: Option<Geometry>, opts: &OpenOptions) -> Result<Geometry> {
    if let Some(g) = opts.geometry {
        agree_geometry(path, g, found)?;
    }
    let g = opts.geometry.or(found).ok_or_else(|| {
        Error::header(
            path,
            "header gives no sensor geometry (no width/height, `% geometry` or known system_ID); \
             pass --geometry WxH",
        )
    })?;
    check_geometry(path, g)?;
    Ok(g)
}

/// `--geometry` is for files whose header gives none: one that contradicts the header would
/// make every event beyond it look like damage of the file, so it is a usage error instead.
fn agree_geometry(path: &Path, given: Geometry, found: Option<Geometry>) -> Result<()> {
    match found {
        Some(h) if h != given => Err(Error::Usage(format!(
            "--geometry {given} contradicts {}, whose header gives {h}; --geometry is only for files whose header gives no geometry",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// The geometry every later stage can index without overflow ([`Geometry::is_supported`]).
fn check_geometry(path: &Path, g: Geometry) -> Result<()> {
    if g.is_supported() {
        Ok(())
    } else {
        Err(Error::unsupported(path, format!("sensor geometry {g}: {}", Geometry::LIMIT_TEXT)))
    }
}

/// Decode from any `Read + Seek` (a file, a `Cursor`); `label` names it in errors and decides
/// DAT by its extension when the header does not say.
pub fn open_reader<R: Read + Seek + Send + 'static>(
    path: &Path,
    mut r: R,
    opts: &OpenOptions,
) -> Result<Box<dyn SeekableSource>> {
    let h = header::read_header(&mut r, path)?;
    let format = detect(path, &h)?;
    let shift = opts.shift();
    fn boxed<D: WordDecoder, R: Read + Seek + Send + 'static>(
        format: Format,
        inner: WordReader<D, R>,
    ) -> Box<dyn SeekableSource> {
        Box::new(Reader { format, inner })
    }
    let src = match format {
        Format::Evt3 => {
            let g = need_geometry(path, header::raw_geometry(&h), opts)?;
            let d = evt3::Evt3Decoder::new(g, shift);
            boxed(format, WordReader::new(path, r, h.len, g, d)?)
        }
        Format::Evt2 => {
            let g = need_geometry(path, header::raw_geometry(&h), opts)?;
            let d = evt2::Evt2Decoder::new(g, shift);
            boxed(format, WordReader::new(path, r, h.len, g, d)?)
        }
        Format::Evt21 | Format::Evt21Legacy => {
            let g = need_geometry(path, header::raw_geometry(&h), opts)?;
            let d = evt21::Evt21Decoder::new(g, shift, format == Format::Evt21Legacy);
            boxed(format, WordReader::new(path, r, h.len, g, d)?)
        }
        Format::Dat => {
            let g = need_geometry(path, header::dat_geometry(&h), opts)?;
            let start = dat::read_preamble(&mut r, path, h.len)?;
            let d = dat::DatDecoder::new(g, shift);
            boxed(format, WordReader::new(path, r, start, g, d)?)
        }
        Format::Hdf5 => {
            return Err(Error::unsupported(
                path,
                "HDF5 is read from a file path (formats::open), not from a byte stream",
            ))
        }
    };
    Ok(checked(src, path, opts))
}

/// Create an event file of `format` at `path` (buffered; call `finish` to flush).
pub fn create(path: &Path, format: Format, geometry: Geometry) -> Result<Box<dyn EventSink>> {
    if format == Format::Hdf5 {
        return Ok(Box::new(hdf5::create(path, geometry)?));
    }
    let f = File::create(path).map_err(|e| Error::write(path, e))?;
    raw_sink(BufWriter::with_capacity(1 << 20, f), format, geometry, path)
}

/// Encode events into an in-memory file of `format` (tests, fuzzing, examples).
pub fn encode_to_vec(
    format: Format,
    geometry: Geometry,
    events: &EventBatch,
    triggers: &[Trigger],
) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut sink = raw_sink(&mut out, format, geometry, Path::new("<memory>"))?;
    sink.write_triggers(triggers)?;
    sink.write_batch(events)?;
    sink.finish()?;
    Ok(out)
}

/// The writer of a stream format over any `Write`; `path` names it in errors.
fn raw_sink<'a, W: std::io::Write + 'a>(
    w: W,
    format: Format,
    geometry: Geometry,
    path: &Path,
) -> Result<Box<dyn EventSink + 'a>> {
    Ok(match format {
        Format::Evt3 => Box::new(evt3::Evt3Writer::with_path(w, geometry, path)?),
        Format::Evt2 => Box::new(evt2::Evt2Writer::with_path(w, geometry, path)?),
        Format::Evt21 => Box::new(evt21::Evt21Writer::with_path(w, geometry, false, path)?),
        Format::Evt21Legacy => Box::new(evt21::Evt21Writer::with_path(w, geometry, true, path)?),
        Format::Dat => Box::new(dat::DatWriter::with_path(w, geometry, path)?),
        Format::Hdf5 => {
            return Err(Error::unsupported(
                path,
                "HDF5 is written to a file path (formats::create), not to a byte stream",
            ))
        }
    })
}
