//! One sequence from its folder to a [`Record`]: find its files, read annotations and any RPM
//! CSV, estimate RPM from the events when a method needs it, score every method. Errors stay
//! with the sequence (the caller lists it as failed and goes on) unless the caller stops.

use crate::error::{Error, Result};
use crate::eval::dataset::{self, SequenceFiles};
use crate::eval::results_dir::{InputFile, InputInfo, Record, RpmRow};
use crate::fred::sequence::AnnotationFile;
use crate::rpm::Progress;
use crate::track::{Method, TrackConfig};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// What every sequence of a run shares.
pub struct Plan<'a> {
    pub methods: &'a [Method],
    pub config: &'a TrackConfig,
    pub which: AnnotationFile,
    pub rpm_override: Option<&'a Path>,
    /// `--boxes NAME`: forecast from `<sequence>/NAME`, score against the annotations.
    pub boxes: Option<&'a str>,
    pub open: crate::formats::OpenOptions,
    /// Where the RPM stages run (CPU or GPU; same rows).
    pub stages: &'a dyn crate::rpm::BatchStages,
}

impl Plan<'_> {
    fn needs_rpm(&self) -> bool {
        self.methods.iter().any(|m| m.needs_rpm())
    }
    fn per_rotor(&self) -> bool {
        self.methods.contains(&Method::KalmanRpmRotor)
    }
}

/// Wall time of a run's stages, summed over its sequences.
#[derive(Clone, Copy, Debug, Default)]
pub struct Stages {
    pub load: f64,
    pub rpm: f64,
    pub score: f64,
}

impl Stages {
    pub fn timings(&self, rpm: bool) -> Vec<(String, f64)> {
        let mut t = vec![("load".to_string(), self.load)];
        if rpm {
            t.push(("rpm".to_string(), self.rpm));
        }
        t.push(("forecast+score".to_string(), self.score));
        t
    }
}

/// What a sequence reports on the way without stopping.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Notice {
    /// About the data (damage, RPM methods left unavailable): shown also with `--quiet`.
    Warning(String),
    /// About what the run does (cached RPM used): hidden by `--quiet`.
    Note(String),
}

pub type Warn<'a> = &'a (dyn Fn(Notice) + Sync);

/// The files a sequence's result depends on, with sizes and modification times.
pub fn input_files(files: &SequenceFiles, rpm_override: Option<&Path>) -> Result<Vec<InputFile>> {
    let s = &files.sequence;
    let mut paths: Vec<PathBuf> = vec![s.annotations.clone()];
    paths.extend(files.boxes.clone());
    paths.extend(s.events.clone());
    let index = s.dir.join("Event/events.raw.tmp_index");
    if s.events.is_some() && index.is_file() {
        paths.push(index);
    }
    paths.extend(rpm_override.map(Path::to_path_buf).or_else(|| files.rpm_csv.clone()));
    paths.extend(files.truth_rpm.clone());
    paths.iter().map(|p| InputFile::of(p)).collect()
}

/// The resume key: everything a sequence's scores depend on.
pub fn key(plan: &Plan, inputs: &[InputFile]) -> Value {
    let mut key = json!({
        "tool_version": env!("CARGO_PKG_VERSION"),
        "methods": plan.methods.iter().map(|m| m.name()).collect::<Vec<_>>(),
        "config": plan.config,
        "annotations": plan.which.file_name(),
        "open": format!("{:?}", plan.open),
        "inputs": inputs,
    });
    // Only when given, so that the keys of earlier results stay valid.
    if let Some(b) = plan.boxes {
        key["boxes"] = json!(b);
    }
    key
}

/// A sequence that failed: the error, the inputs found so far (for the record's provenance)
/// and its resume key.
#[derive(Debug)]
pub struct Failed {
    pub error: Error,
    pub info: InputInfo,
    pub key: Value,
}

/// Score one sequence folder.
pub fn run_sequence(
    id: &str,
    dir: &Path,
    plan: &Plan,
    progress: &mut dyn FnMut(Progress),
    warn: Warn,
    stages: &mut Stages,
) -> std::result::Result<Record, Box<Failed>> {
    let early = |error| Box::new(Failed { error, info: InputInfo::default(), key: Value::Null });
    let files = dataset::find_files(dir, plan.which)
        .and_then(|f| f.with_boxes(plan.boxes))
        .map_err(early)?;
    let inputs = input_files(&files, plan.rpm_override).map_err(early)?;
    let key = key(plan, &inputs);
    let mut info = InputInfo { files: inputs, ..InputInfo::default() };
    match score(id, &files, plan, &mut info, progress, warn, stages) {
        Ok((result, rpm)) => Ok(Record::scored(key, info, &result, rpm)),
        Err(error) => Err(Box::new(Failed { error, info, key })),
    }
}

fn score(
    id: &str,
    files: &SequenceFiles,
    plan: &Plan,
    info: &mut InputInfo,
    progress: &mut dyn FnMut(Progress),
    warn: Warn,
    stages: &mut Stages,
) -> Result<(crate::eval::SequenceResult, Vec<RpmRow>)> {
    let t = std::time::Instant::now();
    let mut input = dataset::load(id, files, plan.rpm_override)?;
    stages.load += t.elapsed().as_secs_f64();
    let cached = plan.rpm_override.map(Path::to_path_buf).or_else(|| files.rpm_csv.clone());
    info.rpm_source = "none".into();
    let mut header_only = false;
    if let (Some(csv), Some(rpm)) = (&cached, &input.rpm) {
        info.rpm_source = csv.display().to_string();
        header_only = rpm.is_empty();
        if plan.needs_rpm() {
            if header_only {
                warn(Notice::Warning(format!("sequence {id}: {} has no RPM rows (header only): RPM methods unavailable there", csv.display())));
            } else {
                warn(Notice::Note(format!("sequence {id}: using cached RPM from {} (delete it to estimate from the events)", csv.display())));
            }
        }
    }
    if header_only {
        // No estimate at any frame would make kalman-rpm silently equal to kalman.
        input.rpm = None;
        input.rotor_rpm = None;
    }
    let mut damaged = false;
    let wants_estimate = !header_only
        && plan.needs_rpm()
        && (input.rpm.is_none() || (plan.per_rotor() && input.rotor_rpm.is_none()));
    if wants_estimate && files.sequence.events.is_some() {
        let t = std::time::Instant::now();
        let estimated = dataset::estimate_rpm_with(
            &files.sequence,
            &input.annotations,
            plan.per_rotor(),
            &plan.open,
            plan.stages,
            progress,
        );
        stages.rpm += t.elapsed().as_secs_f64();
        match estimated {
            Ok(Some((rpm, rotors, read))) => {
                info.events = Some(read.events);
                info.events_per_s = read.rate_per_s;
                info.rpm_source = "events".into();
                let path = files.sequence.events.clone().unwrap_or_default();
                for w in read.warnings(id, &path) {
                    warn(Notice::Warning(w));
                }
                if let Some(w) =
                    read.overlap(&path, &input.annotations, plan.open.ts_shift_us.is_some())?
                {
                    warn(Notice::Warning(format!("sequence {id}: {w}")));
                }
                if let Some(d) = read.damage.as_ref().filter(|d| d.is_damaged()) {
                    // The methods that need no events are scored; RPM from damaged events is
                    // not (a truncated file has none after the cut, random bytes give wrong
                    // periods), and the record says why.
                    info.damage = Some(crate::eval::results_dir::Damage::new(&path, d));
                    damaged = true;
                    warn(Notice::Warning(dataset::damaged_rpm_warning(id)));
                }
                if input.rpm.is_none() && !damaged {
                    input.rpm = Some(rpm);
                }
                if plan.per_rotor() && !damaged {
                    input.rotor_rpm = Some(rotors);
                }
            }
            Ok(None) => {}
            // An event format this build cannot read leaves the RPM methods unavailable there.
            Err(e @ Error::Unsupported { .. }) => {
                warn(Notice::Warning(format!("sequence {id}: {e}; RPM methods unavailable there")))
            }
            Err(e) => return Err(e),
        }
    }
    if plan.needs_rpm() {
        let coverage =
            crate::eval::results_dir::Coverage::of(&input.annotations, input.rpm.as_ref());
        if coverage.with_rpm == 0 && input.rpm.is_some() {
            // RPM that covers no frame would make kalman-rpm silently equal to kalman.
            warn(Notice::Warning(format!(
                "sequence {id}: no annotated frame has an RPM: RPM methods unavailable there"
            )));
            input.rpm = None;
            input.rotor_rpm = None;
        }
        info.rpm_coverage = Some(coverage);
    }
    let t = std::time::Instant::now();
    let mut result = crate::eval::score_sequence(&input, plan.methods, plan.config)?;
    if damaged {
        use crate::track::Unavailable;
        for (_, o) in &mut result.methods {
            if matches!(
                o,
                crate::eval::Outcome::Unavailable(Unavailable::NoRpm | Unavailable::NoRotorRpm)
            ) {
                *o = crate::eval::Outcome::Unavailable(Unavailable::DamagedEvents);
            }
        }
    }
    stages.score += t.elapsed().as_secs_f64();
    let mut rpm: Vec<RpmRow> =
        input.rpm.iter().flatten().map(|(&(track, k), &v)| RpmRow { track, k, rpm: v }).collect();
    rpm.sort_by_key(|r| (r.k, r.track));
    Ok((result, rpm))
}
