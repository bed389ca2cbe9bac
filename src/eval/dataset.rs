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
use crate::formats;
use crate::fred::annotations::ParseOptions;
use crate::fred::sequence::{AnnotationFile, Sequence};
use crate::fred::splits::{self, Half};
use crate::rpm::{self, RpmConfig, RpmEstimate, RpmMethod};
use crate::track::methods::{RotorRpmSeries, RpmSeries};
use std::path::{Path, PathBuf};

/// Ids to evaluate: a named split's half, `all` (every numeric folder under `root`, sorted;
/// one without an annotation file fails when it is scored), or a split file (non-empty, no id
/// twice).
pub fn resolve_split(
    root: &Path,
    split: &str,
    half: Half,
    which: AnnotationFile,
) -> Result<Vec<String>> {
    let annotation_file = which.file_name();
    if let Some(ids) = splits::named(split, half) {
        return Ok(ids.iter().map(u32::to_string).collect());
    }
    if split == "all" {
        let rd = std::fs::read_dir(root).map_err(|e| Error::read(root, e))?;
        let mut ids: Vec<(u64, String)> = Vec::new();
        for entry in rd {
            let entry = entry.map_err(|e| Error::read(root, e))?;
            let name = entry.file_name().to_string_lossy().to_string();
            // A numeric folder without its annotation file is kept: it fails (reported)
            // rather than vanishing from the run.
            if let Ok(n) = name.parse::<u64>() {
                if entry.path().is_dir() {
                    ids.push((n, name));
                }
            }
        }
        ids.sort();
        if ids.is_empty() {
            return Err(Error::Usage(format!(
                "{}: no sequence folders `<id>/{annotation_file}` found",
                root.display()
            )));
        }
        if !ids.iter().any(|(_, id)| root.join(id).join(annotation_file).is_file()) {
            return Err(Error::Usage(format!(
                "{}: no sequence folder has a {annotation_file}",
                root.display()
            )));
        }
        return Ok(ids.into_iter().map(|(_, s)| s).collect());
    }
    let path = Path::new(split);
    if !path.is_file() {
        return Err(Error::Usage(format!(
            "--split {split:?}: not canonical, challenging, all, or an existing file"
        )));
    }
    let ids = splits::read(path)?;
    check_ids(&ids, path)?;
    Ok(ids.iter().map(u32::to_string).collect())
}

/// A split file must list at least one id and none twice (a repeated id would count its
/// windows twice).
fn check_ids(ids: &[u32], path: &Path) -> Result<()> {
    if ids.is_empty() {
        return Err(Error::Usage(format!(
            "--split {}: the file lists no sequence ids",
            path.display()
        )));
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some(dup) = ids.iter().find(|id| !seen.insert(**id)) {
        return Err(Error::Usage(format!(
            "--split {}: sequence id {dup} is listed more than once",
            path.display()
        )));
    }
    Ok(())
}

/// What was found in a sequence folder: FRED's files ([`Sequence`]: event file, annotation file,
/// time shift) plus the evaluation's own optional inputs.
#[derive(Clone, Debug)]
pub struct SequenceFiles {
    pub sequence: Sequence,
    pub rpm_csv: Option<PathBuf>,
    pub truth_rpm: Option<PathBuf>,
    /// Boxes to forecast from instead of the annotations (`eval --boxes NAME`), which then
    /// only score the forecasts.
    pub boxes: Option<PathBuf>,
}

impl SequenceFiles {
    /// Forecast from `<sequence>/NAME` (e.g. `rotorcast detect`'s `detections.txt`): the file
    /// must exist; the sequence's `rpm.csv`, which belongs to the annotated boxes, is not used.
    pub fn with_boxes(mut self, name: Option<&str>) -> Result<Self> {
        if let Some(name) = name {
            let path = self.sequence.dir.join(name);
            if !path.is_file() {
                return Err(Error::read(
                    &path,
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "--boxes: no such file in the sequence folder",
                    ),
                ));
            }
            self.boxes = Some(path);
            self.rpm_csv = None;
        }
        Ok(self)
    }
}

/// The annotation file kind for a file name (`coordinates.txt`, `coordinates_rgb.txt`,
/// `interpolated_coordinates.txt`).
pub fn annotation_kind(name: &str) -> Result<AnnotationFile> {
    [AnnotationFile::Coordinates, AnnotationFile::Rgb, AnnotationFile::Interpolated]
        .into_iter()
        .find(|k| k.file_name() == name)
        .ok_or_else(|| Error::Usage(format!("--annotations {name:?}: expected coordinates.txt, coordinates_rgb.txt or interpolated_coordinates.txt")))
}

pub fn find_files(dir: &Path, which: AnnotationFile) -> Result<SequenceFiles> {
    let sequence = Sequence::open(dir, which)?;
    let rpm_csv = Some(dir.join("rpm.csv")).filter(|p| p.is_file());
    let truth_rpm = Some(dir.join("truth_rpm.csv")).filter(|p| p.is_file());
    Ok(SequenceFiles { sequence, rpm_csv, truth_rpm, boxes: None })
}

/// Load annotations and any precomputed RPM of a sequence folder.
pub fn load(id: &str, files: &SequenceFiles, rpm_override: Option<&Path>) -> Result<SequenceInput> {
    let annotated = files.sequence.read_annotations(ParseOptions::default())?;
    let (annotations, truth) = match &files.boxes {
        Some(p) => (crate::fred::annotations::read(p, ParseOptions::default())?, Some(annotated)),
        None => (annotated, None),
    };
    let rpm_path = rpm_override.or(files.rpm_csv.as_deref());
    let (rpm, rotor_rpm) = match rpm_path.map(rpm_csv::read_with_rotors).transpose()? {
        Some((r, rot)) => (Some(r), rot),
        None => (None, None),
    };
    let true_rpm = files.truth_rpm.as_deref().map(rpm_csv::read_truth).transpose()?;
    Ok(SequenceInput { id: id.to_string(), annotations, truth, rpm, rotor_rpm, true_rpm })
}

/// Estimate RPM (and, with `per_rotor`, per-rotor RPM) from a sequence's event file with the
/// paper's estimator (docs/method.md), streaming, with the sequence's time shift
/// (`events.raw.tmp_index`). `None` when the sequence has no event file. Jobs without an
/// estimate are absent from the series; rotors without an estimate are left out of that
/// frame's list. Also returns what was read: events and their mean rate.
pub fn estimate_rpm(
    sequence: &Sequence,
    annotations: &crate::fred::annotations::Annotations,
    per_rotor: bool,
    open: &formats::OpenOptions,
    stages: &dyn rpm::BatchStages,
) -> Result<Option<(RpmSeries, RotorRpmSeries, EventsRead)>> {
    estimate_rpm_with(sequence, annotations, per_rotor, open, stages, &mut |_| {})
}

/// [`estimate_rpm`] with a progress callback (after each batch of jobs).
pub fn estimate_rpm_with(
    sequence: &Sequence,
    annotations: &crate::fred::annotations::Annotations,
    per_rotor: bool,
    open: &formats::OpenOptions,
    stages: &dyn rpm::BatchStages,
    progress: &mut dyn FnMut(rpm::Progress),
) -> Result<Option<(RpmSeries, RotorRpmSeries, EventsRead)>> {
    let cfg = RpmConfig { per_rotor, ..RpmConfig::default() };
    let Some(mut source) = sequence.open_events(open)? else { return Ok(None) };
    let mut metered = crate::events::Metered::new(source.as_mut());
    use crate::events::EventSource as _;
    let (rows, _) = rpm::estimate_sequence_on(
        stages,
        &mut metered,
        annotations,
        &cfg,
        RpmMethod::Paper,
        progress,
    )?;
    let dropped = metered.stats().out_of_sensor;
    let read = EventsRead {
        events: metered.events,
        rate_per_s: metered.rate_per_s(),
        t_first_us: metered.t_first,
        t_last_us: metered.t_last,
        out_of_sensor: dropped,
        damage: metered.damage(),
    };
    let (rpm, rotors) = series_from_estimates(&rows);
    Ok(Some((rpm, rotors, read)))
}

/// Events read from a sequence's file while estimating its RPM.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventsRead {
    pub events: u64,
    pub rate_per_s: Option<f64>,
    /// Times of the first and last event, µs (after the time shift).
    pub t_first_us: Option<i64>,
    pub t_last_us: Option<i64>,
    /// Events the decoder dropped as outside the sensor geometry.
    pub out_of_sensor: u64,
    /// Signs of damage in the events read (`formats::validate`): a sequence whose report
    /// `is_damaged()` is suspect.
    pub damage: Option<crate::events::DamageReport>,
}

impl EventsRead {
    /// The warnings a run prints about what was read from sequence `id`'s event file at
    /// `path`: damaged data (`formats::validate`) and events outside the sensor (times that miss
    /// the annotations: [`EventsRead::overlap`]). `eval` and `tune` print the same ones.
    pub fn warnings(&self, id: &str, path: &std::path::Path) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(d) = self.damage.as_ref().filter(|d| d.is_damaged()) {
            out.push(format!("sequence {id}: {}", d.warning(path)));
        }
        if self.out_of_sensor > self.events {
            out.push(format!(
                "sequence {id}: {} of {} events lie outside the sensor geometry and were dropped (wrong --geometry?)",
                self.out_of_sensor,
                self.out_of_sensor + self.events
            ));
        }
        out
    }
}

/// What `eval` and `tune` say when they leave a sequence's RPM unused because its event file
/// is damaged (the methods that need no events still run).
pub fn damaged_rpm_warning(id: &str) -> String {
    format!(
        "sequence {id}: RPM from the damaged event file is not used: RPM methods unavailable there"
    )
}

impl EventsRead {
    /// How the events' times meet the annotations ([`crate::fred::align::check_overlap`]): an
    /// error when they do not overlap (unless `offset_given`), a warning when they partly do.
    pub fn overlap(
        &self,
        path: &std::path::Path,
        annotations: &crate::fred::annotations::Annotations,
        offset_given: bool,
    ) -> Result<Option<String>> {
        match (self.t_first_us, self.t_last_us) {
            (Some(a), Some(b)) => {
                crate::fred::align::check_overlap((a, b), annotations, path, offset_given)
            }
            _ => Ok(None),
        }
    }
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
