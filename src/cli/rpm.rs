//! `rotorcast rpm`: RPM per (track, annotated frame) from an event file and its boxes
//! (docs/method.md §6). Writes `k,time_s,track_id,rpm,samples`, `rpm` empty when a job has no estimate.

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::fred::annotations::{self, ParseOptions};
use crate::fred::sequence::{AnnotationFile, Sequence};
use crate::rpm::output::{write_csv, Columns};
use crate::rpm::{estimate_sequence_on, Progress, RpmConfig, RpmMethod};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct RpmArgs {
    /// Event file (EVT 3.0 / 2.0 / 2.1 .raw, .dat, Prophesee .hdf5).
    #[arg(
        long,
        required_unless_present = "sequence",
        conflicts_with = "sequence",
        requires = "boxes"
    )]
    pub events: Option<PathBuf>,
    /// FRED `coordinates.txt` with the boxes.
    #[arg(long)]
    pub boxes: Option<PathBuf>,
    /// A FRED sequence folder (its event file and `coordinates.txt`) instead of --events/--boxes.
    #[arg(long)]
    pub sequence: Option<PathBuf>,
    /// Blades per propeller (default 2).
    #[arg(long)]
    pub blades: Option<u32>,
    /// Blades for one drone class, `CLASS=N` as the class is written in the boxes file
    /// (repeatable; e.g. `--class-blades "DarwinFPV cineape20=3"`).
    #[arg(long, value_name = "CLASS=N")]
    pub class_blades: Vec<String>,
    /// Output CSV, `-` for stdout.
    #[arg(long, default_value = "-")]
    pub out: String,
    /// Estimator: `paper` (docs/method.md §2, default) or `refined` (adds a `confidence` column).
    #[arg(long, value_enum, default_value_t = RpmMethod::Paper)]
    pub rpm_method: RpmMethod,
    /// Also estimate each rotor's RPM (adds per-rotor columns).
    #[arg(long)]
    pub per_rotor: bool,
    /// Rotors per drone for --per-rotor.
    #[arg(long, default_value_t = 4)]
    pub rotors: u32,
    /// Write figures (PNG and SVG) of chosen jobs into this folder: frequency map, propeller
    /// mask with rotor centres, period histogram (the paper's Figure 3).
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Frames (indices k, comma-separated) to draw with --plots; default three spread over the
    /// recording. Every track annotated at a chosen frame gets a figure.
    #[arg(long, value_delimiter = ',', requires = "plots")]
    pub frames: Vec<i64>,
    /// Percentile of active-pixel counts for the propeller threshold.
    #[arg(long, default_value_t = 70)]
    pub percentile: u32,
    #[command(flatten)]
    pub file: super::EventFileArgs,
}

/// What [`estimate`] found: the rows, their CSV columns, the line naming where the stages ran,
/// the warnings about the input (damage, dropped events, unknown classes; `run` prints each
/// after `rotorcast: warning: `), and the configuration and boxes the rows came from.
pub struct Estimated {
    pub rows: Vec<crate::rpm::RpmEstimate>,
    pub columns: Columns,
    pub stages: String,
    pub warnings: Vec<String>,
    pub config: RpmConfig,
    pub annotations: crate::fred::annotations::Annotations,
}

/// The `rpm` command without its outputs: configuration from the options, the event file and
/// boxes opened, RPM estimated on the chosen stages. Progress and notes go to stderr unless
/// `--quiet`; warnings are returned, not printed.
pub fn estimate(args: &RpmArgs, g: &GlobalOpts) -> Result<Estimated> {
    let mut cfg = RpmConfig {
        percentile: args.percentile,
        per_rotor: args.per_rotor,
        rotors: args.rotors,
        ..RpmConfig::default()
    };
    if let Some(b) = args.blades {
        cfg.blades = b;
    }
    for spec in &args.class_blades {
        let parsed = spec
            .rsplit_once('=')
            .and_then(|(class, n)| Some((class.trim().to_string(), n.trim().parse::<u32>().ok()?)));
        match parsed {
            Some(pair) => cfg.blades_by_class.push(pair),
            None => return Err(Error::Usage(format!("--class-blades {spec:?}: expected CLASS=N"))),
        }
    }
    cfg.validate()?;
    let (mut source, boxes_path, events_path) = open_inputs(args)?;
    let annotations = annotations::read(&boxes_path, ParseOptions::default())?;
    let mut warnings = Vec::new();
    for (class, _) in &cfg.blades_by_class {
        if !annotations.tracks.iter().any(|t| t.class.as_deref() == Some(class.as_str())) {
            let known: std::collections::BTreeSet<&str> =
                annotations.tracks.iter().filter_map(|t| t.class.as_deref()).collect();
            let known: Vec<&str> = known.into_iter().collect();
            warnings.push(format!(
                "--class-blades: class {class:?} never occurs in {} (classes there: {})",
                boxes_path.display(),
                if known.is_empty() { "none".into() } else { known.join(", ") }
            ));
        }
    }
    let stages = super::backend::open_stages(g)?;
    if !g.quiet {
        eprintln!(
            "rpm: method {:?}, {} jobs from {}",
            args.rpm_method,
            annotations.frame_count(),
            boxes_path.display()
        );
    }
    let bar = (!g.quiet).then(|| {
        let b = indicatif::ProgressBar::new(annotations.frame_count() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("rpm {bar:40} {pos}/{len} jobs, {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let mut on_progress = |p: Progress| {
        if let Some(b) = &bar {
            b.set_position(p.jobs_done);
            b.set_message(format!("{:.1} M events", p.events_read as f64 / 1e6));
        }
    };
    let mut metered = crate::events::Metered::new(source.as_mut());
    let (rows, stats) = estimate_sequence_on(
        &stages,
        &mut metered,
        &annotations,
        &cfg,
        args.rpm_method,
        &mut on_progress,
    )?;
    let times = metered.t_first.zip(metered.t_last);
    if let Some(w) = times
        .map(|t| {
            crate::fred::align::check_overlap(
                t,
                &annotations,
                &events_path,
                args.file.event_time_offset_us.is_some(),
            )
        })
        .transpose()?
        .flatten()
    {
        warnings.push(w);
    }
    let dropped = source.stats().out_of_sensor;
    if dropped > stats.events_seen {
        warnings.push(format!("{dropped} of {} events lie outside the sensor geometry {} and were dropped (wrong --geometry?)", dropped + stats.events_seen, source.geometry()));
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(r) = source.damage().filter(|r| r.is_damaged()) {
        warnings.push(r.warning(&events_path));
    }
    if !g.quiet {
        let with = rows.iter().filter(|r| r.rpm.is_some()).count();
        eprintln!(
            "rpm: {} events, {} jobs, {} with an RPM, {} late (out-of-order) events",
            stats.events_seen,
            rows.len(),
            with,
            stats.late_events
        );
    }
    super::report_job_layout("rpm", &stats, g.quiet);
    super::report_memory("rpm", &stats, g.quiet);
    let columns =
        Columns { method: args.rpm_method, rotors: args.per_rotor.then_some(args.rotors) };
    Ok(Estimated { rows, columns, stages: stages.describe(), warnings, config: cfg, annotations })
}

/// The boxes file of `--sequence` or `--boxes`, without opening the event file.
fn boxes_path(args: &RpmArgs) -> Result<PathBuf> {
    match (&args.sequence, &args.boxes) {
        (Some(dir), _) => Ok(Sequence::open(dir, AnnotationFile::Coordinates)?.annotations),
        (None, Some(b)) => Ok(b.clone()),
        _ => Err(Error::Usage("give --events FILE --boxes FILE, or --sequence DIR".into())),
    }
}

/// The event source, the boxes file and the event file's path of `--sequence` or
/// `--events`/`--boxes`.
fn open_inputs(args: &RpmArgs) -> Result<(Box<dyn crate::events::EventSource>, PathBuf, PathBuf)> {
    match (&args.sequence, &args.events, &args.boxes) {
        (Some(dir), _, _) => {
            let seq = Sequence::open(dir, AnnotationFile::Coordinates)?;
            let source = seq.open_events(&args.file.open_options())?.ok_or_else(|| {
                Error::read(
                    dir.join("Event"),
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "no events.hdf5 or events.raw: no RPM without events",
                    ),
                )
            })?;
            Ok((source, seq.annotations.clone(), seq.events.clone().unwrap_or_default()))
        }
        (None, Some(e), Some(b)) => {
            Ok((crate::formats::open(e, &args.file.open_options())?, b.clone(), e.clone()))
        }
        _ => Err(Error::Usage("give --events FILE --boxes FILE, or --sequence DIR".into())),
    }
}

pub fn run(args: RpmArgs, g: &GlobalOpts) -> Result<()> {
    if args.out != "-" {
        crate::eval::output_path::check_file(Path::new(&args.out), "--out")?;
    }
    if let Some(d) = &args.plots {
        crate::eval::output_path::check_dir(d, "--plots")?;
    }
    if !args.frames.is_empty() {
        check_frames(
            &annotations::read(&boxes_path(&args)?, ParseOptions::default())?,
            &args.frames,
        )?;
    }
    let est = estimate(&args, g)?;
    // Warnings about the data are printed also with `--quiet`.
    for w in &est.warnings {
        super::warn(w);
    }
    let mut csv = Vec::new();
    write_csv(&mut csv, &est.rows, &est.columns).map_err(|e| Error::write(&args.out, e))?;
    let mut set = crate::eval::output_path::Staged::default();
    set.add(Path::new(&args.out), &csv)?;
    if let Some(dir) = &args.plots {
        stage_heatmaps(
            open_inputs(&args)?.0.as_mut(),
            &sequence_id(&args),
            &est.annotations,
            &est.config,
            args.rpm_method,
            &args.frames,
            dir,
            &mut set,
            g,
        )?;
    }
    set.commit()
}

/// `--frames` must name annotated frames (checked before the RPM pass, and again for the plots).
fn check_frames(annotations: &crate::fred::annotations::Annotations, frames: &[i64]) -> Result<()> {
    match frames
        .iter()
        .find(|k| !annotations.tracks.iter().any(|t| t.frames.iter().any(|f| f.k == **k)))
    {
        Some(k) => Err(Error::Usage(format!("--frames: no track is annotated at frame {k}"))),
        None => Ok(()),
    }
}

/// Frames to draw when none are chosen: three spread over the annotated frames.
pub fn default_frames(ann: &crate::fred::annotations::Annotations) -> Vec<i64> {
    let mut ks: Vec<i64> = ann.tracks.iter().flat_map(|t| t.frames.iter().map(|f| f.k)).collect();
    ks.sort_unstable();
    ks.dedup();
    if ks.is_empty() {
        return ks;
    }
    [1, 2, 3].iter().map(|q| ks[(ks.len() * q / 4).min(ks.len() - 1)]).collect()
}

/// The sequence's name in figure titles and file names: its folder (FRED's sequence id), that
/// is `--sequence`, or the folder holding `--boxes`.
fn sequence_id(args: &RpmArgs) -> String {
    let dir = match (&args.sequence, &args.boxes) {
        (Some(d), _) => d.canonicalize().unwrap_or_else(|_| d.clone()),
        (None, Some(b)) => b
            .canonicalize()
            .unwrap_or_else(|_| b.clone())
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default(),
        _ => PathBuf::new(),
    };
    dir.file_name().map_or_else(|| "sequence".to_string(), |n| n.to_string_lossy().into_owned())
}

/// Re-run the chosen frames' jobs with their maps kept (each job is exact and independent of
/// the others, so only these boxes need computing) and stage their figures.
#[allow(clippy::too_many_arguments)]
pub fn stage_heatmaps(
    source: &mut dyn crate::events::EventSource,
    id: &str,
    annotations: &crate::fred::annotations::Annotations,
    cfg: &RpmConfig,
    method: RpmMethod,
    frames: &[i64],
    dir: &Path,
    set: &mut crate::eval::output_path::Staged,
    g: &GlobalOpts,
) -> Result<Vec<PathBuf>> {
    crate::eval::plots::register_font()?;
    let frames = if frames.is_empty() { default_frames(annotations) } else { frames.to_vec() };
    let mut chosen = annotations.clone();
    for t in &mut chosen.tracks {
        t.frames.retain(|f| frames.contains(&f.k));
    }
    chosen.tracks.retain(|t| !t.frames.is_empty());
    check_frames(annotations, &frames)?;
    let cfg = RpmConfig { keep_plots: true, ..cfg.clone() };
    let rows = crate::rpm::estimate_sequence(source, &chosen, &cfg, method)?;
    let mut paths = Vec::new();
    for r in &rows {
        crate::eval::plots::heatmap::stage(set, dir, id, r, &mut paths)?;
    }
    if !g.quiet {
        eprintln!("rpm: {} job figure(s) in {}", rows.len(), dir.display());
    }
    Ok(paths)
}
