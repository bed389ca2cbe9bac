//! `rotorcast crossval`: held-out figures. Tunes on each fold's training sequences (never a
//! held-out one) and scores the held-out ones, with block-bootstrap intervals
//! ([`crate::eval::crossval`]).

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::eval::bootstrap::{Interval, DEFAULT_RESAMPLES, DEFAULT_SEED};
use crate::eval::crossval::{self, Crossval, Figures, Fold, Options};
use crate::eval::dataset;
use crate::eval::tune::TuneEvent;
use crate::fred::splits::Half;
use crate::track::rpm_norm::RangeMode;
use crate::track::{Method, TrackConfig};
use clap::Args;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CrossvalArgs {
    /// Root with one folder per sequence (FRED layout, or a synthetic dataset).
    #[arg(long)]
    pub fred: PathBuf,
    /// `loo` (leave one sequence out, over every sequence folder of the root) or a file with one
    /// fold per line, `TRAIN ids -> TEST ids` (e.g. `0 132 -> 60 230`).
    #[arg(long, default_value = "loo")]
    pub folds: String,
    /// Methods to report (linear and each RPM-informed method's RPM-free counterpart are added).
    #[arg(
        long,
        default_value = "linear,kalman,kalman-damped,adaptive,imm,imm-ct,kalman-rpm,imm-rpm"
    )]
    pub methods: String,
    /// Start every fold's tuning from this config instead of the shipped defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Each fold is tuned as `rotorcast tune` tunes, with the same options and defaults.
    #[command(flatten)]
    pub search: super::tune::SearchArgs,
    /// Windows per bootstrap block (consecutive windows of one track segment).
    #[arg(long, default_value_t = 48)]
    pub block: usize,
    /// Bootstrap resamples.
    #[arg(long, default_value_t = DEFAULT_RESAMPLES)]
    pub bootstrap: usize,
    /// Bootstrap seed (the same seed gives the same intervals).
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Annotation file name inside each sequence folder.
    #[arg(long, default_value = "coordinates.txt")]
    pub annotations: String,
    /// Write the figures and each fold's tuned config as JSON (`-` for stdout).
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub file: super::EventFileArgs,
}

pub fn run(args: CrossvalArgs, g: &GlobalOpts) -> Result<()> {
    let methods =
        Method::parse_list(&args.methods).map_err(|e| Error::Usage(format!("--methods: {e}")))?;
    if args.block == 0 || args.bootstrap == 0 {
        return Err(Error::Usage("--block and --bootstrap must be at least 1".into()));
    }
    if let Some(p) = &args.json {
        crate::eval::output_path::check_file(p, "--json")?;
    }
    let start = super::eval::read_config(args.config.as_deref())?;
    let which = dataset::annotation_kind(&args.annotations)?;
    let folds: Vec<Fold> = if args.folds == "loo" {
        crossval::loo(&dataset::resolve_split(&args.fred, "all", Half::Test, which)?)?
    } else {
        let path = PathBuf::from(&args.folds);
        if !path.is_file() {
            return Err(Error::Usage(format!(
                "--folds {:?}: not `loo` or an existing file",
                args.folds
            )));
        }
        crossval::read_folds(&path)?
    };
    let mut ids: Vec<String> =
        folds.iter().flat_map(|f| f.train.iter().chain(&f.test)).cloned().collect();
    ids.sort_by_key(|s| s.parse::<u64>().unwrap_or(u64::MAX));
    ids.dedup();
    let needs_rpm = crossval::with_references(&methods).iter().any(|m| m.needs_rpm());
    let mut inputs = Vec::new();
    // The RPM stages open once, and only when some sequence needs RPM from its events.
    let mut stages: Option<super::backend::Stages> = None;
    for id in &ids {
        let files = dataset::find_files(&args.fred.join(id), which)?;
        let mut input = dataset::load(id, &files, None)?;
        if needs_rpm && input.rpm.is_none() && files.sequence.events.is_some() {
            let stages = match &stages {
                Some(s) => s,
                None => stages.insert(super::backend::open_stages(g)?),
            };
            if let Some((rpm, rotors, _)) = dataset::estimate_rpm(
                &files.sequence,
                &input.annotations,
                true,
                &args.file.open_options(),
                stages,
            )? {
                input.rpm = Some(rpm);
                input.rotor_rpm.get_or_insert(rotors);
            }
        }
        inputs.push(input);
    }
    let opts = Options {
        tuning: args.search.settings()?,
        block: args.block,
        resamples: args.bootstrap,
        seed: args.seed,
    };
    let quiet = g.quiet;
    let cv = crossval::run(&inputs, &folds, &methods, start, &opts, |fold, e| match e {
        TuneEvent::StageDone { method, objective, evaluations } if !quiet => {
            eprintln!(
                "rotorcast: [{fold}] tuned {} → {objective:.4} ({evaluations} evaluations)",
                method.name()
            );
        }
        TuneEvent::OnBound(hit) => eprintln!("rotorcast: warning: [{fold}] {hit}"),
        _ => {}
    })?;
    crate::eval::output_path::print(&table(&cv, &start, &opts))?;
    if let Some(out) = &args.json {
        let text = serde_json::to_string_pretty(&to_json(&cv, &opts)).unwrap_or_default() + "\n";
        crate::eval::output_path::write_file(out, text.as_bytes())?;
    }
    Ok(())
}

fn ci(i: &Interval, pct: bool) -> String {
    if pct {
        format!("{:+.1}% {}", 100.0 * i.estimate, i.bounds(|v| format!("{:+.1}", 100.0 * v)))
    } else {
        format!("{:.2} {}", i.estimate, i.bounds(|v| format!("{v:.2}")))
    }
}

fn figures_table(s: &mut String, f: &Figures) {
    let _ = writeln!(
        s,
        "{:<15} {:>22} {:>22} {:>22} {:>22}  windows 0.4/0.8",
        "method", "ADE 0.4 s", "ADE 0.8 s", "FDE 0.4 s", "FDE 0.8 s"
    );
    for m in &f.methods {
        let cells: Vec<String> =
            m.figures.iter().map(|i| format!("{:>22}", ci(i, false))).collect();
        let _ = writeln!(
            s,
            "{:<15} {}  {}/{}",
            m.method.name(),
            cells.join(" "),
            m.windows[0],
            m.windows[1]
        );
        if let Some(v) = &m.vs_linear {
            let cells: Vec<String> = v.iter().map(|i| format!("{:>22}", ci(i, true))).collect();
            let _ = writeln!(s, "{:<15} {}", "  vs linear", cells.join(" "));
        }
        if let Some((c, v)) = &m.vs_counterpart {
            let cells: Vec<String> = v
                .iter()
                .map(|i| {
                    format!(
                        "{:>22}",
                        format!("{:+.2} {}", i.estimate, i.bounds(|v| format!("{v:+.2}")))
                    )
                })
                .collect();
            let _ = writeln!(s, "{:<15} {}", format!("  vs {}", c.name()), cells.join(" "));
        }
    }
    for (m, why) in &f.unavailable {
        let _ = writeln!(s, "{:<15} unavailable: {why}", m.name());
    }
}

/// The report: per fold, then pooled. Every figure is held-out.
pub fn table(cv: &Crossval, start: &TrackConfig, opts: &Options) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Held-out figures (px): mean over windows [95% block-bootstrap interval, blocks of ≤ {} windows of one track, {} resamples]; vs linear = (m − linear)/linear",
        opts.block, opts.resamples
    );
    let t = &opts.tuning;
    let stages = if t.stages == crate::eval::tune::STAGES {
        "all stages".to_string()
    } else {
        t.stages.iter().map(|m| m.name()).collect::<Vec<_>>().join(",")
    };
    let _ = writeln!(
        s,
        "Each fold tuned as `rotorcast tune` does: objective {}, {} rounds, {stages}{}",
        super::tune::objective_name(t.objective),
        t.rounds,
        if t.rpm_noise { ", --rpm-noise" } else { "" }
    );
    if matches!(start.rpm_norm.range, RangeMode::Track { .. }) {
        let _ = writeln!(s, "note: rpm_norm.range = track uses whole-track percentiles (look-ahead): OFFLINE figures, not forecasts");
    }
    for f in &cv.folds {
        let _ = writeln!(
            s,
            "\nFold {:?}: tuned on {}; held out {} ({}/{} blocks)",
            f.fold.name,
            f.fold.train.join(", "),
            f.fold.test.join(", "),
            f.figures.blocks[0],
            f.figures.blocks[1]
        );
        for hit in &f.tuned.on_bound {
            let _ = writeln!(s, "warning: {hit}");
        }
        figures_table(&mut s, &f.figures);
    }
    let _ = writeln!(
        s,
        "\nPooled over the folds' held-out windows ({}/{} blocks)",
        cv.pooled.blocks[0], cv.pooled.blocks[1]
    );
    figures_table(&mut s, &cv.pooled);
    s
}

fn figures_json(f: &Figures) -> Value {
    let iv = |i: &Interval| json!({"estimate": i.estimate, "lo": i.lo, "hi": i.hi});
    let four = |v: &[Interval; 4]| json!({"ade_0.4": iv(&v[0]), "ade_0.8": iv(&v[1]), "fde_0.4": iv(&v[2]), "fde_0.8": iv(&v[3])});
    let methods: serde_json::Map<String, Value> = f
        .methods
        .iter()
        .map(|m| {
            let mut o = json!({"windows": {"0.4": m.windows[0], "0.8": m.windows[1]}, "figures": four(&m.figures)});
            if let Some(v) = &m.vs_linear {
                o["vs_linear_relative"] = four(v);
            }
            if let Some((c, v)) = &m.vs_counterpart {
                o["vs_counterpart"] = json!({"method": c.name(), "difference_px": four(v)});
            }
            (m.method.name().to_string(), o)
        })
        .collect();
    let unavailable: serde_json::Map<String, Value> =
        f.unavailable.iter().map(|(m, w)| (m.name().to_string(), json!(w))).collect();
    json!({"methods": methods, "unavailable": unavailable, "blocks": {"0.4": f.blocks[0], "0.8": f.blocks[1]}})
}

pub fn to_json(cv: &Crossval, opts: &Options) -> Value {
    let folds: Vec<Value> = cv
        .folds
        .iter()
        .map(|f| {
            json!({"name": f.fold.name, "train": f.fold.train, "test": f.fold.test,
                   "tuned_config": serde_json::to_value(f.tuned.config).unwrap_or(Value::Null),
                   "on_bound": f.tuned.on_bound.iter().map(|h| h.to_json()).collect::<Vec<_>>(),
                   "held_out": figures_json(&f.figures)})
        })
        .collect();
    let t = &opts.tuning;
    json!({"held_out": true, "objective": super::tune::objective_name(t.objective), "rounds": t.rounds,
           "stages": t.stages.iter().map(|m| m.name()).collect::<Vec<_>>(), "rpm_noise": t.rpm_noise, "block_windows": opts.block, "resamples": opts.resamples, "seed": opts.seed,
           "folds": folds, "pooled": figures_json(&cv.pooled)})
}
