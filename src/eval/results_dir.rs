//! The results folder of `eval --out DIR`: `run.json` (what the run covers: split, methods,
//! configuration, bootstrap, shard) and one file per finished sequence,
//! `sequences/<id>.json`, with its scores per window, its RPM rows, its input files and the key
//! that `--resume` compares, or the reason it failed. Each is written atomically as the
//! sequence finishes, so a killed run loses only the sequences in flight. `merge` rebuilds the
//! evaluation from these files; numbers round-trip exactly (serde_json `float_roundtrip`).

use crate::error::{Error, Result};
use crate::eval::output_path;
use crate::eval::score::{HorizonScores, Outcome, SequenceResult, WindowScore};
use crate::track::{Method, Unavailable};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Version of the files' layout; a folder written by another layout is recomputed, not misread.
pub const FORMAT: u32 = 1;

/// `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub tool_version: String,
    /// The split's name as the table prints it.
    pub split: String,
    /// Every id of the split, in order (the order results are summed in).
    pub ids: Vec<String>,
    /// The ids this run (shard) covers.
    pub shard_ids: Vec<String>,
    pub shard: Option<(usize, usize)>,
    pub methods: Vec<String>,
    pub config: crate::track::TrackConfig,
    pub bootstrap_resamples: usize,
    pub bootstrap_seed: u64,
    pub data_root: Option<PathBuf>,
}

/// An input file as the resume key and the provenance record it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputFile {
    pub path: PathBuf,
    pub bytes: u64,
    /// Modification time, ns since the epoch (`None` where the file system has none).
    pub modified_ns: Option<u128>,
}

impl InputFile {
    pub fn of(path: &Path) -> Result<InputFile> {
        let m = std::fs::metadata(path).map_err(|e| Error::read(path, e))?;
        let modified_ns = m
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map(|d| d.as_nanos());
        Ok(InputFile { path: path.to_path_buf(), bytes: m.len(), modified_ns })
    }
}

/// Why a sequence failed: the error's text, and the file and position it points at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub id: String,
    pub error: String,
    pub file: Option<PathBuf>,
    /// `byte N` or `line N`, empty when the error has no position.
    pub at: String,
}

impl Failure {
    pub fn new(id: &str, e: &Error) -> Failure {
        let (file, at) = e.location().map_or((None, String::new()), |(f, a)| (Some(f), a));
        Failure { id: id.to_string(), error: e.to_string(), file, at }
    }
}

/// One window's errors, as `[track, k, ade, fde]` (compact: FRED has ~10⁵ windows).
type WindowRow = (u32, i64, f64, f64);

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct HorizonRecord {
    windows: Vec<WindowRow>,
    step_error_sum: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct MethodRecord {
    method: String,
    /// The reason, when the method could not run on the sequence.
    unavailable: Option<String>,
    horizons: Vec<HorizonRecord>,
}

/// RPM used for the sequence at one (track, frame): the estimate, or the value read from
/// `rpm.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RpmRow {
    pub track: u32,
    pub k: i64,
    pub rpm: f64,
}

/// What a sequence's input was: files and, when its events were read, how many.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InputInfo {
    pub files: Vec<InputFile>,
    pub events: Option<u64>,
    pub events_per_s: Option<f64>,
    /// Where the RPM came from: `events`, a CSV path, or `none`.
    pub rpm_source: String,
    /// Signs of damage in the events read (`formats::validate`): RPM from them is not scored.
    #[serde(default)]
    pub damage: Option<Damage>,
    /// Annotated frames with an RPM, when the run needed RPM.
    #[serde(default)]
    pub rpm_coverage: Option<Coverage>,
}

/// RPM coverage: annotated frames with an RPM value, per sequence and per track.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Coverage {
    pub frames: usize,
    pub with_rpm: usize,
    /// Track id → (frames with an RPM, annotated frames).
    pub tracks: std::collections::BTreeMap<u32, (usize, usize)>,
}

impl Coverage {
    pub fn of(
        annotations: &crate::fred::annotations::Annotations,
        rpm: Option<&crate::track::methods::RpmSeries>,
    ) -> Coverage {
        let mut c = Coverage::default();
        for t in &annotations.tracks {
            let with =
                rpm.map_or(0, |r| t.frames.iter().filter(|f| r.contains_key(&(t.id, f.k))).count());
            c.tracks.insert(t.id, (with, t.frames.len()));
            c.frames += t.frames.len();
            c.with_rpm += with;
        }
        c
    }

    /// `with_rpm/frames (p %)`.
    pub fn describe(&self) -> String {
        let pct =
            if self.frames > 0 { 100.0 * self.with_rpm as f64 / self.frames as f64 } else { 0.0 };
        format!("{}/{} frames ({pct:.1} %)", self.with_rpm, self.frames)
    }
}

/// A damaged event file, as the reports record it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Damage {
    pub file: PathBuf,
    /// `byte N`: the first damaged block, or where a truncated file is cut.
    pub at: String,
    /// The file ends inside a word, record or chunk.
    pub truncated: bool,
    pub description: String,
    /// Every count of `events::DamageReport`.
    pub report: Value,
}

impl Damage {
    pub fn new(file: &Path, r: &crate::events::DamageReport) -> Damage {
        Damage {
            file: file.to_path_buf(),
            at: r.first_offset().map_or(String::new(), |o| format!("byte {o}")),
            truncated: r.truncated.is_some(),
            description: r.describe(),
            report: serde_json::to_value(r).unwrap_or(Value::Null),
        }
    }
}

/// `sequences/<id>.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub format: u32,
    pub id: String,
    /// What the result depends on; `--resume` reuses the record only when it is equal.
    pub key: Value,
    pub input: InputInfo,
    pub failure: Option<Failure>,
    tracks: usize,
    frames: usize,
    replaced: usize,
    methods: Vec<MethodRecord>,
    pub rpm: Vec<RpmRow>,
}

impl Record {
    pub fn scored(key: Value, input: InputInfo, r: &SequenceResult, rpm: Vec<RpmRow>) -> Record {
        let methods = r
            .methods
            .iter()
            .map(|(m, o)| match o {
                Outcome::Scored(hs) => MethodRecord {
                    method: m.name().into(),
                    unavailable: None,
                    horizons: hs
                        .iter()
                        .map(|h| HorizonRecord {
                            windows: h
                                .windows
                                .iter()
                                .map(|w| (w.track, w.k, w.ade, w.fde))
                                .collect(),
                            step_error_sum: h.step_error_sum.clone(),
                        })
                        .collect(),
                },
                Outcome::Unavailable(u) => MethodRecord {
                    method: m.name().into(),
                    unavailable: Some(u.to_string()),
                    horizons: Vec::new(),
                },
            })
            .collect();
        Record {
            format: FORMAT,
            id: r.id.clone(),
            key,
            input,
            failure: None,
            tracks: r.tracks,
            frames: r.frames,
            replaced: r.replaced,
            methods,
            rpm,
        }
    }

    pub fn failed(key: Value, input: InputInfo, f: Failure) -> Record {
        Record {
            format: FORMAT,
            id: f.id.clone(),
            key,
            input,
            failure: Some(f),
            tracks: 0,
            frames: 0,
            replaced: 0,
            methods: Vec::new(),
            rpm: Vec::new(),
        }
    }

    /// The scored result back (`None` for a failure). `path` names the file in errors.
    pub fn result(&self, path: &Path) -> Result<Option<SequenceResult>> {
        if self.failure.is_some() {
            return Ok(None);
        }
        let bad = |msg: String| Error::parse(path, 1, msg);
        let mut methods = Vec::with_capacity(self.methods.len());
        for m in &self.methods {
            let method = Method::parse(&m.method)
                .ok_or_else(|| bad(format!("unknown method {:?}", m.method)))?;
            let outcome = match &m.unavailable {
                Some(why) => Outcome::Unavailable(
                    unavailable_from(why).ok_or_else(|| bad(format!("unknown reason {why:?}")))?,
                ),
                None => Outcome::Scored(
                    m.horizons
                        .iter()
                        .map(|h| HorizonScores {
                            windows: h
                                .windows
                                .iter()
                                .map(|&(track, k, ade, fde)| WindowScore { track, k, ade, fde })
                                .collect(),
                            step_error_sum: h.step_error_sum.clone(),
                        })
                        .collect(),
                ),
            };
            methods.push((method, outcome));
        }
        Ok(Some(SequenceResult {
            id: self.id.clone(),
            tracks: self.tracks,
            frames: self.frames,
            replaced: self.replaced,
            methods,
        }))
    }
}

/// The reason text back to its variant (the record stores what the reports print).
fn unavailable_from(text: &str) -> Option<Unavailable> {
    [
        Unavailable::NoRpm,
        Unavailable::NoRotorRpm,
        Unavailable::NoTrueRpm,
        Unavailable::DamagedEvents,
    ]
    .into_iter()
    .find(|u| u.to_string() == text)
}

/// A results folder.
pub struct Store {
    pub dir: PathBuf,
}

impl Store {
    /// Open (creating) the folder and its `sequences/`; fails at once when it cannot be written.
    pub fn create(dir: &Path) -> Result<Store> {
        output_path::check_dir(dir, "--out")?;
        output_path::check_dir(&dir.join("sequences"), "--out")?;
        Ok(Store { dir: dir.to_path_buf() })
    }

    /// An existing folder, for `merge` and `plot`.
    pub fn open(dir: &Path) -> Result<Store> {
        let m = dir.join("run.json");
        if !m.is_file() {
            return Err(Error::read(
                &m,
                std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "not a results folder of `rotorcast eval --out`",
                ),
            ));
        }
        Ok(Store { dir: dir.to_path_buf() })
    }

    pub fn record_path(&self, id: &str) -> PathBuf {
        self.dir.join("sequences").join(format!("{id}.json"))
    }

    pub fn write_manifest(&self, m: &Manifest) -> Result<()> {
        write_json(&self.dir.join("run.json"), m)
    }

    pub fn manifest(&self) -> Result<Manifest> {
        read_json(&self.dir.join("run.json"))
    }

    pub fn write_record(&self, r: &Record) -> Result<()> {
        write_json(&self.record_path(&r.id), r)
    }

    /// The record of `id`: `Ok(None)` when there is none; unreadable records are errors.
    pub fn record(&self, id: &str) -> Result<Option<Record>> {
        let p = self.record_path(id);
        if !p.is_file() {
            return Ok(None);
        }
        read_json(&p).map(Some)
    }

    /// A record that `--resume` may reuse: present, readable, same layout and same key. A
    /// damaged record (a run killed by a full disk) is recomputed rather than trusted.
    pub fn reusable(&self, id: &str, key: &Value) -> Option<Record> {
        let r: Record = self.record(id).ok().flatten()?;
        (r.format == FORMAT
            && &r.key == key
            && r.failure.is_none()
            && r.result(&self.record_path(id)).is_ok())
        .then_some(r)
    }
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    let text = serde_json::to_vec(v).map_err(|e| Error::Runtime(format!("JSON: {e}")))?;
    output_path::write_file(path, &text)
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| Error::parse(path, e.line(), e.to_string()))
}
