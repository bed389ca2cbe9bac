//! `rotorcast eval`: score forecasting methods on FRED sequences (docs/method.md). Keeps going
//! past a failing sequence (listed, exit 3), writes each finished sequence into `--out DIR` as
//! it finishes, resumes (`--resume`) and runs a share of the split (`--shard I/N`).

use super::progress::RunProgress;
use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::eval::assemble::{self, Finished, Outputs};
use crate::eval::dataset;
use crate::eval::plots::SequencePlots;
use crate::eval::results_dir::{self, Failure, Manifest, Record, Store};
use crate::eval::sequence_run::{self, Plan};
use crate::eval::shard;
use crate::eval::BootstrapOptions;
use crate::fred::splits::Half;
use crate::track::{Method, TrackConfig};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// FRED root: one folder per sequence id.
    #[arg(long, conflicts_with = "sequence", required_unless_present = "sequence")]
    pub fred: Option<PathBuf>,
    /// canonical | challenging (their test half unless --half train), all (every sequence
    /// folder under --fred), or a file of ids (`N/` per line).
    #[arg(long, default_value = "canonical")]
    pub split: String,
    /// Which half of a named split.
    #[arg(long, value_enum, default_value_t = HalfArg::Test)]
    pub half: HalfArg,
    /// One sequence folder (`coordinates.txt`, optional `Event/`, optional `rpm.csv`).
    #[arg(long)]
    pub sequence: Option<PathBuf>,
    /// Methods, comma-separated: linear, kalman, kalman-rpm, imm, adaptive, kalman-rpm-rotor,
    /// oracle-rpm, kalman-damped, imm-ct, imm-rpm, or `all` / `paper`.
    #[arg(long, default_value = "linear,kalman,kalman-rpm")]
    pub methods: String,
    /// Annotation file name inside each sequence folder.
    #[arg(long, default_value = "coordinates.txt")]
    pub annotations: String,
    /// RPM CSV for --sequence (columns time_s,track_id,rpm), instead of `<seq>/rpm.csv` or
    /// estimating from the events.
    #[arg(long, requires = "sequence")]
    pub rpm_csv: Option<PathBuf>,
    /// Forecast from the tracks of `<sequence>/NAME` (e.g. `detections.txt` from `rotorcast
    /// detect`) instead of the annotations, and score each forecast against the annotated
    /// drone its box overlaps at the forecast's frame (IoU ≥ 0.5). RPM comes from the events on
    /// these boxes (a sequence's rpm.csv belongs to the annotated boxes and is not read).
    #[arg(long, value_name = "NAME")]
    pub boxes: Option<String>,
    /// Filter and normalisation parameters (JSON written by `rotorcast tune`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub outputs: Outputs,
    /// Results folder: each sequence's scores, RPM rows and inputs are written here as it
    /// finishes (`sequences/<id>.json`, atomically), with `run.json` describing the run.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Reuse the results in --out of sequences whose inputs and configuration are unchanged;
    /// compute the others (and those that failed).
    #[arg(long, requires = "out")]
    pub resume: bool,
    /// Process only share I of N of the split (balanced by input size); needs --out. Combine
    /// the N folders with `rotorcast merge`.
    #[arg(long, value_name = "I/N", requires = "out")]
    pub shard: Option<String>,
    /// Stop at the first sequence that fails (exit 2) instead of listing it and going on.
    #[arg(long)]
    pub fail_fast: bool,
    /// Sequence folders of the split that do not exist are skipped (and listed) instead of an
    /// error before the run.
    #[arg(long)]
    pub skip_missing: bool,
    /// Bootstrap resamples.
    #[arg(long, default_value_t = crate::eval::bootstrap::DEFAULT_RESAMPLES)]
    pub bootstrap: usize,
    /// Bootstrap seed.
    #[arg(long, default_value_t = crate::eval::bootstrap::DEFAULT_SEED)]
    pub seed: u64,
    #[command(flatten)]
    pub file: super::EventFileArgs,
    /// Not an option: the caller wrote every `rpm.csv` itself just before (`demo`), so the
    /// notes that a cached RPM is used would only repeat it.
    #[arg(skip)]
    pub own_rpm_cache: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum HalfArg {
    Train,
    Test,
}

impl From<HalfArg> for Half {
    fn from(h: HalfArg) -> Half {
        match h {
            HalfArg::Train => Half::Train,
            HalfArg::Test => Half::Test,
        }
    }
}

pub fn progress(n: u64, what: &'static str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(n);
    if let Ok(style) =
        ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} sequences ({elapsed})")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what);
    bar
}

pub fn read_config(path: Option<&Path>) -> Result<TrackConfig> {
    path.map_or_else(|| Ok(TrackConfig::default()), TrackConfig::read)
}

pub use crate::eval::assemble::windows_csv_path;
/// The sequences of a run: `(id, folder)` in split order, and those skipped as absent.
struct Selection {
    split: String,
    seqs: Vec<(String, PathBuf)>,
    skipped: Vec<(String, String)>,
}

/// Resolve `--fred/--split` or `--sequence`. A sequence folder that does not exist is an error
/// at once (a wrong root or a partial download), or skipped with `--skip-missing`; what is
/// wrong inside an existing folder fails that sequence only, later.
fn select(args: &EvalArgs, which: crate::fred::sequence::AnnotationFile) -> Result<Selection> {
    let half: Half = args.half.into();
    let (split, candidates) = match (&args.fred, &args.sequence) {
        (_, Some(dir)) => {
            let id = dir.file_name().map_or("sequence".into(), |s| s.to_string_lossy().to_string());
            if !dir.is_dir() {
                return Err(Error::read(
                    dir,
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "FRED sequence: no such folder",
                    ),
                ));
            }
            return Ok(Selection {
                split: "sequence".into(),
                seqs: vec![(id, dir.clone())],
                skipped: Vec::new(),
            });
        }
        (Some(root), None) => {
            let ids = dataset::resolve_split(root, &args.split, half, which)?;
            let name = match (args.split.as_str(), half) {
                ("canonical" | "challenging", Half::Test) => format!("{} test", args.split),
                ("canonical" | "challenging", Half::Train) => format!("{} train", args.split),
                _ => args.split.clone(),
            };
            (name, ids.into_iter().map(|id| (root.join(&id), id)).collect::<Vec<_>>())
        }
        (None, None) => return Err(Error::Usage("give --fred DIR or --sequence DIR".into())),
    };
    let mut seqs = Vec::new();
    let mut skipped = Vec::new();
    for (dir, id) in candidates {
        if dir.is_dir() {
            seqs.push((id, dir));
        } else if args.skip_missing {
            skipped.push((id, format!("{}: no such folder", dir.display())));
        } else {
            let msg = format!("no such folder (sequence {id} of split `{split}`; --skip-missing skips absent sequences)");
            return Err(Error::read(&dir, std::io::Error::new(std::io::ErrorKind::NotFound, msg)));
        }
    }
    Ok(Selection { split, seqs, skipped })
}

/// Bytes of a sequence's inputs, for balancing shards (0 for what is absent).
fn input_bytes(dir: &Path, annotation_file: &str) -> u64 {
    ["Event/events.hdf5", "Event/events.raw", annotation_file]
        .iter()
        .filter_map(|f| std::fs::metadata(dir.join(f)).ok())
        .map(|m| m.len())
        .sum()
}

fn event_bytes(dir: &Path) -> Option<u64> {
    ["Event/events.hdf5", "Event/events.raw"]
        .iter()
        .find_map(|f| std::fs::metadata(dir.join(f)).ok())
        .map(|m| m.len())
}

pub fn run(args: EvalArgs, g: &GlobalOpts) -> Result<()> {
    let methods =
        Method::parse_list(&args.methods).map_err(|e| Error::Usage(format!("--methods: {e}")))?;
    let cfg = read_config(args.config.as_deref())?;
    let outputs = args.outputs.clone();
    outputs.check()?;
    if args.resume && args.out.is_none() {
        return Err(Error::Usage(
            "--resume needs --out DIR (the results folder of the run to resume)".into(),
        ));
    }
    let shard = args.shard.as_deref().map(shard::parse).transpose()?;
    if shard.is_some() && args.out.is_none() {
        return Err(Error::Usage(
            "--shard needs --out DIR (`rotorcast merge` combines the shard folders)".into(),
        ));
    }
    let store = args.out.as_deref().map(Store::create).transpose()?;
    let which = dataset::annotation_kind(&args.annotations)?;
    let t0 = Instant::now();
    let sel = select(&args, which)?;
    for (id, why) in &sel.skipped {
        if !g.quiet {
            eprintln!("rotorcast: skipped sequence {id}: {why}");
        }
    }
    let sizes: Vec<u64> = sel.seqs.iter().map(|(_, d)| input_bytes(d, &args.annotations)).collect();
    let mine: Vec<usize> = match shard {
        Some((i, n)) => shard::assign(&sizes, i, n),
        None => (0..sel.seqs.len()).collect(),
    };
    if let Some(st) = &store {
        st.write_manifest(&Manifest {
            format: results_dir::FORMAT,
            tool_version: env!("CARGO_PKG_VERSION").into(),
            split: sel.split.clone(),
            ids: sel.seqs.iter().map(|(id, _)| id.clone()).collect(),
            shard_ids: mine.iter().map(|&i| sel.seqs[i].0.clone()).collect(),
            shard,
            methods: methods.iter().map(|m| m.name().to_string()).collect(),
            config: cfg,
            bootstrap_resamples: args.bootstrap,
            bootstrap_seed: args.seed,
            data_root: args.fred.clone(),
        })?;
    }
    // The RPM stages open once (announcing CPU or GPU), and only when a method needs RPM.
    let rpm_stages = if methods.iter().any(|m| m.needs_rpm()) {
        super::backend::open_stages(g)?
    } else {
        super::backend::Stages::Cpu(crate::rpm::CpuStages)
    };
    let plan = Plan {
        methods: &methods,
        config: &cfg,
        which,
        rpm_override: args.rpm_csv.as_deref(),
        boxes: args.boxes.as_deref(),
        open: args.file.open_options(),
        stages: &rpm_stages,
    };
    let bar = RunProgress::new(mine.len() as u64, "eval", g.quiet);
    let warn = |n: sequence_run::Notice| match n {
        sequence_run::Notice::Warning(w) => bar.warn(&w),
        sequence_run::Notice::Note(w) if !args.own_rpm_cache => {
            bar.println(&format!("rotorcast: {w}"))
        }
        sequence_run::Notice::Note(_) => {}
    };
    let mut records = Vec::with_capacity(mine.len());
    let mut first_error = None;
    let mut stages = sequence_run::Stages::default();
    for &i in &mine {
        let (id, dir) = &sel.seqs[i];
        bar.start(id, event_bytes(dir));
        if let (true, Some(st)) = (args.resume, &store) {
            let key = dataset::find_files(dir, which)
                .and_then(|f| f.with_boxes(plan.boxes))
                .and_then(|f| sequence_run::input_files(&f, plan.rpm_override))
                .map(|inputs| sequence_run::key(&plan, &inputs));
            if let Some(r) = key.ok().and_then(|k| st.reusable(id, &k)) {
                bar.finish("reused (--resume: same inputs and configuration)", None);
                records.push(r);
                continue;
            }
        }
        let record = match sequence_run::run_sequence(
            id,
            dir,
            &plan,
            &mut |p| bar.rpm(p),
            &warn,
            &mut stages,
        ) {
            Ok(r) => {
                bar.finish("scored", r.input.events.map(|n| (n, r.input.events_per_s)));
                r
            }
            Err(failed) => {
                let sequence_run::Failed { error: e, info, key } = *failed;
                // A cancelled run stops here: the sequences after it would only fail the same way.
                if args.fail_fast || matches!(e, Error::Cancelled) {
                    bar.done();
                    return Err(e);
                }
                bar.finish(&format!("FAILED: {e}"), info.events.map(|n| (n, info.events_per_s)));
                let rec = Record::failed(key, info, Failure::new(id, &e));
                first_error.get_or_insert(e);
                rec
            }
        };
        if let Some(st) = &store {
            st.write_record(&record)?;
        }
        records.push(record);
    }
    bar.done();
    let n_failed = records.iter().filter(|r| r.failure.is_some()).count();
    if sel.seqs.len() == 1 && n_failed == 1 {
        // One sequence: its own error, exactly as it was raised.
        if let Some(e) = first_error {
            return Err(e);
        }
    }
    let needs_rpm = methods.iter().any(|m| m.needs_rpm());
    let mut timings = stages.timings(needs_rpm);
    timings.push(("sequences".to_string(), t0.elapsed().as_secs_f64()));
    let finished = Finished {
        split: sel.split,
        records,
        methods: &methods,
        config: cfg,
        boot: BootstrapOptions { resamples: args.bootstrap, seed: args.seed },
        data_root: args.fred.as_deref(),
        timings,
    };
    let total = finished.records.len();
    let records = finished.records.clone();
    let mut ev = assemble::evaluation(finished)?;
    let sp = SequencePlots {
        records: &records,
        methods: &methods,
        config: &cfg,
        open: args.file.open_options(),
        windows: &[],
    };
    assemble::emit(&mut ev, &outputs, Some(&sp))?;
    // A shard whose sequences all failed is a finished share of the run (its records and
    // outputs list the failures; `merge` combines it): exit 3 like any partial failure. A
    // whole run that scored nothing is exit 2.
    if ev.sequences.is_empty() && shard.is_none() {
        return Err(assemble::nothing_scored(&ev));
    }
    if n_failed > 0 {
        return Err(Error::SomeFailed { failed: n_failed, total });
    }
    Ok(())
}
