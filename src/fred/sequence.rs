//! A FRED sequence folder `<id>/`: its event file, annotation file and the
//! Metavision index's time shift.
//!
//! Layout: `<id>/Event/events.hdf5` (current release) or `<id>/Event/events.raw` (older
//! release, EVT3; the HDF5 file is preferred when both exist), `<id>/coordinates.txt` (or
//! `coordinates_rgb.txt` / `interpolated_coordinates.txt` on request), and for the raw file
//! `<id>/Event/events.raw.tmp_index`, whose `% ts_shift_us N` header line gives the shift to
//! subtract from decoded times to align them with the annotations (used instead of OpenEB's
//! default shift). A folder with annotations but no event file is a valid sequence
//! (`events: None`): forecasting without RPM still works on it.

use super::annotations::{self, Annotations, ParseOptions};
use crate::error::{Error, Result};
use crate::events::EventSource;
use crate::formats::{self, header, OpenOptions};
use std::path::{Path, PathBuf};

/// Which annotation file of a sequence to read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AnnotationFile {
    /// `coordinates.txt`: boxes including the RGB padding (FRED's recommendation).
    #[default]
    Coordinates,
    /// `coordinates_rgb.txt`: boxes without the padding.
    Rgb,
    /// `interpolated_coordinates.txt` (older release).
    Interpolated,
}

impl AnnotationFile {
    pub fn file_name(&self) -> &'static str {
        match self {
            AnnotationFile::Coordinates => "coordinates.txt",
            AnnotationFile::Rgb => "coordinates_rgb.txt",
            AnnotationFile::Interpolated => "interpolated_coordinates.txt",
        }
    }
}

/// The kind of event file a sequence has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventFileKind {
    Hdf5,
    Raw,
}

/// One FRED sequence folder.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Sequence {
    /// The folder name (`60` for `…/60/`).
    pub id: String,
    pub dir: PathBuf,
    /// `Event/events.hdf5` or `Event/events.raw`, `None` when the sequence has neither.
    pub events: Option<PathBuf>,
    pub events_kind: Option<EventFileKind>,
    pub annotations: PathBuf,
    /// From `Event/events.raw.tmp_index` (only with the raw event file).
    pub ts_shift_us: Option<i64>,
}

impl Sequence {
    /// Find the files of the sequence in `dir`. Errors (naming the path): the folder is
    /// missing, or it has no annotation file of the requested kind.
    pub fn open(dir: &Path, which: AnnotationFile) -> Result<Sequence> {
        if !dir.is_dir() {
            let why = if dir.exists() { "is not a folder" } else { "no such folder" };
            return Err(Error::read(
                dir,
                std::io::Error::new(std::io::ErrorKind::NotFound, format!("FRED sequence: {why}")),
            ));
        }
        // `60/` and `…/60` name themselves; `.` needs the canonical path.
        let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
        let id = name(dir)
            .or_else(|| dir.canonicalize().ok().as_deref().and_then(name))
            .unwrap_or_default();
        let annotations = dir.join(which.file_name());
        if !annotations.is_file() {
            return Err(Error::read(
                &annotations,
                std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("FRED sequence {id} has no {}", which.file_name()),
                ),
            ));
        }
        let hdf5 = dir.join("Event/events.hdf5");
        let raw = dir.join("Event/events.raw");
        let (events, events_kind) = if hdf5.is_file() {
            (Some(hdf5), Some(EventFileKind::Hdf5))
        } else if raw.is_file() {
            (Some(raw), Some(EventFileKind::Raw))
        } else {
            (None, None)
        };
        let ts_shift_us = match events_kind {
            Some(EventFileKind::Raw) => read_ts_shift(&dir.join("Event/events.raw.tmp_index"))?,
            _ => None,
        };
        Ok(Sequence { id, dir: dir.to_path_buf(), events, events_kind, annotations, ts_shift_us })
    }

    /// The id as a number when the folder name is one.
    pub fn number(&self) -> Option<u32> {
        self.id.parse().ok()
    }

    /// Parse the annotation file.
    pub fn read_annotations(&self, opts: ParseOptions) -> Result<Annotations> {
        annotations::read(&self.annotations, opts)
    }

    /// Open the event file, with `ts_shift_us` from the index when the caller gave none.
    /// `Ok(None)` when the sequence has no event file.
    pub fn open_events(&self, opts: &OpenOptions) -> Result<Option<Box<dyn EventSource>>> {
        let Some(path) = &self.events else { return Ok(None) };
        let mut opts = *opts;
        if opts.ts_shift_us.is_none() {
            opts.ts_shift_us = self.ts_shift_us;
        }
        formats::open(path, &opts).map(Some)
    }
}

/// `ts_shift_us` from a Metavision `.tmp_index` header (`% ts_shift_us N`). `None` when the
/// file is absent or its header has no such key; an unparsable value is an error.
pub fn read_ts_shift(path: &Path) -> Result<Option<i64>> {
    let f = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::read(path, e)),
    };
    let mut r = std::io::BufReader::new(f);
    let h = header::read_header(&mut r, path)?;
    match h.get("ts_shift_us") {
        None => Ok(None),
        Some(v) => match v.trim().parse::<i64>() {
            // Beyond ±2^50 µs (35 years) it cannot be a real shift.
            Ok(s) if s.unsigned_abs() < 1 << 50 => Ok(Some(s)),
            Ok(_) => Err(Error::header(path, format!("`% ts_shift_us {v}` is out of range"))),
            Err(_) => Err(Error::header(path, format!("`% ts_shift_us {v}` is not an integer"))),
        },
    }
}
