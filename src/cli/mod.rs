//! Command-line front end: one file per command (contract in docs/method.md §7).

use crate::error::{Error, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

pub mod align;
pub mod backend;
pub mod bench;
pub mod crossval;
pub mod decode;
pub mod demo;
pub mod detect;
pub mod eval;
pub mod info;
pub mod merge;
pub mod plot;
pub mod progress;
pub mod rpm;
pub mod synth;
pub mod tune;

/// Shown under every command's help.
pub const EXIT_CODES: &str = "Exit codes: 0 success; 1 runtime failure (an output could not be written, a GPU failed or --backend gpu found no adapter); 2 bad usage or bad input (the message names the file and byte offset or line); 3 some sequences failed, the others were scored (eval, merge). A closed stdout (| head) ends quietly with 0.\nMethod, definitions and output schema: docs/method.md in the repository.";

#[derive(Parser, Debug)]
#[command(name = "rotorcast", version, about = "Drone propeller RPM from event cameras, and RPM-modulated Kalman forecasting on FRED", after_help = EXIT_CODES)]
pub struct Cli {
    #[command(flatten)]
    pub global: GlobalOpts,
    #[command(subcommand)]
    pub command: Command,
}

/// Options every command takes.
#[derive(Args, Clone, Debug)]
pub struct GlobalOpts {
    /// Where the RPM stages run (rpm, eval, tune, crossval, demo, bench; other commands ignore
    /// it): `auto` takes a hardware GPU adapter when there is one and the CPU otherwise; `gpu`
    /// takes any adapter (software ones such as lavapipe included) and fails (exit 1) when there
    /// is none; `cpu` never touches the GPU. Same rows on every path.
    #[arg(long, global = true, value_enum, default_value_t = Backend::Auto, help_heading = "Global options")]
    pub backend: Backend,
    /// Worker threads (default: all cores).
    #[arg(long, global = true, help_heading = "Global options")]
    pub threads: Option<usize>,
    /// No progress bars or notes on stderr (warnings about the data are still printed).
    #[arg(long, global = true, help_heading = "Global options")]
    pub quiet: bool,
    /// Event slots per job batch on the GPU (default: sized by the device; a software adapter
    /// keeps 1 048 576). Rows do not depend on it.
    #[arg(long, global = true, value_name = "N", value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1 << 30), help_heading = "Global options")]
    pub batch_events: Option<usize>,
    /// Who takes each job's events from its track's kept events on the GPU path: `device` (a
    /// kept event goes up once per batch and a kernel tests each job's box and span), `host`
    /// (the host takes them as the CPU path does and uploads each job's own), `auto`: `device`
    /// on a hardware adapter, `host` on a software one such as lavapipe, whose kernels run on
    /// the host's own cores. Rows do not depend on it.
    #[arg(long, global = true, value_enum, default_value_t = GpuTake::Auto, help_heading = "Global options")]
    pub gpu_take: GpuTake,
}

/// How event files are opened; shared by every command that reads events.
#[derive(Args, Clone, Debug, Default)]
pub struct EventFileArgs {
    /// Sensor geometry WxH, for files whose header gives none (one that contradicts the header
    /// is an error, exit 2).
    #[arg(long, value_name = "WxH", value_parser = info::geometry_arg)]
    pub geometry: Option<crate::events::Geometry>,
    /// Keep times as encoded (no OpenEB time shift, no `ts_shift_us`).
    #[arg(long)]
    pub no_time_shift: bool,
    /// Subtract this many µs from every event time instead of the default shift (aligns files
    /// whose times do not match the annotations, e.g. HDF5 files, which are read as stored).
    /// At most ±2^40 µs (12.7 days); a shift that puts the first event more than 1 s before 0
    /// is refused when the file is read.
    #[arg(long, value_name = "US", allow_hyphen_values = true,
          value_parser = clap::value_parser!(i64).range(-MAX_TIME_OFFSET_US..=MAX_TIME_OFFSET_US))]
    pub event_time_offset_us: Option<i64>,
    /// Treat signs of damaged data (time jumps, steps back, events outside the sensor,
    /// undefined words) as an error (exit 2) instead of a `warning:` line.
    #[arg(long)]
    pub strict: bool,
}

/// Bound of `--event-time-offset-us`: longer than any recording's clock reading, small enough
/// that shifted times never overflow.
pub const MAX_TIME_OFFSET_US: i64 = 1 << 40;

impl EventFileArgs {
    pub fn open_options(&self) -> crate::formats::OpenOptions {
        crate::formats::OpenOptions {
            time_shift: !self.no_time_shift,
            geometry: self.geometry,
            ts_shift_us: self.event_time_offset_us,
            strict: self.strict,
        }
    }
}

/// A warning about the input data (damage, events outside the sensor, RPM methods left
/// unavailable): printed also with `--quiet`, which hides only progress and notes.
pub fn warn(msg: &str) {
    eprintln!("rotorcast: warning: {msg}");
}

/// Print the one warning line for a source whose data looked damaged (with `--strict` reading
/// already failed).
pub fn warn_if_damaged(src: &dyn crate::events::EventSource, path: &std::path::Path) {
    if let Some(r) = src.damage().filter(|r| r.is_damaged()) {
        warn(&r.warning(path));
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuTake {
    Auto,
    Device,
    Host,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    Auto,
    Gpu,
    Cpu,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Format, geometry, event and trigger counts, time range and event rate of an event file.
    #[command(after_help = EXIT_CODES)]
    Info(info::InfoArgs),
    /// Print events as `t,x,y,p` lines (t in µs after the time shift).
    #[command(after_help = EXIT_CODES)]
    Decode(decode::DecodeArgs),
    /// The --event-time-offset-us that puts an event file on its annotations' clock, from the data.
    #[command(after_help = EXIT_CODES)]
    Align(align::AlignArgs),
    /// RPM per (track, annotated frame) from events and boxes.
    #[command(after_help = EXIT_CODES)]
    Rpm(rpm::RpmArgs),
    /// Score forecasting methods on FRED sequences (ADE/FDE at 0.4 s and 0.8 s).
    #[command(after_help = EXIT_CODES)]
    Eval(eval::EvalArgs),
    /// Combine the results folders of `eval --shard I/N --out DIR` into one evaluation.
    #[command(after_help = EXIT_CODES)]
    Merge(merge::MergeArgs),
    /// Draw the figures of saved results (`eval --out DIR` folders).
    #[command(after_help = EXIT_CODES)]
    Plot(plot::PlotArgs),
    /// Tune filter noise and RPM normalisation on a training split.
    #[command(after_help = EXIT_CODES)]
    Tune(tune::TuneArgs),
    /// Held-out figures: tune on each fold's training sequences, score the held-out ones.
    #[command(after_help = EXIT_CODES)]
    Crossval(crossval::CrossvalArgs),
    /// Drone boxes and track ids from the events alone (no annotations), in the coordinates.txt format.
    #[command(after_help = EXIT_CODES)]
    Detect(detect::DetectArgs),
    /// Score `detect`'s boxes against annotations: precision, recall, F1, IoU, ID switches.
    #[command(after_help = EXIT_CODES)]
    DetectScore(detect::DetectScoreArgs),
    /// Write a synthetic FRED-layout dataset with ground truth.
    #[command(after_help = EXIT_CODES)]
    Synth(synth::SynthArgs),
    /// Generate a small synthetic dataset and run the full evaluation on it.
    #[command(after_help = EXIT_CODES)]
    Demo(demo::DemoArgs),
    /// Throughput of decoding and RPM beside baselines measured in the same run.
    #[command(after_help = EXIT_CODES)]
    Bench(bench::BenchArgs),
}

/// This process's peak resident memory in bytes (Linux `VmHWM`; `None` elsewhere).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 =
        line.trim_start_matches("VmHWM:").trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb * 1024)
}

/// The job builder's memory figures and the process's peak RSS, for the bound in docs/host.md
/// ("Memory bounds"): one `memory:` line on stderr.
pub fn report_memory(command: &str, stats: &crate::rpm::BuildStats, quiet: bool) {
    if quiet {
        return;
    }
    let mb = |b: usize| b as f64 / 1e6;
    let rss =
        peak_rss_bytes().map_or("unknown".to_string(), |b| format!("{:.1} MB", b as f64 / 1e6));
    eprintln!(
        "{command}: memory: track buffers kept at most {} events in {} slots ({:.1} MB) for at most {} live tracks; largest job {} candidates; batches up to {} slots ({:.1} MB); peak RSS {rss}",
        stats.max_track_kept,
        stats.max_track_slots,
        mb(stats.max_track_slots * crate::rpm::jobs::TRACK_SLOT_BYTES),
        stats.max_live_tracks,
        stats.max_job_candidates,
        stats.max_batch_slots,
        mb(stats.max_batch_slots * std::mem::size_of::<crate::rpm::JobEvent>()),
    );
}

/// How the jobs were laid out and what the host copied for them: one `jobs:` line on stderr.
pub fn report_job_layout(command: &str, stats: &crate::rpm::BuildStats, quiet: bool) {
    if quiet {
        return;
    }
    let per_event = |n: u64| n as f64 / stats.events_seen.max(1) as f64;
    eprintln!(
        "{command}: jobs: {} as ranges of their track's kept events (taken by the device), {} taken on the host ({} of them for candidates that step back in time); host copies per file event {:.2} ({:.2} kept events into streams, {:.2} candidate slots)",
        stats.ranged_jobs,
        stats.jobs - stats.ranged_jobs,
        stats.stepped_back_jobs,
        per_event(stats.kept_copied + stats.slots_taken),
        per_event(stats.kept_copied),
        per_event(stats.slots_taken),
    );
}

pub fn run(cli: Cli) -> Result<()> {
    if let Some(n) = cli.global.threads {
        if n == 0 {
            return Err(Error::Usage("--threads must be at least 1".into()));
        }
        // Fails only if a pool was already built, which cannot happen before this point.
        let _ = rayon::ThreadPoolBuilder::new().num_threads(n).build_global();
    }
    let g = &cli.global;
    match cli.command {
        Command::Info(a) => info::run(a, g),
        Command::Decode(a) => decode::run(a, g),
        Command::Align(a) => align::run(a, g),
        Command::Rpm(a) => rpm::run(a, g),
        Command::Eval(a) => eval::run(a, g),
        Command::Merge(a) => merge::run(a, g),
        Command::Plot(a) => plot::run(a, g),
        Command::Tune(a) => tune::run(a, g),
        Command::Crossval(a) => crossval::run(a, g),
        Command::Detect(a) => detect::run(a, g),
        Command::DetectScore(a) => detect::run_score(a, g),
        Command::Synth(a) => synth::run(a, g),
        Command::Demo(a) => demo::run(a, g),
        Command::Bench(a) => bench::run(a, g),
    }
}

/// An output folder for generated datasets must be new or empty, so that generating never
/// overwrites a real dataset's files (sequence folders are named like FRED's).
pub fn ensure_new_or_empty(dir: &std::path::Path) -> Result<()> {
    match std::fs::read_dir(dir) {
        Ok(mut entries) => match entries.next() {
            None => Ok(()),
            Some(_) => Err(Error::Usage(format!("--out {}: folder is not empty", dir.display()))),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(Error::read(dir, e)),
    }
}
