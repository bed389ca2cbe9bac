//! `rotorcast detect`: drone boxes and track ids from the events alone (docs/method.md,
//! "Event-only detection"), written at the frame times `t_k` in the `coordinates.txt` format.
//! `rotorcast detect-score`: those boxes scored against a sequence's annotations.

use super::GlobalOpts;
use crate::csvio;
use crate::detect::score::{self, Score, THRESHOLDS};
use crate::detect::{self, DetectConfig, DetectStats};
use crate::error::{Error, Result};
use crate::fred::annotations::{self, ParseOptions, FRAME_PERIOD_US};
use crate::fred::sequence::{read_ts_shift, AnnotationFile};
use crate::fred::splits::Half;
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The file name `detect --sequence` writes by default and `detect-score` reads.
pub const DEFAULT_DETECTIONS: &str = "detections.txt";

/// `--fred ROOT [--split S] [--half H]`, shared by `detect` and `detect-score` (each gives
/// `--fred` its own help).
#[derive(Args, Debug)]
pub struct SplitArgs {
    /// A FRED root: every sequence of --split, keeping going past failures.
    #[arg(long)]
    pub fred: Option<PathBuf>,
    /// With --fred: canonical | challenging (their --half), all, or a file of ids.
    #[arg(long, default_value = "all", requires = "fred")]
    pub split: String,
    /// Which half of a named split.
    #[arg(long, value_enum, default_value_t = super::eval::HalfArg::Test)]
    pub half: super::eval::HalfArg,
}

impl SplitArgs {
    /// The ids of the split under `root`.
    fn resolve(&self, root: &Path, which: AnnotationFile) -> Result<Vec<String>> {
        crate::eval::dataset::resolve_split(root, &self.split, Half::from(self.half), which)
    }
}

#[derive(Args, Debug)]
#[command(mut_arg("fred", |a| a.help("A FRED root: detect on every sequence of --split, keeping going past failures")))]
pub struct DetectArgs {
    /// A FRED sequence folder (its `Event/events.hdf5` or `Event/events.raw`; annotations are
    /// not read).
    #[arg(long, conflicts_with_all = ["events", "fred"])]
    pub sequence: Option<PathBuf>,
    /// An event file (EVT 3.0 / 2.0 / 2.1 .raw, .dat, Prophesee .hdf5).
    #[arg(long, conflicts_with = "fred")]
    pub events: Option<PathBuf>,
    #[command(flatten)]
    pub split: SplitArgs,
    /// Output: a file (`-` for stdout; default `<sequence>/detections.txt` with --sequence,
    /// stdout with --events), or with --fred a folder that gets `<id>/detections.txt` (default:
    /// each sequence's own folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Detection parameters (JSON; missing fields take the defaults of docs/method.md).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// With --fred: keep a sequence's detections when its provenance file (beside them) shows
    /// the same event file, options, configuration and version; detect the others.
    #[arg(long, requires = "fred")]
    pub resume: bool,
    /// With --fred: detect on share I of N (0-based) of the split, balanced by event-file size,
    /// so N jobs of an array cover the split once between them.
    #[arg(long, value_name = "I/N", requires = "fred")]
    pub shard: Option<String>,
    /// Write the figure of the frame with the most reported boxes into this folder (created if
    /// missing), `detect_<id>_k<k>.svg` and `.png`, one per sequence: the frame's events with
    /// the detected and ground-truth boxes, and the frequency map with the candidates and discs.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// With --plots: the ground truth to draw (`coordinates.txt` format; default: the sequence
    /// folder's `coordinates.txt`, when it has one).
    #[arg(long, requires = "plots", conflicts_with = "fred")]
    pub truth: Option<PathBuf>,
    #[command(flatten)]
    pub file: super::EventFileArgs,
}

/// The provenance file written beside each sequence's detections by `detect --fred`: what
/// `--resume` compares.
pub const PROVENANCE: &str = "detections.provenance.json";

/// What made one sequence's detections: the key `--resume` compares.
#[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Provenance {
    tool_version: String,
    events: crate::eval::results_dir::InputFile,
    ts_shift_us: Option<i64>,
    time_shift: bool,
    event_time_offset_us: Option<i64>,
    geometry: Option<String>,
    strict: bool,
    config: DetectConfig,
}

impl Provenance {
    fn new(
        events: &Path,
        ts_shift: Option<i64>,
        file: &super::EventFileArgs,
        cfg: &DetectConfig,
    ) -> Result<Provenance> {
        Ok(Provenance {
            tool_version: env!("CARGO_PKG_VERSION").into(),
            events: crate::eval::results_dir::InputFile::of(events)?,
            ts_shift_us: ts_shift,
            time_shift: !file.no_time_shift,
            event_time_offset_us: file.event_time_offset_us,
            geometry: file.geometry.map(|g| format!("{}x{}", g.width, g.height)),
            strict: file.strict,
            config: cfg.clone(),
        })
    }

    /// The provenance recorded in `dir`, when it is there and readable (anything else means
    /// "detect again").
    fn recorded(dir: &Path) -> Option<Provenance> {
        serde_json::from_slice(&std::fs::read(dir.join(PROVENANCE)).ok()?).ok()
    }
}

/// The event file of a sequence folder and its index's time shift (annotations not needed).
pub fn sequence_events(dir: &Path) -> Result<(PathBuf, Option<i64>)> {
    if !dir.is_dir() {
        let why = if dir.exists() { "is not a folder" } else { "no such folder" };
        return Err(Error::read(
            dir,
            std::io::Error::new(std::io::ErrorKind::NotFound, format!("FRED sequence: {why}")),
        ));
    }
    let hdf5 = dir.join("Event/events.hdf5");
    if hdf5.is_file() {
        return Ok((hdf5, None));
    }
    let raw = dir.join("Event/events.raw");
    if raw.is_file() {
        return Ok((raw, read_ts_shift(&dir.join("Event/events.raw.tmp_index"))?));
    }
    Err(Error::read(
        dir.join("Event"),
        std::io::Error::new(
            std::io::ErrorKind::NotFound,
            "no events.hdf5 or events.raw: nothing to detect from",
        ),
    ))
}

/// What one detection run found, with its timing.
pub struct DetectRun {
    pub boxes: Vec<detect::track::TrackedBox>,
    pub stats: DetectStats,
    pub seconds: f64,
    /// The figure's frame, when asked for.
    pub snapshot: Option<detect::snapshot::Snapshot>,
}

impl DetectRun {
    /// The one-line summary `detect` prints: throughput and what was found.
    pub fn summary(&self, label: &str) -> String {
        let s = &self.stats;
        let span_s = match (s.first_t, s.last_t) {
            (Some(a), Some(b)) if b > a => (b - a) as f64 / 1e6,
            _ => 0.0,
        };
        let secs = self.seconds.max(1e-9);
        // No frame: no time per frame (`-`), not the whole run's time.
        let per_frame = match s.frames {
            0 => "-".to_string(),
            n => format!("{:.2}", 1e3 * self.seconds / n as f64),
        };
        format!(
            "detect: {label}: {} events over {span_s:.2} s in {:.2} s: {:.1} M events/s, {:.1}× real time, {per_frame} ms per frame ({} frames); {} boxes, {} tracks; rejected {} hot pixels, {} flicker discs",
            s.events,
            self.seconds,
            s.events as f64 / secs / 1e6,
            span_s / secs,
            s.frames,
            self.boxes.len(),
            s.tracks,
            s.hot_pixels_rejected,
            s.flicker_discs_rejected,
        )
    }
}

/// Detect on one event file (streamed), with a progress bar unless `quiet`; with `snapshot`,
/// keep the figure's frame.
pub fn run_file(
    path: &Path,
    ts_shift: Option<i64>,
    file: &super::EventFileArgs,
    cfg: &DetectConfig,
    quiet: bool,
    snapshot: bool,
) -> Result<DetectRun> {
    let mut opts = file.open_options();
    if opts.ts_shift_us.is_none() {
        opts.ts_shift_us = ts_shift;
    }
    let mut source = crate::formats::open(path, &opts)?;
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_style(
            indicatif::ProgressStyle::with_template("detect {spinner} {msg} ({elapsed})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        b.enable_steady_tick(std::time::Duration::from_millis(250));
        b
    };
    let start = Instant::now();
    let (boxes, stats, snapshot) =
        detect::detect_source_with_snapshot(source.as_mut(), cfg, snapshot, &mut |n, t| {
            bar.set_message(format!(
                "{:.1} M events, at {:.2} s of the recording",
                n as f64 / 1e6,
                t as f64 / 1e6
            ));
        })?;
    let seconds = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    super::warn_if_damaged(source.as_ref(), path);
    Ok(DetectRun { boxes, stats, seconds, snapshot })
}

/// The ground truth a figure draws: `explicit` (an error when it does not read), else
/// `<dir>/coordinates.txt` when there is one (a warning when it does not read).
fn read_truth(
    explicit: Option<&Path>,
    dir: Option<&Path>,
) -> Result<Option<(String, annotations::Annotations)>> {
    let name = |p: &Path| {
        p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
    };
    if let Some(p) = explicit {
        return Ok(Some((name(p), annotations::read(p, ParseOptions::default())?)));
    }
    let Some(p) =
        dir.map(|d| d.join(AnnotationFile::Coordinates.file_name())).filter(|p| p.is_file())
    else {
        return Ok(None);
    };
    match annotations::read(&p, ParseOptions::default()) {
        Ok(a) => Ok(Some((name(&p), a))),
        Err(e) => {
            super::warn(&format!("the figure has no ground truth: {e}"));
            Ok(None)
        }
    }
}

/// The name of the sequence an event file belongs to: its stem, or the sequence folder's name
/// for FRED's `<id>/Event/events.*`.
fn file_id(path: &Path) -> String {
    let stem = path.file_stem().map_or("events".into(), |s| s.to_string_lossy().into_owned());
    let parent = path.parent();
    let seq = parent
        .filter(|p| p.file_name().is_some_and(|n| n == "Event"))
        .and_then(|p| p.parent())
        .and_then(|p| p.file_name());
    match seq {
        Some(s) if stem == "events" => s.to_string_lossy().into_owned(),
        _ => stem,
    }
}

/// Stage the figure of a run into `dir` (nothing when no frame was evaluated); returns its SVG.
fn stage_figure(
    set: &mut crate::eval::output_path::Staged,
    dir: &Path,
    id: &str,
    r: &DetectRun,
    truth: Option<&(String, annotations::Annotations)>,
    cfg: &DetectConfig,
) -> Result<Option<PathBuf>> {
    use crate::eval::plots::detections::{self, DetectFigure, Truth};
    let Some(snap) = &r.snapshot else { return Ok(None) };
    let fig = DetectFigure {
        id,
        snapshot: snap,
        truth: truth.map(|(f, a)| Truth::at(f.clone(), a, snap.k)),
        cfg,
    };
    let mut paths = Vec::new();
    detections::stage(set, dir, &fig, &mut paths)?;
    Ok(paths.into_iter().find(|p| p.extension().is_some_and(|e| e == "svg")))
}

fn say_figure(svg: Option<&Path>, r: &DetectRun, quiet: bool) {
    if quiet {
        return;
    }
    match (svg, &r.snapshot) {
        (Some(p), Some(s)) => eprintln!(
            "detect: figure {} (frame {}, {} box{})",
            p.display(),
            s.k,
            s.boxes.len(),
            if s.boxes.len() == 1 { "" } else { "es" }
        ),
        _ => eprintln!("detect: no frame was evaluated: no figure"),
    }
}

pub fn run(args: DetectArgs, g: &GlobalOpts) -> Result<()> {
    let cfg = match &args.config {
        Some(p) => DetectConfig::read(p)?,
        None => DetectConfig::default(),
    };
    if let Some(root) = &args.split.fred {
        return run_split(&args, root, &cfg, g);
    }
    if let Some(d) = &args.plots {
        crate::eval::output_path::check_dir(d, "--plots")?;
    }
    let (path, shift, default_out) = match (&args.sequence, &args.events) {
        (Some(dir), _) => {
            let (p, s) = sequence_events(dir)?;
            (p, s, dir.join(DEFAULT_DETECTIONS))
        }
        (None, Some(e)) => (e.clone(), None, PathBuf::from("-")),
        (None, None) => {
            return Err(Error::Usage("give --sequence DIR, --events FILE or --fred ROOT".into()))
        }
    };
    let out = args.out.clone().unwrap_or(default_out);
    crate::eval::output_path::check_file(&out, "--out")?;
    let truth = match &args.plots {
        Some(_) => read_truth(args.truth.as_deref(), args.sequence.as_deref())?,
        None => None,
    };
    let r = run_file(&path, shift, &args.file, &cfg, g.quiet, args.plots.is_some())?;
    if !g.quiet {
        eprintln!("{}", r.summary(&path.display().to_string()));
    }
    let mut set = crate::eval::output_path::Staged::default();
    set.add(&out, detect::output::coordinates_text(&r.boxes).as_bytes())?;
    let mut svg = None;
    if let Some(d) = &args.plots {
        let id = match &args.sequence {
            // The folder's own name, also for `.` or `..`.
            Some(dir) => std::fs::canonicalize(dir)
                .ok()
                .as_deref()
                .unwrap_or(dir)
                .file_name()
                .map_or("sequence".into(), |s| s.to_string_lossy().into_owned()),
            None => file_id(&path),
        };
        svg = stage_figure(&mut set, d, &id, &r, truth.as_ref(), &cfg)?;
    }
    set.commit()?;
    if args.plots.is_some() {
        say_figure(svg.as_deref(), &r, g.quiet);
    }
    Ok(())
}

/// `detect --fred ROOT --split S`: every sequence of the split (or of its shard), failures
/// listed and skipped (exit 3), finished sequences kept with `--resume`.
fn run_split(args: &DetectArgs, root: &Path, cfg: &DetectConfig, g: &GlobalOpts) -> Result<()> {
    let shard = args.shard.as_deref().map(crate::eval::shard::parse).transpose()?;
    let ids = args.split.resolve(root, AnnotationFile::Coordinates)?;
    if let Some(d) = &args.out {
        crate::eval::output_path::check_dir(d, "--out")?;
    }
    let mine: Vec<&String> = match shard {
        Some((i, n)) => {
            let sizes: Vec<u64> = ids
                .iter()
                .map(|id| {
                    sequence_events(&root.join(id))
                        .ok()
                        .and_then(|(p, _)| std::fs::metadata(p).ok())
                        .map_or(0, |m| m.len())
                })
                .collect();
            crate::eval::shard::assign(&sizes, i, n).into_iter().map(|i| &ids[i]).collect()
        }
        None => ids.iter().collect(),
    };
    if let Some(d) = &args.plots {
        crate::eval::output_path::check_dir(d, "--plots")?;
    }
    let mut failed = Vec::new();
    let mut reused = 0;
    for (i, id) in mine.iter().enumerate() {
        let dir = root.join(id);
        let out_dir = args.out.as_ref().map_or_else(|| dir.clone(), |d| d.join(id));
        let counter = format!("[{}/{}]", i + 1, mine.len());
        let one = || -> Result<Option<(DetectRun, Option<PathBuf>)>> {
            let (path, shift) = sequence_events(&dir)?;
            let provenance = Provenance::new(&path, shift, &args.file, cfg)?;
            if args.resume
                && out_dir.join(DEFAULT_DETECTIONS).is_file()
                && Provenance::recorded(&out_dir).as_ref() == Some(&provenance)
            {
                return Ok(None);
            }
            std::fs::create_dir_all(&out_dir).map_err(|e| Error::write(&out_dir, e))?;
            let truth = match &args.plots {
                Some(_) => read_truth(None, Some(&dir))?,
                None => None,
            };
            let r = run_file(&path, shift, &args.file, cfg, g.quiet, args.plots.is_some())?;
            let mut set = crate::eval::output_path::Staged::default();
            set.add(
                &out_dir.join(DEFAULT_DETECTIONS),
                detect::output::coordinates_text(&r.boxes).as_bytes(),
            )?;
            let svg = match &args.plots {
                Some(d) => stage_figure(&mut set, d, id, &r, truth.as_ref(), cfg)?,
                None => None,
            };
            set.commit()?;
            // After the detections: a provenance file vouches only for finished output.
            let text = serde_json::to_string_pretty(&provenance)
                .map_err(|e| Error::Runtime(format!("provenance JSON: {e}")))?;
            crate::eval::output_path::write_file(
                &out_dir.join(PROVENANCE),
                (text + "\n").as_bytes(),
            )?;
            Ok(Some((r, svg)))
        };
        match one() {
            Ok(Some((r, svg))) => {
                if !g.quiet {
                    eprintln!("rotorcast: {counter} {}", r.summary(&format!("sequence {id}")));
                }
                if args.plots.is_some() {
                    say_figure(svg.as_deref(), &r, g.quiet);
                }
            }
            Ok(None) => {
                reused += 1;
                if !g.quiet {
                    eprintln!("rotorcast: {counter} sequence {id}: reused (--resume: same event file, options and configuration; no figure drawn)");
                }
            }
            Err(e @ Error::Cancelled) => return Err(e),
            Err(e) => {
                super::warn(&format!("sequence {id}: {e}"));
                failed.push(id.to_string());
            }
        }
    }
    if !g.quiet {
        let share = shard
            .map_or(String::new(), |(i, n)| format!(" (shard {i}/{n} of {} sequences)", ids.len()));
        eprintln!(
            "detect: {} sequences{share}: {} detected, {reused} reused, {} failed",
            mine.len(),
            mine.len() - reused - failed.len(),
            failed.len()
        );
    }
    match failed.len() {
        0 => Ok(()),
        n if n == mine.len() => {
            Err(Error::NothingScored(format!("every sequence failed: {}", failed.join(", "))))
        }
        n => Err(Error::SomeFailed { failed: n, total: mine.len() }),
    }
}

#[derive(Args, Debug)]
#[command(mut_arg("fred", |a| a.help("A FRED root: score every sequence of --split")))]
pub struct DetectScoreArgs {
    /// A sequence folder holding the annotations and the detections.
    #[arg(long, conflicts_with = "fred", required_unless_present = "fred")]
    pub sequence: Option<PathBuf>,
    #[command(flatten)]
    pub split: SplitArgs,
    /// The detections' file name inside each sequence folder, or with --sequence a path.
    #[arg(long, default_value = DEFAULT_DETECTIONS)]
    pub detections: PathBuf,
    /// With --fred: the folder `detect --fred … --out DIR` wrote (`DIR/<id>/<detections>`),
    /// instead of the sequence folders.
    #[arg(long, requires = "fred")]
    pub detections_root: Option<PathBuf>,
    /// The ground truth's file name inside each sequence folder.
    #[arg(long, default_value = "coordinates.txt")]
    pub annotations: String,
    /// Score only frames at or after this time, s (e.g. 0.1: after the first window).
    #[arg(long, default_value_t = 0.0)]
    pub from_s: f64,
    /// Write the scores as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write one row per sequence and threshold (and the pooled rows) as CSV.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

#[derive(serde::Serialize)]
struct ScoreReport {
    detections: String,
    annotations: String,
    from_s: f64,
    from_frame: i64,
    sequences: Vec<SequenceScore>,
    pooled: Score,
    failed: Vec<FailedSequence>,
}

#[derive(serde::Serialize)]
struct SequenceScore {
    id: String,
    #[serde(flatten)]
    score: Score,
}

#[derive(serde::Serialize)]
struct FailedSequence {
    id: String,
    error: String,
}

pub fn run_score(args: DetectScoreArgs, g: &GlobalOpts) -> Result<()> {
    if !(args.from_s.is_finite() && args.from_s >= 0.0 && args.from_s <= annotations::MAX_TIME_S) {
        return Err(Error::Usage(format!(
            "--from-s {}: expected a time in [0, {}] s",
            args.from_s,
            annotations::MAX_TIME_S
        )));
    }
    let which = crate::eval::dataset::annotation_kind(&args.annotations)?;
    for p in [&args.json, &args.csv].into_iter().flatten() {
        crate::eval::output_path::check_file(
            p,
            if Some(p) == args.json.as_ref() { "--json" } else { "--csv" },
        )?;
    }
    // The first frame at or after `from_s`.
    let from_k = -((-(args.from_s * 1e6).round() as i64).div_euclid(FRAME_PERIOD_US));
    let jobs: Vec<(String, PathBuf, PathBuf)> = match (&args.sequence, &args.split.fred) {
        (Some(dir), _) => {
            let id =
                dir.file_name().map_or("sequence".into(), |s| s.to_string_lossy().into_owned());
            let det = if args.detections.components().count() > 1 {
                args.detections.clone()
            } else {
                dir.join(&args.detections)
            };
            vec![(id, dir.join(which.file_name()), det)]
        }
        (None, Some(root)) => args
            .split
            .resolve(root, which)?
            .into_iter()
            .map(|id| {
                let det_dir =
                    args.detections_root.as_ref().map_or_else(|| root.join(&id), |d| d.join(&id));
                (id.clone(), root.join(&id).join(which.file_name()), det_dir.join(&args.detections))
            })
            .collect(),
        (None, None) => return Err(Error::Usage("give --sequence DIR or --fred ROOT".into())),
    };
    let single = args.sequence.is_some();
    let mut sequences = Vec::new();
    let mut failed = Vec::new();
    for (id, truth, det) in &jobs {
        let one = || -> Result<Score> {
            let t = annotations::read(truth, ParseOptions::default())?;
            let d = annotations::read(det, ParseOptions::default())?;
            Ok(score::score(&t, &d, from_k))
        };
        match one() {
            Ok(s) => sequences.push(SequenceScore { id: id.clone(), score: s }),
            // One sequence: its error is the command's (exit 2, naming the file).
            Err(e) if single => return Err(e),
            Err(e) => {
                super::warn(&format!("sequence {id}: {e}"));
                failed.push(FailedSequence { id: id.clone(), error: e.to_string() });
            }
        }
    }
    let pooled = Score::pool(sequences.iter().map(|s| &s.score));
    let report = ScoreReport {
        detections: args.detections.display().to_string(),
        annotations: args.annotations.clone(),
        from_s: args.from_s,
        from_frame: from_k,
        sequences,
        pooled,
        failed,
    };
    let mut set = crate::eval::output_path::Staged::default();
    if let Some(p) = &args.json {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| Error::Runtime(format!("scores JSON: {e}")))?;
        set.add(p, (text + "\n").as_bytes())?;
    }
    if let Some(p) = &args.csv {
        set.add(p, &score_csv(&report, p)?)?;
    }
    set.add(Path::new("-"), score_table(&report).as_bytes())?;
    set.commit()?;
    if !g.quiet && !report.failed.is_empty() {
        eprintln!(
            "detect-score: {} of {} sequences failed (listed above)",
            report.failed.len(),
            jobs.len()
        );
    }
    match report.failed.len() {
        0 => Ok(()),
        n if n == jobs.len() => Err(Error::NothingScored(
            report
                .failed
                .iter()
                .map(|f| format!("{}: {}", f.id, f.error))
                .collect::<Vec<_>>()
                .join("; "),
        )),
        n => Err(Error::SomeFailed { failed: n, total: jobs.len() }),
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.3}"))
}

fn score_table(r: &ScoreReport) -> String {
    let mut s = format!(
        "detections {} against {}, frames from {} (t ≥ {} s)\n",
        r.detections, r.annotations, r.from_frame, r.from_s
    );
    s += &format!("{:<12} {:>6} {:>6} {:>6}", "sequence", "frames", "gt", "det");
    for t in THRESHOLDS {
        s +=
            &format!(" | IoU≥{t:<3} {:>6} {:>6} {:>6} {:>6} {:>5}", "P", "R", "F1", "mIoU", "IDsw");
    }
    s += "\n";
    let row = |s: &mut String, id: &str, sc: &Score| {
        *s += &format!("{id:<12} {:>6} {:>6} {:>6}", sc.frames, sc.gt_boxes, sc.detected_boxes);
        for t in &sc.thresholds {
            *s += &format!(
                " | {:8} {:>6} {:>6} {:>6} {:>6} {:>5}",
                "",
                opt(t.precision),
                opt(t.recall),
                opt(t.f1),
                opt(t.mean_iou),
                t.id_switches
            );
        }
        *s += "\n";
    };
    for q in &r.sequences {
        row(&mut s, &q.id, &q.score);
    }
    if r.sequences.len() > 1 {
        row(&mut s, "pooled", &r.pooled);
    }
    s
}

/// A row of `detect-score --csv`: one sequence (or the pooled scores) at one IoU threshold.
#[derive(serde::Serialize)]
struct ScoreRow<'a> {
    sequence: &'a str,
    #[serde(serialize_with = "csvio::display")]
    iou: f64,
    frames: u64,
    gt_boxes: u64,
    detected_boxes: u64,
    tp: u64,
    fp: u64,
    #[serde(rename = "fn")]
    fn_: u64,
    #[serde(serialize_with = "csvio::display_opt")]
    precision: Option<f64>,
    #[serde(serialize_with = "csvio::display_opt")]
    recall: Option<f64>,
    #[serde(serialize_with = "csvio::display_opt")]
    f1: Option<f64>,
    #[serde(serialize_with = "csvio::display_opt")]
    mean_iou: Option<f64>,
    id_switches: u64,
    max_id_switches_per_track: u64,
}

const SCORE_COLUMNS: [&str; 14] = [
    "sequence",
    "iou",
    "frames",
    "gt_boxes",
    "detected_boxes",
    "tp",
    "fp",
    "fn",
    "precision",
    "recall",
    "f1",
    "mean_iou",
    "id_switches",
    "max_id_switches_per_track",
];

/// `path` only names the file in errors.
fn score_csv(r: &ScoreReport, path: &Path) -> Result<Vec<u8>> {
    let mut w = csvio::writer();
    w.write_record(SCORE_COLUMNS).map_err(csvio::write_err(path))?;
    let rows = r
        .sequences
        .iter()
        .map(|q| (q.id.as_str(), &q.score))
        .chain(std::iter::once(("pooled", &r.pooled)));
    for (id, sc) in rows {
        for t in &sc.thresholds {
            let row = ScoreRow {
                sequence: id,
                iou: t.iou,
                frames: sc.frames,
                gt_boxes: sc.gt_boxes,
                detected_boxes: sc.detected_boxes,
                tp: t.tp,
                fp: t.fp,
                fn_: t.fn_,
                precision: t.precision,
                recall: t.recall,
                f1: t.f1,
                mean_iou: t.mean_iou,
                id_switches: t.id_switches,
                max_id_switches_per_track: t.max_id_switches_per_track,
            };
            w.serialize(row).map_err(csvio::write_err(path))?;
        }
    }
    csvio::finish(w, path)
}
