//! Opening event files: format detection from the header, the geometry checks, and the
//! sequential, parallel and seekable readers of each format behind the source traits.

use super::header::{self, Header};
use super::stream::{WordDecoder, WordReader};
use super::{dat, evt2, evt21, evt3, hdf5, parallel, validate};
use super::{Format, IndexSummary, OpenOptions, SeekableSource, TimeShift};
use crate::error::{Error, Result};
use crate::events::{EventBatch, EventSource, Geometry, Trigger};
use std::fs::File;
use std::io::{Cursor, Read, Seek};
use std::path::Path;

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
fn checked(
    inner: Box<dyn SeekableSource>,
    path: &Path,
    opts: &OpenOptions,
) -> Box<dyn SeekableSource> {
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
pub fn open_bytes(
    label: &Path,
    bytes: Vec<u8>,
    opts: &OpenOptions,
) -> Result<Box<dyn SeekableSource>> {
    open_reader(label, Cursor::new(bytes), opts)
}

fn is_hdf5(path: &Path) -> bool {
    matches!(
        path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()),
        Some(e) if e == "hdf5" || e == "h5"
    )
}

fn is_dat(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("dat"))
}

/// The format a header declares, if any.
pub fn detect(path: &Path, h: &Header) -> Result<Format> {
    let legacy = h
        .format_option("endianness")
        .or_else(|| h.get("endianness"))
        .is_some_and(|v| v.eq_ignore_ascii_case("legacy"));
    let evt21 = if legacy { Format::Evt21Legacy } else { Format::Evt21 };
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
