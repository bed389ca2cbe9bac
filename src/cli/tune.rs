//! `rotorcast tune`: coordinate search of the forecasting parameters on a training split
//! (never a test split), writing a config that `rotorcast eval --config` reads.

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::eval::load::{self, LoadRequest, Loaded, RpmFill};
use crate::eval::tune::{self, Objective, Settings, TuneEvent, STAGES};
use crate::fred::splits::{self, Half};
use crate::track::TrackConfig;
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct TuneArgs {
    /// FRED root (or a synthetic dataset in FRED layout).
    #[arg(long)]
    pub fred: PathBuf,
    /// train (= canonical train), canonical or challenging (their train halves), all (every
    /// sequence folder: only for synthetic data, needs --synthetic), or a file of ids.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// The root is synthetic training data: FRED's test ids mean nothing there.
    #[arg(long)]
    pub synthetic: bool,
    /// Where to write the tuned config (JSON).
    #[arg(long, default_value = "rotorcast-tuned.json")]
    pub out: PathBuf,
    /// Start from this config instead of the shipped defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Annotation file name inside each sequence folder.
    #[arg(long, default_value = "coordinates.txt")]
    pub annotations: String,
    /// Sequences of the split that are missing are skipped (and listed) instead of an error.
    #[arg(long)]
    pub skip_missing: bool,
    #[command(flatten)]
    pub search: SearchArgs,
    #[command(flatten)]
    pub file: super::EventFileArgs,
}

/// How the coordinate search runs; `tune` and `crossval` take the same options with the same
/// defaults, so `crossval` reports `tune`'s own configuration held out.
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Search")]
pub struct SearchArgs {
    /// Rounds of coordinate search per stage.
    #[arg(long, default_value_t = tune::DEFAULT_ROUNDS)]
    pub rounds: usize,
    /// Stages to run, by method: kalman (noise Q, R), kalman-rpm (RPM normalisation), imm,
    /// adaptive, kalman-rpm-rotor, kalman-damped, imm-ct, imm-rpm; default all. The others keep
    /// the starting config's values.
    #[arg(
        long,
        default_value = "kalman,kalman-rpm,imm,adaptive,kalman-rpm-rotor,kalman-damped,imm-ct,imm-rpm"
    )]
    pub stages: String,
    /// The kalman-rpm stage also tunes the noise (Q, R) for kalman-rpm's own objective.
    #[arg(long)]
    pub rpm_noise: bool,
    /// What each stage minimises: `relative` (each training sequence's four figures divided by
    /// linear's, averaged: every sequence weighs the same), `worst` (the largest of those
    /// per-sequence terms: for a few diverse training sequences) or `windows` (window means
    /// pooled over the training sequences: the sequence with the largest errors dominates).
    #[arg(long, value_enum, default_value_t = Objective::RelativeToLinear, hide_possible_values = true)]
    pub objective: Objective,
}

impl SearchArgs {
    pub fn settings(&self) -> Result<Settings> {
        let stages = crate::track::Method::parse_list(&self.stages)
            .map_err(|e| Error::Usage(format!("--stages: {e}")))?;
        if let Some(m) = stages.iter().find(|m| !STAGES.contains(m)) {
            return Err(Error::Usage(format!("--stages: {} has no parameters to tune", m.name())));
        }
        Ok(Settings {
            stages,
            rounds: self.rounds,
            rpm_noise: self.rpm_noise,
            objective: self.objective,
        })
    }
}

/// The objective's name in logs and JSON.
pub fn objective_name(o: Objective) -> &'static str {
    match o {
        Objective::RelativeToLinear => "relative",
        Objective::Windows => "windows",
        Objective::WorstSequence => "worst",
    }
}

pub fn run(args: TuneArgs, g: &GlobalOpts) -> Result<()> {
    let split = if args.split == "train" { "canonical" } else { args.split.as_str() };
    // Test ids must never be tuned on: a named split uses its train half; a file or `all` on
    // real FRED data is checked against both test halves.
    let guard: Vec<u32> = match split {
        "canonical" | "challenging" => splits::named(split, Half::Test).unwrap_or_default(),
        _ if args.synthetic => Vec::new(),
        "all" => return Err(Error::Usage("--split all tunes on every sequence, test ones included: only for synthetic data (add --synthetic)".into())),
        _ => ["canonical", "challenging"].iter().flat_map(|n| splits::named(n, Half::Test).unwrap_or_default()).collect(),
    };
    let start = super::eval::read_config(args.config.as_deref())?;
    crate::eval::output_path::check_file(&args.out, "--out")?;
    if args.out == std::path::Path::new("-") {
        return Err(Error::Usage("--out -: the tuned config is a file; give a path".into()));
    }
    let settings = args.search.settings()?;
    let t0 = Instant::now();
    let request = LoadRequest {
        fred: Some(&args.fred),
        sequence: None,
        split,
        half: Half::Train,
        annotation_file: &args.annotations,
        rpm_csv: None,
        skip_missing: args.skip_missing,
    };
    let bar = super::eval::progress(0, "loading", g.quiet);
    let mut loaded = load::load_sequences(&request, &|done, total| {
        bar.set_length(total);
        bar.set_position(done);
    })?;
    bar.finish_and_clear();
    // RPM (and per-rotor RPM) from events where a sequence has them and no rpm.csv.
    let rpm_stages = super::backend::open_stages(g)?;
    estimate_missing_rpm(&mut loaded, &args.file.open_options(), &rpm_stages, g.quiet)?;
    if let Some(bad) =
        loaded.inputs.iter().find(|s| s.id.parse::<u32>().is_ok_and(|id| guard.contains(&id)))
    {
        return Err(Error::Usage(format!("sequence {} is in a FRED test split; tune only on training data (or pass --synthetic for a synthetic dataset)", bad.id)));
    }
    if loaded.inputs.is_empty() {
        return Err(Error::Usage(format!("{}: no sequences to tune on", args.fred.display())));
    }
    for (id, why) in &loaded.skipped {
        if !g.quiet {
            eprintln!("rotorcast: skipped sequence {id}: {why}");
        }
    }
    // A closed stdout (`| head`) stops the printing, not the tuning: the config file is the product.
    let closed = std::cell::Cell::new(false);
    let say = |line: String| {
        if !closed.get() && crate::eval::output_path::print(&(line + "\n")).is_err() {
            closed.set(true);
        }
    };
    let what = match settings.objective {
        Objective::RelativeToLinear => "each sequence's ADE/FDE at 0.4 s and 0.8 s divided by linear's, averaged",
        Objective::Windows => "mean of ADE/FDE at 0.4 s and 0.8 s over all windows",
        Objective::WorstSequence => "the largest, over sequences, of the ADE/FDE at 0.4 s and 0.8 s divided by linear's, averaged over the four",
    };
    say(format!(
        "Tuning on {} ({} sequences), objective {} = {what}",
        loaded.split,
        loaded.inputs.len(),
        objective_name(settings.objective)
    ));
    let before: Vec<_> = STAGES
        .iter()
        .map(|&m| (m, tune::objective_of(&loaded.inputs, m, &start, settings.objective)))
        .collect();
    let quiet = g.quiet;
    let result = tune::run(&loaded.inputs, start, &settings, |e| match e {
        TuneEvent::StageStart { method, objective } => {
            say(format!("{:<17} start {objective:.4}", method.name()))
        }
        TuneEvent::StageSkipped { method } => {
            say(format!("{:<17} skipped (no sequence where it can run)", method.name()))
        }
        TuneEvent::Accepted { method, param, value, objective } if !quiet => {
            say(format!("{:<17}   {param} = {value:.6} → {objective:.4}", method.name()))
        }
        TuneEvent::StageDone { method, objective, evaluations } => {
            say(format!("{:<17} done  {objective:.4} ({evaluations} evaluations)", method.name()))
        }
        // A data warning: printed even with --quiet.
        TuneEvent::OnBound(hit) => eprintln!("rotorcast: warning: {hit}"),
        _ => {}
    });
    let tuned = result.config;
    say("\nObjective before → after:".into());
    for (m, b) in before {
        let a = tune::objective_of(&loaded.inputs, m, &tuned, settings.objective);
        if let (Some(b), Some(a)) = (b, a) {
            say(format!("  {:<17} {b:.4} → {a:.4}", m.name()));
        }
    }
    // The config, and beside it where it came from (the config itself refuses unknown fields).
    let text = serde_json::to_string_pretty(&tuned)
        .map_err(|e| Error::Runtime(format!("JSON: {e}")))?
        + "\n";
    let prov_path = provenance_path(&args.out);
    let inputs: Vec<&std::path::Path> = args.config.iter().map(PathBuf::as_path).collect();
    let prov = serde_json::json!({
        "provenance": crate::eval::provenance::simple(&inputs, serde_json::to_value(start).unwrap_or_default()),
        "data_root": args.fred,
        "split": loaded.split,
        "sequences": loaded.inputs.iter().map(|s| s.id.clone()).collect::<Vec<_>>(),
        "stages": settings.stages.iter().map(|m| m.name()).collect::<Vec<_>>(),
        "rounds": settings.rounds,
        "rpm_noise": settings.rpm_noise,
        "objective": objective_name(settings.objective),
        "on_bound": result.on_bound.iter().map(|h| h.to_json()).collect::<Vec<_>>(),
    });
    let mut set = crate::eval::output_path::Staged::default();
    set.add(&args.out, text.as_bytes())?;
    set.add(&prov_path, &serde_json::to_vec_pretty(&prov).unwrap_or_default())?;
    set.commit()?;
    // The written file must read back as a valid config (what `eval --config` will do).
    TrackConfig::read(&args.out)?;
    say(format!(
        "Wrote {} and {} (tuning took {:.2} s)",
        args.out.display(),
        prov_path.display(),
        t0.elapsed().as_secs_f64()
    ));
    Ok(())
}

/// `tuned.json` → `tuned.provenance.json`.
pub fn provenance_path(p: &std::path::Path) -> PathBuf {
    let stem = p.file_stem().map_or("tuned".into(), |s| s.to_string_lossy().to_string());
    p.with_file_name(format!("{stem}.provenance.json"))
}

/// RPM and per-rotor RPM from the events of every sequence that has an event file but no RPM
/// yet, one sequence at a time (each estimation is parallel inside), with a progress bar.
fn estimate_missing_rpm(
    loaded: &mut Loaded,
    open: &crate::formats::OpenOptions,
    stages: &dyn crate::rpm::BatchStages,
    quiet: bool,
) -> Result<()> {
    let todo = load::missing_rpm(loaded, true);
    let bar = super::progress::RunProgress::new(todo.len() as u64, "rpm", quiet);
    for i in todo {
        let seq = &loaded.sequences[i];
        bar.start(
            &loaded.inputs[i].id,
            seq.events.as_deref().and_then(|p| std::fs::metadata(p).ok()).map(|m| m.len()),
        );
        match load::estimate_rpm_of(loaded, i, true, open, stages, &|w| bar.warn(w), &mut |p| {
            bar.rpm(p)
        }) {
            Ok(RpmFill::Estimated { events, rate_per_s }) => {
                bar.finish("RPM estimated", Some((events, rate_per_s)))
            }
            Ok(RpmFill::Damaged { events, rate_per_s }) => {
                bar.finish("RPM not used (damaged event file)", Some((events, rate_per_s)))
            }
            Ok(RpmFill::Nothing) => bar.finish("no RPM", None),
            Err(e) => {
                bar.done();
                return Err(e);
            }
        }
    }
    bar.done();
    Ok(())
}
