//! `rotorcast rpm`: RPM per (track, annotated frame) from an event file and its boxes
//! (DESIGN.md §8). Writes `time_s,track_id,rpm,samples`, `rpm` empty when a job has no estimate.

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::fred::annotations::{self, ParseOptions};
use crate::fred::sequence::{AnnotationFile, Sequence};
use crate::rpm::output::{write_csv, Columns};
use crate::rpm::{estimate_sequence_on, Progress, RpmConfig, RpmMethod};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct RpmArgs {
    /// Event file (EVT 3.0 / 2.0 / 2.1 .raw, .dat, Prophesee .hdf5).
    #[arg(long, required_unless_present = "sequence", conflicts_with = "sequence", requires = "boxes")]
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
    /// Estimator: `paper` (DESIGN.md §4, default) or `refined` (adds a `confidence` column).
    #[arg(long, value_enum, default_value_t = RpmMethod::Paper)]
    pub rpm_method: RpmMethod,
    /// Also estimate each rotor's RPM (adds per-rotor columns).
    #[arg(long)]
    pub per_rotor: bool,
    /// Rotors per drone for --per-rotor.
    #[arg(long, default_value_t = 4)]
    pub rotors: u32,
    /// Percentile of active-pixel counts for the propeller threshold.
    #[arg(long, default_value_t = 70)]
    pub percentile: u32,
    #[command(flatten)]
    pub file: super::EventFileArgs,
}

pub fn run(args: RpmArgs, g: &GlobalOpts) -> Result<()> {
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
    let (mut source, boxes_path, events_path) = match (&args.sequence, &args.events, &args.boxes) {
        (Some(dir), _, _) => {
            let seq = Sequence::open(dir, AnnotationFile::Coordinates)?;
            let source = seq.open_events(&args.file.open_options())?.ok_or_else(|| {
                Error::read(
                    dir.join("Event"),
                    std::io::Error::new(std::io::ErrorKind::NotFound, "no events.hdf5 or events.raw: no RPM without events"),
                )
            })?;
            (source, seq.annotations.clone(), seq.events.clone().unwrap_or_default())
        }
        (None, Some(e), Some(b)) => (crate::formats::open(e, &args.file.open_options())?, b.clone(), e.clone()),
        _ => return Err(Error::Usage("give --events FILE --boxes FILE, or --sequence DIR".into())),
    };
    let annotations = annotations::read(&boxes_path, ParseOptions::default())?;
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
    let (rows, stats) = estimate_sequence_on(&stages, source.as_mut(), &annotations, &cfg, args.rpm_method, &mut on_progress)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    super::warn_if_damaged(source.as_ref(), &events_path, g.quiet);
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
    let columns = Columns {
        method: args.rpm_method,
        rotors: args.per_rotor.then_some(args.rotors),
    };
    if args.out == "-" {
        let stdout = std::io::stdout();
        let mut lock = stdout.lock();
        write_csv(&mut lock, &rows, &columns).map_err(|e| Error::write("<stdout>", e))
    } else {
        let path = PathBuf::from(&args.out);
        let file = std::fs::File::create(&path).map_err(|e| Error::write(&path, e))?;
        let mut w = std::io::BufWriter::new(file);
        write_csv(&mut w, &rows, &columns).map_err(|e| Error::write(&path, e))?;
        w.flush().map_err(|e| Error::write(&path, e))
    }
}

