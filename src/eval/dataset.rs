//! Which sequences an evaluation covers and what each brings (annotations, RPM).
//!
//! A FRED root holds one folder per sequence id, `<root>/<id>/coordinates.txt` with, when
//! recorded, `<id>/Event/events.raw` or `<id>/Event/events.hdf5`. RPM for `kalman-rpm` comes
//! from `<id>/rpm.csv` (the output of `rotorcast rpm`) when present; a sequence with neither
//! RPM nor events still scores `linear` and `kalman`. Otherwise RPM is estimated from the
//! events with the paper's estimator ([`estimate_rpm`]). Synthetic sequences (`rotorcast synth`)
//! also carry `truth_rpm.csv`, the true RPM that `oracle-rpm` uses.

use crate::error::{Error, Result};
use crate::eval::rpm_csv;
use crate::eval::SequenceInput;
use crate::fred::annotations::{self, ParseOptions};
use crate::fred::splits::{self, Half};
use crate::formats;
use crate::rpm::{self, RpmConfig, RpmEstimate, RpmMethod};
use crate::track::methods::{RotorRpmSeries, RpmSeries};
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
    pub truth_rpm: Option<PathBuf>,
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
    let truth_rpm = Some(dir.join("truth_rpm.csv")).filter(|p| p.is_file());
    Ok(SequenceFiles { dir: dir.to_path_buf(), annotations, events, rpm_csv, truth_rpm })
}

/// Load annotations and any precomputed RPM of a sequence folder.
pub fn load(id: &str, files: &SequenceFiles, rpm_override: Option<&Path>) -> Result<SequenceInput> {
    let annotations = annotations::read(&files.annotations, ParseOptions::default())?;
    let rpm_path = rpm_override.or(files.rpm_csv.as_deref());
    let (rpm, rotor_rpm) = match rpm_path.map(rpm_csv::read_with_rotors).transpose()? {
        Some((r, rot)) => (Some(r), rot),
        None => (None, None),
    };
    let true_rpm = files.truth_rpm.as_deref().map(rpm_csv::read_truth).transpose()?;
    Ok(SequenceInput { id: id.to_string(), annotations, rpm, rotor_rpm, true_rpm })
}

/// Estimate RPM (and, with `per_rotor`, per-rotor RPM) from a sequence's event file with the
/// paper's estimator (DESIGN.md §4), streaming. Jobs without an estimate are absent from the
/// series; rotors without an estimate are left out of that frame's list.
pub fn estimate_rpm(
    events: &Path,
    annotations: &crate::fred::annotations::Annotations,
    per_rotor: bool,
) -> Result<(RpmSeries, RotorRpmSeries)> {
    let cfg = RpmConfig { per_rotor, ..RpmConfig::default() };
    let mut source = formats::open(events, &formats::OpenOptions::default())?;
    let rows = rpm::estimate_sequence(source.as_mut(), annotations, &cfg, RpmMethod::Paper)?;
    Ok(series_from_estimates(&rows))
}

/// RPM series from `rpm` rows.
pub fn series_from_estimates(rows: &[RpmEstimate]) -> (RpmSeries, RotorRpmSeries) {
    let mut rpm = RpmSeries::new();
    let mut rotors = RotorRpmSeries::new();
    for r in rows {
        if let Some(v) = r.rpm {
            rpm.insert((r.track_id, r.k), v);
        }
        let per: Vec<f64> = r.rotors.iter().filter_map(|x| x.rpm).collect();
        if !per.is_empty() {
            rotors.insert((r.track_id, r.k), per);
        }
    }
    (rpm, rotors)
}
