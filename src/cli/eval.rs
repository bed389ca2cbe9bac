//! `rotorcast eval`: score forecasting methods on FRED sequences (DESIGN.md §6, §8).

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::eval::dataset::{self, SequenceFiles};
use crate::eval::{report, BootstrapOptions, Evaluation, SequenceInput};
use crate::fred::splits::Half;
use crate::track::{Method, TrackConfig};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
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
    /// oracle-rpm, or `all` / `paper`.
    #[arg(long, default_value = "linear,kalman,kalman-rpm")]
    pub methods: String,
    /// Annotation file name inside each sequence folder.
    #[arg(long, default_value = "coordinates.txt")]
    pub annotations: String,
    /// RPM CSV for --sequence (columns time_s,track_id,rpm), instead of `<seq>/rpm.csv` or
    /// estimating from the events.
    #[arg(long, requires = "sequence")]
    pub rpm_csv: Option<PathBuf>,
    /// Filter and normalisation parameters (JSON written by `rotorcast tune`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write the results as JSON (`-` for stdout).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write per-sequence CSV here, and per-window CSV beside it as `<stem>.windows.csv`.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write SVG plots into this folder.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Sequences of the split that are missing are skipped (and listed) instead of an error.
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

/// Sequences of a `--fred`/`--split` or `--sequence` choice, loaded with a progress bar.
pub struct Loaded {
    pub split: String,
    pub inputs: Vec<SequenceInput>,
    pub skipped: Vec<(String, String)>,
    /// The sequence folder of each input (its event file, if any, and time shift).
    pub sequences: Vec<crate::fred::sequence::Sequence>,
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
    pub quiet: bool,
}

pub fn load_sequences(req: &LoadRequest) -> Result<Loaded> {
    let LoadRequest { fred, sequence, split, half, annotation_file, rpm_csv, skip_missing, quiet } = *req;
    let which = dataset::annotation_kind(annotation_file)?;
    let (split_name, jobs): (String, Vec<(String, Result<SequenceFiles>)>) = match (fred, sequence) {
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
            (name, ids.into_iter().map(|id| { let f = dataset::find_files(&root.join(&id), which); (id, f) }).collect())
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
    let bar = progress(found.len() as u64, "loading", quiet);
    let inputs = found
        .par_iter()
        .map(|(id, f)| {
            let s = dataset::load(id, f, rpm_csv);
            bar.inc(1);
            s
        })
        .collect::<Result<Vec<_>>>()?;
    bar.finish_and_clear();
    let sequences = found.into_iter().map(|(_, f)| f.sequence).collect();
    Ok(Loaded { split: split_name, inputs, skipped, sequences })
}

/// Estimate RPM from the events of every sequence that has an event file but no RPM yet
/// (one sequence at a time: each estimation is parallel inside and streams its file).
/// Returns the number of sequences estimated.
pub fn estimate_missing_rpm(
    loaded: &mut Loaded,
    per_rotor: bool,
    open: &crate::formats::OpenOptions,
    stages: &dyn crate::rpm::BatchStages,
    quiet: bool,
) -> Result<usize> {
    let todo: Vec<usize> = (0..loaded.inputs.len())
        .filter(|&i| loaded.sequences[i].events.is_some() && (loaded.inputs[i].rpm.is_none() || (per_rotor && loaded.inputs[i].rotor_rpm.is_none())))
        .collect();
    let bar = progress(todo.len() as u64, "rpm", quiet);
    for &i in &todo {
        let s = &mut loaded.inputs[i];
        let estimated = match dataset::estimate_rpm(&loaded.sequences[i], &s.annotations, per_rotor, open, stages) {
            Ok(e) => e,
            // An event format this build cannot read leaves the RPM methods unavailable there
            // (reported), rather than failing the whole split.
            Err(e @ Error::Unsupported { .. }) => {
                if !quiet {
                    eprintln!("rotorcast: sequence {}: {e}; RPM methods unavailable there", s.id);
                }
                None
            }
            Err(e) => return Err(e),
        };
        bar.inc(1);
        let Some((rpm, rotors, read)) = estimated else { continue };
        if let (Some(r), Some(path), false) = (read.damage.filter(|r| r.is_damaged()), &loaded.sequences[i].events, quiet) {
            bar.suspend(|| eprintln!("{}", r.warning(path)));
        }
        if !quiet {
            // Rates per sequence make subsampled recordings visible (FRED issue #12).
            let rate = read.rate_per_s.map_or("-".into(), |r| format!("{:.2} M", r / 1e6));
            bar.suspend(|| {
                eprintln!("rotorcast: sequence {}: {} events read, {rate} events/s", s.id, read.events)
            });
        }
        if s.rpm.is_none() {
            s.rpm = Some(rpm);
        }
        if per_rotor {
            s.rotor_rpm = Some(rotors);
        }
    }
    bar.finish_and_clear();
    Ok(todo.len())
}

pub fn progress(n: u64, what: &'static str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(n);
    if let Ok(style) = ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} sequences ({elapsed})") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what);
    bar
}

pub fn read_config(path: Option<&Path>) -> Result<TrackConfig> {
    path.map_or_else(|| Ok(TrackConfig::default()), TrackConfig::read)
}

pub fn run(args: EvalArgs, g: &GlobalOpts) -> Result<()> {
    let methods = Method::parse_list(&args.methods).map_err(|e| Error::Usage(format!("--methods: {e}")))?;
    let cfg = read_config(args.config.as_deref())?;
    let mut timings = Vec::new();
    let t0 = Instant::now();
    let loaded = load_sequences(&LoadRequest {
        fred: args.fred.as_deref(),
        sequence: args.sequence.as_deref(),
        split: &args.split,
        half: args.half.into(),
        annotation_file: &args.annotations,
        rpm_csv: args.rpm_csv.as_deref(),
        skip_missing: args.skip_missing,
        quiet: g.quiet,
    })?;
    timings.push(("load".to_string(), t0.elapsed().as_secs_f64()));
    let mut loaded = loaded;
    if !g.quiet {
        for (id, why) in &loaded.skipped {
            eprintln!("rotorcast: skipped sequence {id}: {why}");
        }
    }
    let per_rotor = methods.contains(&Method::KalmanRpmRotor);
    if methods.contains(&Method::KalmanRpm) || per_rotor {
        let t = Instant::now();
        let needs_events = (0..loaded.inputs.len()).any(|i| loaded.sequences[i].events.is_some());
        let stages = if needs_events { super::backend::open_stages(g)? } else { super::backend::Stages::Cpu(crate::rpm::CpuStages) };
        let n = estimate_missing_rpm(&mut loaded, per_rotor, &args.file.open_options(), &stages, g.quiet)?;
        if n > 0 && !g.quiet {
            eprintln!("rotorcast: estimated RPM from events for {n} sequence(s) ({}, paper estimator)", stages.describe());
        }
        timings.push(("rpm".to_string(), t.elapsed().as_secs_f64()));
    }
    let t1 = Instant::now();
    let boot = BootstrapOptions { resamples: args.bootstrap, seed: args.seed };
    let bar = progress(loaded.inputs.len() as u64, "scoring", g.quiet);
    let results = loaded
        .inputs
        .par_iter()
        .map(|s| {
            let r = crate::eval::score_sequence(s, &methods, &cfg);
            bar.inc(1);
            r
        })
        .collect::<Result<Vec<_>>>()?;
    bar.finish_and_clear();
    timings.push(("forecast+score".to_string(), t1.elapsed().as_secs_f64()));
    let t2 = Instant::now();
    let summary = crate::eval::summarise(&results, &methods, boot);
    timings.push(("summary+bootstrap".to_string(), t2.elapsed().as_secs_f64()));
    let mut ev = Evaluation { split: loaded.split, sequences: results, methods: summary, timings, config: cfg };
    let t3 = Instant::now();
    let replaced: usize = ev.sequences.iter().map(|s| s.replaced).sum();
    // With `--json -` stdout carries the JSON alone; the table goes to stderr.
    let json_to_stdout = args.json.as_deref() == Some(Path::new("-"));
    let text = format!("{}Annotation lines replaced by a later line for the same frame: {replaced}\n", report::table(&ev));
    if json_to_stdout {
        eprint!("{text}");
    } else {
        print!("{text}");
    }
    if let Some(p) = &args.csv {
        report::write_sequence_csv(&ev, p)?;
        report::write_window_csv(&ev, &windows_csv_path(p))?;
    }
    if let Some(dir) = &args.plots {
        report::write_plots(&ev, dir)?;
    }
    ev.timings.push(("write".to_string(), t3.elapsed().as_secs_f64()));
    if let Some(p) = &args.json {
        report::write_json(&ev, p)?;
    }
    let times: Vec<String> = ev.timings.iter().map(|(k, v)| format!("{k} {v:.3} s")).collect();
    if json_to_stdout {
        eprintln!("Time per stage: {}", times.join(", "));
    } else {
        println!("Time per stage: {}", times.join(", "));
    }
    Ok(())
}

/// `out.csv` → `out.windows.csv`.
pub fn windows_csv_path(p: &Path) -> PathBuf {
    let stem = p.file_stem().map_or("eval".into(), |s| s.to_string_lossy().to_string());
    p.with_file_name(format!("{stem}.windows.csv"))
}
