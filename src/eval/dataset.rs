//! Which sequences an evaluation covers and what each brings (annotations, RPM).
//!
//! A FRED root holds one folder per sequence id, `<root>/<id>/coordinates.txt` with, when
//! recorded, `<id>/Event/events.raw` or `<id>/Event/events.hdf5`. RPM for `kalman-rpm` comes
//! from `<id>/rpm.csv` (the output of `rotorcast rpm`) when present; a sequence with neither
//! RPM nor events still scores `linear` and `kalman`.

use crate::error::{Error, Result};
use crate::eval::rpm_csv;
use crate::eval::SequenceInput;
use crate::fred::annotations::{self, ParseOptions};
use crate::fred::splits::{self, Half};
use std::path::{Path, PathBuf};

/// Ids to evaluate: a named split's half, `all` (every numeric folder under `root` with an
/// annotation file, sorted), or a split file.
pub fn resolve_split(root: &Path, split: &str, half: Half, annotation_file: &str) -> Result<Vec<String>> {
    if let Some(ids) = splits::named(split, half) {
        return Ok(ids.iter().map(u32::to_string).collect());
    }
    if split == "all" {
        let rd = std::fs::read_dir(root).map_err(|e| Error::read(root, e))?;
        let mut ids: Vec<(u64, String)> = Vec::new();
        for entry in rd {
            let entry = entry.map_err(|e| Error::read(root, e))?;
            let name = entry.file_name().to_string_lossy().to_string();
            if let Ok(n) = name.parse::<u64>() {
                if entry.path().join(annotation_file).is_file() {
                    ids.push((n, name));
                }
            }
        }
        ids.sort();
        if ids.is_empty() {
            return Err(Error::Usage(format!("{}: no sequence folders `<id>/{annotation_file}` found", root.display())));
        }
        return Ok(ids.into_iter().map(|(_, s)| s).collect());
    }
    let path = Path::new(split);
    if !path.is_file() {
        return Err(Error::Usage(format!("--split {split:?}: not canonical, challenging, all, or an existing file")));
    }
    Ok(splits::read(path)?.iter().map(u32::to_string).collect())
}

/// What was found in a sequence folder.
#[derive(Clone, Debug)]
pub struct SequenceFiles {
    pub dir: PathBuf,
    pub annotations: PathBuf,
    pub events: Option<PathBuf>,
    pub rpm_csv: Option<PathBuf>,
}

pub fn find_files(dir: &Path, annotation_file: &str) -> Result<SequenceFiles> {
    if !dir.is_dir() {
        return Err(Error::read(dir, std::io::Error::new(std::io::ErrorKind::NotFound, "sequence folder not found")));
    }
    let annotations = dir.join(annotation_file);
    if !annotations.is_file() {
        return Err(Error::read(&annotations, std::io::Error::new(std::io::ErrorKind::NotFound, "annotation file not found")));
    }
    let events = ["Event/events.raw", "Event/events.hdf5"].iter().map(|p| dir.join(p)).find(|p| p.is_file());
    let rpm_csv = Some(dir.join("rpm.csv")).filter(|p| p.is_file());
    Ok(SequenceFiles { dir: dir.to_path_buf(), annotations, events, rpm_csv })
}

/// Load annotations and any precomputed RPM of a sequence folder.
pub fn load(id: &str, files: &SequenceFiles, rpm_override: Option<&Path>) -> Result<SequenceInput> {
    let annotations = annotations::read(&files.annotations, ParseOptions::default())?;
    let rpm_path = rpm_override.or(files.rpm_csv.as_deref());
    let rpm = rpm_path.map(rpm_csv::read).transpose()?;
    Ok(SequenceInput { id: id.to_string(), annotations, rpm, rotor_rpm: None, true_rpm: None })
}
