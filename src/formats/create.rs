//! Creating event files: the writer of each format behind [`EventSink`].

use super::{dat, evt2, evt21, evt3, hdf5, Format};
use crate::error::{Error, Result};
use crate::events::{EventBatch, EventSink, Geometry, Trigger};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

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
