//! `rotorcast demo`: the whole pipeline on a built-in synthetic scene, with one command and no
//! dataset. Generates a small multi-drone FRED-layout dataset (a temporary folder unless
//! `--out` keeps it), estimates RPM from the written event files and scores it against the
//! generator's ground truth, then runs the full `eval` (every method) on the same folders.

use super::eval::EvalArgs;
use super::{EventFileArgs, GlobalOpts};
use crate::bench::accuracy::{mean_rpm_errors, per_rotor_error_lists, scene_config, Accuracy};
use crate::error::{Error, Result};
use crate::formats::{self, OpenOptions};
use crate::fred::annotations::{self, ParseOptions};
use crate::rpm::output::{write_csv, Columns};
use crate::rpm::{estimate_sequence_on, BatchStages, RpmConfig, RpmMethod};
use crate::synth::{write_dataset_with_progress, DatasetConfig, DatasetSummary};
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Seed of the synthetic dataset (the same seed gives the same numbers).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sequences to generate.
    #[arg(long, default_value_t = 4)]
    pub sequences: usize,
    /// Seconds per sequence (default: the demo preset's 8 s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Keep the dataset and the eval outputs (JSON, CSV, plots) in this new or empty folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: DemoArgs, g: &GlobalOpts) -> Result<()> {
    let start = Instant::now();
    let mut cfg = DatasetConfig::demo(args.seed);
    cfg.sequences = args.sequences;
    if let Some(d) = args.duration {
        cfg.scene.duration_s = d;
    }
    cfg.validate()?;
    let temp;
    let root: PathBuf = match &args.out {
        Some(dir) => {
            super::ensure_new_or_empty(dir)?;
            dir.clone()
        }
        None => {
            temp = tempfile::Builder::new()
                .prefix("rotorcast-demo-")
                .tempdir()
                .map_err(|e| Error::write(std::env::temp_dir(), e))?;
            temp.path().to_path_buf()
        }
    };

    let summary = generate(&root, &cfg, g.quiet)?;
    let t_gen = start.elapsed().as_secs_f64();
    let stages = super::backend::open_stages(g)?;
    let rpm_table = rpm_against_truth(&summary, &cfg, &stages, g.quiet)?;
    if !g.quiet {
        eprintln!("demo: eval forecasts with the RPM estimated above (each sequence's rpm.csv)");
    }
    let t_rpm = start.elapsed().as_secs_f64() - t_gen;
    println!("{rpm_table}");

    let keep = args.out.is_some();
    let eval = EvalArgs {
        fred: Some(root.clone()),
        split: "all".into(),
        half: super::eval::HalfArg::Test,
        sequence: None,
        methods: "all".into(),
        annotations: "coordinates.txt".into(),
        rpm_csv: None,
        boxes: None,
        config: None,
        outputs: crate::eval::assemble::Outputs {
            json: keep.then(|| root.join("eval.json")),
            csv: keep.then(|| root.join("eval.csv")),
            plots: keep.then(|| root.join("plots")),
            no_table: false,
        },
        out: keep.then(|| root.join("results")),
        resume: false,
        shard: None,
        fail_fast: false,
        skip_missing: false,
        bootstrap: crate::eval::bootstrap::DEFAULT_RESAMPLES,
        seed: crate::eval::bootstrap::DEFAULT_SEED,
        file: EventFileArgs::default(),
        own_rpm_cache: true,
    };
    super::eval::run(eval, g)?;
    if keep {
        // The paper's Figure 3 for the first sequence's jobs at three frames.
        if let Some(s) = summary.sequences.first() {
            let boxes = annotations::read(&s.dir.join("coordinates.txt"), ParseOptions::default())?;
            let rpm_cfg = scene_config(
                &cfg.scene(s.id),
                &RpmConfig { per_rotor: true, ..RpmConfig::default() },
            );
            let mut src = formats::open(&s.dir.join("Event/events.raw"), &OpenOptions::default())?;
            let dir = root.join("plots");
            let mut set = crate::eval::output_path::Staged::default();
            super::rpm::stage_heatmaps(
                src.as_mut(),
                &s.id.to_string(),
                &boxes,
                &rpm_cfg,
                RpmMethod::Paper,
                &[],
                &dir,
                &mut set,
                g,
            )?;
            set.commit()?;
        }
    }
    let total = start.elapsed().as_secs_f64();
    println!(
        "demo: {} sequences, {} events; generation {t_gen:.1} s, RPM {t_rpm:.1} s, total {total:.1} s ({})",
        summary.sequences.len(),
        summary.events(),
        stages.describe()
    );
    if keep {
        println!("demo: dataset, eval.json, eval.csv and plots/ are in {}", root.display());
    } else {
        println!("demo: the temporary dataset was removed; `--out DIR` keeps it");
    }
    Ok(())
}

fn generate(root: &Path, cfg: &DatasetConfig, quiet: bool) -> Result<DatasetSummary> {
    let total_ms = (cfg.sequences as f64 * cfg.scene.duration_s * 1e3) as u64;
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(total_ms);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "synth {bar:40} {pos}/{len} ms simulated ({eta})",
        ) {
            b.set_style(style);
        }
        b
    };
    let summary = write_dataset_with_progress(root, cfg, &|us| bar.inc((us / 1000) as u64))?;
    bar.finish_and_clear();
    if !quiet {
        for s in &summary.sequences {
            eprintln!(
                "demo: sequence {}: {} drone(s) ({}), {:.1} s, {} events ({:.2} M ev/s)",
                s.id,
                s.drones,
                s.classes.join(", "),
                s.duration_s,
                s.stats.events,
                s.rate / 1e6
            );
        }
    }
    Ok(summary)
}

/// Estimate RPM from each written event file with both estimators, score them against the
/// scene's truth, and leave the paper estimator's rows (with per-rotor columns) as
/// `<id>/rpm.csv`, which `eval` then reads instead of estimating again.
fn rpm_against_truth(
    summary: &DatasetSummary,
    cfg: &DatasetConfig,
    stages: &dyn BatchStages,
    quiet: bool,
) -> Result<String> {
    let bar = super::eval::progress(summary.sequences.len() as u64, "rpm", quiet);
    let mut paper = Vec::new();
    let mut refined = Vec::new();
    let (mut rotor_mean, mut rotor_each) = (Vec::new(), Vec::new());
    let (mut frames_paper, mut frames_refined, mut rotors_total) = (0, 0, 0);
    for s in &summary.sequences {
        let scene = cfg.scene(s.id);
        let events = s.dir.join("Event/events.raw");
        let boxes = annotations::read(&s.dir.join("coordinates.txt"), ParseOptions::default())?;
        let rpm_cfg = scene_config(&scene, &RpmConfig { per_rotor: true, ..RpmConfig::default() });
        let run = |method| -> Result<_> {
            let mut src = formats::open(&events, &OpenOptions::default())?;
            Ok(estimate_sequence_on(stages, src.as_mut(), &boxes, &rpm_cfg, method, &mut |_| {})?.0)
        };
        let rows = run(RpmMethod::Paper)?;
        let (e, f) = mean_rpm_errors(&scene, &rows);
        paper.extend(e);
        frames_paper += f;
        let ((mean, _), (each, n)) = per_rotor_error_lists(&scene, &rows);
        rotor_mean.extend(mean);
        rotor_each.extend(each);
        rotors_total += n;
        let csv = s.dir.join("rpm.csv");
        let mut out = std::io::BufWriter::new(
            std::fs::File::create(&csv).map_err(|e| Error::write(&csv, e))?,
        );
        let columns = Columns { method: RpmMethod::Paper, rotors: Some(rpm_cfg.rotors) };
        write_csv(&mut out, &rows, &columns).map_err(|e| Error::write(&csv, e))?;
        let rows = run(RpmMethod::Refined)?;
        let (e, f) = mean_rpm_errors(&scene, &rows);
        refined.extend(e);
        frames_refined += f;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let paper = Accuracy::from_errors(paper, frames_paper);
    let refined = Accuracy::from_errors(refined, frames_refined);
    let line = |name: &str, a: &Accuracy| {
        format!(
            "{name:<28} {:>8.2} % {:>8.2} % {:>9.1} % {:>8}\n",
            100.0 * a.median,
            100.0 * a.p90,
            100.0 * a.coverage(),
            a.frames
        )
    };
    let mut t =
        String::from("RPM against the generator's truth (mean rotor RPM per annotated frame)\n");
    t.push_str(&format!(
        "{:<28} {:>10} {:>10} {:>11} {:>8}\n",
        "method", "median", "P90", "coverage", "frames"
    ));
    t.push_str(&line("paper (docs/method.md §2)", &paper));
    t.push_str(&line("refined", &refined));
    t.push_str(&line(
        "paper, mean of rotor RPMs",
        &Accuracy::from_errors(rotor_mean, frames_paper),
    ));
    t.push_str(&line(
        "paper, each rotor (rotors)",
        &Accuracy::from_errors(rotor_each, rotors_total),
    ));
    Ok(t)
}
