//! `rotorcast tune`: coordinate search of the forecasting parameters on a training split
//! (never a test split), writing a config that `rotorcast eval --config` reads.

use super::eval::{load_sequences, LoadRequest};
use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::eval::tune::{objective, tune_stages, TuneEvent, STAGES};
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
    /// Rounds of coordinate search per stage.
    #[arg(long, default_value_t = 6)]
    pub rounds: usize,
    /// Sequences of the split that are missing are skipped (and listed) instead of an error.
    #[arg(long)]
    pub skip_missing: bool,
    /// Stages to run, by method: kalman (noise Q, R), kalman-rpm (RPM normalisation), imm,
    /// adaptive, kalman-rpm-rotor, kalman-damped, imm-ct, imm-rpm; default all. The others keep
    /// the starting config's values.
    #[arg(long, default_value = "kalman,kalman-rpm,imm,adaptive,kalman-rpm-rotor,kalman-damped,imm-ct,imm-rpm")]
    pub stages: String,
    /// The kalman-rpm stage also tunes the noise (Q, R) for kalman-rpm's own objective.
    #[arg(long)]
    pub rpm_noise: bool,
    #[command(flatten)]
    pub file: super::EventFileArgs,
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
    crate::eval::output::check_file(&args.out, "--out")?;
    if args.out == std::path::Path::new("-") {
        return Err(Error::Usage("--out -: the tuned config is a file; give a path".into()));
    }
    let stages = crate::track::Method::parse_list(&args.stages).map_err(|e| Error::Usage(format!("--stages: {e}")))?;
    if let Some(m) = stages.iter().find(|m| !STAGES.contains(m)) {
        return Err(Error::Usage(format!("--stages: {} has no parameters to tune", m.name())));
    }
    let t0 = Instant::now();
    let mut loaded = load_sequences(&LoadRequest {
        fred: Some(&args.fred),
        sequence: None,
        split,
        half: Half::Train,
        annotation_file: &args.annotations,
        rpm_csv: None,
        skip_missing: args.skip_missing,
        quiet: g.quiet,
    })?;
    // RPM (and per-rotor RPM) from events where a sequence has them and no rpm.csv.
    let rpm_stages = super::backend::open_stages(g)?;
    super::eval::estimate_missing_rpm(&mut loaded, true, &args.file.open_options(), &rpm_stages, g.quiet)?;
    if let Some(bad) = loaded.inputs.iter().find(|s| s.id.parse::<u32>().is_ok_and(|id| guard.contains(&id))) {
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
        if !closed.get() && crate::eval::output::print(&(line + "\n")).is_err() {
            closed.set(true);
        }
    };
    say(format!("Tuning on {} ({} sequences), objective = mean of ADE/FDE at 0.4 s and 0.8 s", loaded.split, loaded.inputs.len()));
    let before: Vec<_> = STAGES.iter().map(|&m| (m, objective(&loaded.inputs, m, &start))).collect();
    let quiet = g.quiet;
    let tuned = tune_stages(&loaded.inputs, start, &stages, args.rounds, args.rpm_noise, |e| match e {
        TuneEvent::StageStart { method, objective } => say(format!("{:<17} start {objective:.4}", method.name())),
        TuneEvent::StageSkipped { method } => say(format!("{:<17} skipped (no sequence where it can run)", method.name())),
        TuneEvent::Accepted { method, param, value, objective } if !quiet => {
            say(format!("{:<17}   {param} = {value:.6} → {objective:.4}", method.name()))
        }
        TuneEvent::StageDone { method, objective, evaluations } => {
            say(format!("{:<17} done  {objective:.4} ({evaluations} evaluations)", method.name()))
        }
        _ => {}
    });
    say("\nObjective before → after:".into());
    for (m, b) in before {
        let a = objective(&loaded.inputs, m, &tuned);
        if let (Some(b), Some(a)) = (b, a) {
            say(format!("  {:<17} {b:.4} → {a:.4}", m.name()));
        }
    }
    // The config, and beside it where it came from (the config itself refuses unknown fields).
    let text = serde_json::to_string_pretty(&tuned).map_err(|e| Error::Runtime(format!("JSON: {e}")))? + "\n";
    let prov_path = provenance_path(&args.out);
    let inputs: Vec<&std::path::Path> = args.config.iter().map(PathBuf::as_path).collect();
    let prov = serde_json::json!({
        "provenance": crate::eval::provenance::simple(&inputs, serde_json::to_value(start).unwrap_or_default()),
        "data_root": args.fred,
        "split": loaded.split,
        "sequences": loaded.inputs.iter().map(|s| s.id.clone()).collect::<Vec<_>>(),
        "stages": stages.iter().map(|m| m.name()).collect::<Vec<_>>(),
        "rounds": args.rounds,
    });
    let mut set = crate::eval::output::Staged::default();
    set.add(&args.out, text.as_bytes())?;
    set.add(&prov_path, &serde_json::to_vec_pretty(&prov).unwrap_or_default())?;
    set.commit()?;
    // The written file must read back as a valid config (what `eval --config` will do).
    TrackConfig::read(&args.out)?;
    say(format!("Wrote {} and {} (tuning took {:.2} s)", args.out.display(), prov_path.display(), t0.elapsed().as_secs_f64()));
    Ok(())
}

/// `tuned.json` → `tuned.provenance.json`.
pub fn provenance_path(p: &std::path::Path) -> PathBuf {
    let stem = p.file_stem().map_or("tuned".into(), |s| s.to_string_lossy().to_string());
    p.with_file_name(format!("{stem}.provenance.json"))
}
