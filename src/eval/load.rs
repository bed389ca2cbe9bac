//! Loading a run's sequences (annotations, RPM rows) and filling in RPM from the events where a
//! sequence has none: what `tune` (and any library user) needs before forecasting. Progress is
//! the caller's: these functions report through callbacks and return what happened.

use super::dataset::{self, SequenceFiles};
use super::SequenceInput;
use crate::error::{Error, Result};
use crate::fred::sequence::Sequence;
use crate::fred::splits::Half;
use rayon::prelude::*;
use std::path::Path;

/// Sequences of a `--fred`/`--split` or `--sequence` choice, loaded.
pub struct Loaded {
    pub split: String,
    pub inputs: Vec<SequenceInput>,
    pub skipped: Vec<(String, String)>,
    /// The sequence folder of each input (its event file, if any, and time shift).
    pub sequences: Vec<Sequence>,
}

/// Which sequences to load and how.
pub struct LoadRequest<'a> {
    pub fred: Option<&'a Path>,
    pub sequence: Option<&'a Path>,
    pub split: &'a str,
    pub half: Half,
    pub annotation_file: &'a str,
    pub rpm_csv: Option<&'a Path>,
    pub skip_missing: bool,
}

/// Load every sequence of the request, in parallel; `progress(done, total)` is called as each
/// sequence is read. A missing sequence is skipped (listed in [`Loaded::skipped`]) with `skip_missing`,
/// otherwise an error naming the split and the way out.
pub fn load_sequences(req: &LoadRequest, progress: &(dyn Fn(u64, u64) + Sync)) -> Result<Loaded> {
    let LoadRequest { fred, sequence, split, half, annotation_file, rpm_csv, skip_missing } = *req;
    let which = dataset::annotation_kind(annotation_file)?;
    let (split_name, jobs): (String, Vec<(String, Result<SequenceFiles>)>) = match (fred, sequence)
    {
        (_, Some(dir)) => {
            let id = dir.file_name().map_or("sequence".into(), |s| s.to_string_lossy().to_string());
            ("sequence".into(), vec![(id, dataset::find_files(dir, which))])
        }
        (Some(root), None) => {
            let ids = dataset::resolve_split(root, split, half, which)?;
            let name = match (split, half) {
                ("canonical" | "challenging", Half::Test) => format!("{split} test"),
                ("canonical" | "challenging", Half::Train) => format!("{split} train"),
                _ => split.to_string(),
            };
            (
                name,
                ids.into_iter()
                    .map(|id| {
                        let f = dataset::find_files(&root.join(&id), which);
                        (id, f)
                    })
                    .collect(),
            )
        }
        (None, None) => return Err(Error::Usage("give --fred DIR or --sequence DIR".into())),
    };
    let mut found = Vec::new();
    let mut skipped = Vec::new();
    for (id, files) in jobs {
        match files {
            Ok(f) => found.push((id, f)),
            Err(e) if skip_missing => skipped.push((id, e.to_string())),
            Err(Error::Read { path, source }) if split_name != "sequence" => {
                // Name the split and the way out: a partial download is common.
                let msg = format!("{source} (sequence {id} of split `{split_name}`; --skip-missing skips absent sequences)");
                return Err(Error::Read { path, source: std::io::Error::new(source.kind(), msg) });
            }
            Err(e) => return Err(e),
        }
    }
    let done = std::sync::atomic::AtomicU64::new(0);
    let total = found.len() as u64;
    let inputs = found
        .par_iter()
        .map(|(id, f)| {
            let s = dataset::load(id, f, rpm_csv);
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, total);
            s
        })
        .collect::<Result<Vec<_>>>()?;
    let sequences = found.into_iter().map(|(_, f)| f.sequence).collect();
    Ok(Loaded { split: split_name, inputs, skipped, sequences })
}

/// The inputs that have an event file but no RPM yet (or no per-rotor RPM when wanted).
pub fn missing_rpm(loaded: &Loaded, per_rotor: bool) -> Vec<usize> {
    (0..loaded.inputs.len())
        .filter(|&i| {
            loaded.sequences[i].events.is_some()
                && (loaded.inputs[i].rpm.is_none()
                    || (per_rotor && loaded.inputs[i].rotor_rpm.is_none()))
        })
        .collect()
}

/// What [`estimate_rpm_of`] did for one sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RpmFill {
    /// RPM estimated and stored; events read and the recording's rate.
    Estimated { events: u64, rate_per_s: Option<f64> },
    /// The event file looks damaged: its RPM is not used (a warning was given).
    Damaged { events: u64, rate_per_s: Option<f64> },
    /// Nothing to estimate from (no event file, or a format this build cannot read: warned).
    Nothing,
}

/// Estimate RPM (and per-rotor RPM with `per_rotor`) of input `i` from its events, streaming
/// the file once; warnings about the data go to `warn`, progress to `progress`. An event
/// format this build cannot read leaves the RPM methods unavailable there rather than failing.
pub fn estimate_rpm_of(
    loaded: &mut Loaded,
    i: usize,
    per_rotor: bool,
    open: &crate::formats::OpenOptions,
    stages: &dyn crate::rpm::BatchStages,
    warn: &dyn Fn(&str),
    progress: &mut dyn FnMut(crate::rpm::Progress),
) -> Result<RpmFill> {
    let s = &mut loaded.inputs[i];
    let seq = &loaded.sequences[i];
    let estimated =
        match dataset::estimate_rpm_with(seq, &s.annotations, per_rotor, open, stages, progress) {
            Ok(e) => e,
            Err(e @ Error::Unsupported { .. }) => {
                warn(&format!("sequence {}: {e}; RPM methods unavailable there", s.id));
                return Ok(RpmFill::Nothing);
            }
            Err(e) => return Err(e),
        };
    let Some((rpm, rotors, read)) = estimated else { return Ok(RpmFill::Nothing) };
    let path = seq.events.clone().unwrap_or_default();
    for w in read.warnings(&s.id, &path) {
        warn(&w);
    }
    if let Some(w) = read.overlap(&path, &s.annotations, open.ts_shift_us.is_some())? {
        warn(&format!("sequence {}: {w}", s.id));
    }
    let (events, rate_per_s) = (read.events, read.rate_per_s);
    if read.damage.is_some_and(|d| d.is_damaged()) {
        // As `eval` does: RPM from a damaged file is not used.
        warn(&dataset::damaged_rpm_warning(&s.id));
        return Ok(RpmFill::Damaged { events, rate_per_s });
    }
    if s.rpm.is_none() {
        s.rpm = Some(rpm);
    }
    if per_rotor {
        s.rotor_rpm = Some(rotors);
    }
    Ok(RpmFill::Estimated { events, rate_per_s })
}
