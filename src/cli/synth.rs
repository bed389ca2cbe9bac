//! `rotorcast synth`: write a synthetic FRED-layout dataset with ground truth.

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::events::Geometry;
use crate::synth::limits::{MAX_LAMPS, MAX_MOVERS};
use crate::synth::{write_dataset_with_progress, DatasetConfig, DroneClass, MotionKind};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Output folder (created): `<out>/<id>/Event/events.raw`, `coordinates.txt`, truth CSVs.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of sequences.
    #[arg(long, default_value_t = 4)]
    pub sequences: usize,
    /// Seed of the scenes: the same seed and options give byte-identical files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seconds per sequence.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Drones per sequence: `N` or a range `A-B` drawn per sequence.
    #[arg(long, default_value = "1-2")]
    pub drones: String,
    /// Blades per rotor for all drones (default: per class; FPV cineape20 has 3).
    #[arg(long)]
    pub blades: Option<u32>,
    /// Rotors per drone.
    #[arg(long, default_value_t = 4)]
    pub rotors: u32,
    /// Drone classes to draw from, comma-separated FRED names or aliases
    /// (mini2, mini3, tello, cineape20, air75); default all.
    #[arg(long, value_delimiter = ',')]
    pub classes: Vec<String>,
    /// Box width range in pixels `A-B` (default: per class).
    #[arg(long)]
    pub span: Option<String>,
    /// Sensor size WxH.
    #[arg(long, default_value = "1280x720")]
    pub geometry: String,
    /// Background noise over the whole sensor, events/s.
    #[arg(long, default_value_t = 50_000.0)]
    pub noise_rate: f64,
    /// Event-rate controller cap, events/s (as a camera's ERC: events dropped above it).
    #[arg(long)]
    pub max_rate: Option<f64>,
    /// Hot pixels on the sensor.
    #[arg(long, default_value_t = 16)]
    pub hot_pixels: usize,
    /// Rate of each hot pixel, events/s: `R` or a range `A-B` drawn per pixel.
    #[arg(long, default_value = "100-1000")]
    pub hot_rate: String,
    /// Flickering lamps per sequence (100 or 120 Hz mains flicker, discs of 3–40 px radius,
    /// placed clear of the drones): `N` or a range `A-B`. Truth in `distractors.csv`.
    #[arg(long, default_value = "0")]
    pub lamps: String,
    /// Moving objects with no rotor per sequence (gliding birds, swinging branches): `N` or
    /// `A-B`. Truth in `distractors.csv`.
    #[arg(long, default_value = "0")]
    pub movers: String,
    /// Some drones start beyond the sensor's edge and fly in, or fly out and stay out (the
    /// first drone always does); annotations and truth then skip the frames it is out of view.
    #[arg(long)]
    pub enter_leave: bool,
    /// Probability that an event is lost.
    #[arg(long, default_value_t = 0.05)]
    pub drop: f64,
    /// Timestamp jitter (1 σ), µs.
    #[arg(long, default_value_t = 15.0)]
    pub jitter_us: f64,
    /// Refractory period, µs.
    #[arg(long, default_value_t = 5)]
    pub refractory_us: i64,
    /// Contrast threshold (log intensity).
    #[arg(long, default_value_t = 0.6)]
    pub threshold: f64,
    /// Drones hover in place at constant RPM (for checking estimators).
    #[arg(long)]
    pub steady: bool,
    /// Fraction of sequences in the test split.
    #[arg(long, default_value_t = 0.25)]
    pub test_fraction: f64,
}

fn parse_range<T: std::str::FromStr + Copy>(s: &str, what: &str) -> Result<(T, T)> {
    let bad = || Error::Usage(format!("--{what} {s:?}: expected N or A-B"));
    let parse = |v: &str| v.trim().parse::<T>().map_err(|_| bad());
    match s.split_once('-') {
        Some((a, b)) => Ok((parse(a)?, parse(b)?)),
        None => {
            let v = parse(s)?;
            Ok((v, v))
        }
    }
}

/// Build the dataset configuration from the arguments (shared with `demo`-like callers).
pub fn config(a: &SynthArgs) -> Result<DatasetConfig> {
    let mut cfg =
        DatasetConfig { sequences: a.sequences, seed: a.seed, ..DatasetConfig::default() };
    cfg.drones = parse_range(&a.drones, "drones")?;
    cfg.lamps = parse_range(&a.lamps, "lamps")?;
    cfg.movers = parse_range(&a.movers, "movers")?;
    for (flag, (lo, hi), max) in
        [("lamps", cfg.lamps, MAX_LAMPS), ("movers", cfg.movers, MAX_MOVERS)]
    {
        if lo > hi || hi > max {
            return Err(Error::Usage(format!("--{flag} {lo}-{hi}: need min ≤ max ≤ {max}")));
        }
    }
    let hot_rate = parse_range::<f64>(&a.hot_rate, "hot-rate")?;
    if !(hot_rate.0 >= 0.0 && hot_rate.0 <= hot_rate.1 && hot_rate.1.is_finite()) {
        return Err(Error::Usage(format!(
            "--hot-rate {:?}: need 0 ≤ min ≤ max events/s",
            a.hot_rate
        )));
    }
    if a.enter_leave && a.steady {
        return Err(Error::Usage(
            "--enter-leave and --steady: drones that enter or leave the view cannot hover in place"
                .into(),
        ));
    }
    cfg.test_fraction = a.test_fraction;
    let s = &mut cfg.scene;
    let (w, h) = a
        .geometry
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
        .ok_or_else(|| Error::Usage(format!("--geometry {:?}: expected WxH", a.geometry)))?;
    s.geometry = Geometry { width: w, height: h };
    s.duration_s = a.duration;
    s.blades = a.blades;
    s.rotors = a.rotors;
    s.classes = a
        .classes
        .iter()
        .map(|c| {
            DroneClass::from_name(c)
                .ok_or_else(|| Error::Usage(format!("--classes: unknown class {c:?}")))
        })
        .collect::<Result<_>>()?;
    s.span_px = a.span.as_deref().map(|v| parse_range::<f64>(v, "span")).transpose()?;
    s.motion = if a.steady { MotionKind::Steady } else { MotionKind::Manoeuvre };
    let se = &mut s.sensor;
    se.noise_rate = a.noise_rate;
    se.max_rate = a.max_rate;
    se.hot_pixels = a.hot_pixels;
    se.hot_rate = hot_rate;
    s.enter_leave = a.enter_leave;
    se.drop_prob = a.drop;
    se.jitter_us = a.jitter_us;
    se.refractory_us = a.refractory_us;
    se.threshold = a.threshold;
    cfg.validate()?;
    Ok(cfg)
}

pub fn run(args: SynthArgs, g: &GlobalOpts) -> Result<()> {
    super::ensure_new_or_empty(&args.out)?;
    let cfg = config(&args)?;
    let total_us = (cfg.sequences as f64 * cfg.scene.duration_s * 1e6) as u64;
    let bar = if g.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(total_us / 1000);
        let t =
            "synth [{bar:40}] {pos}/{len} ms simulated, {per_sec}, {elapsed} elapsed, ETA {eta}";
        if let Ok(style) = indicatif::ProgressStyle::with_template(t) {
            b.set_style(style.progress_chars("=> "));
        }
        // Redrawn even between updates, so that a slow stretch never looks like a hang.
        b.enable_steady_tick(std::time::Duration::from_millis(250));
        b
    };
    let start = Instant::now();
    let summary = write_dataset_with_progress(&args.out, &cfg, &|us| bar.inc((us / 1000) as u64))?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    if !g.quiet {
        for s in &summary.sequences {
            let distractors = if s.lamps + s.movers > 0 {
                format!(", {} lamp(s), {} mover(s)", s.lamps, s.movers)
            } else {
                String::new()
            };
            eprintln!(
                "sequence {}: {} drone(s) ({}){distractors}, {:.1} s, {} events ({:.2} M ev/s), {} boxes",
                s.id, s.drones, s.classes.join(", "), s.duration_s, s.stats.events, s.rate / 1e6, s.boxes
            );
        }
        let ev = summary.events();
        eprintln!(
            "wrote {} sequences ({} train, {} test) to {} in {secs:.2} s: {ev} events, {:.1} M ev/s generated",
            summary.sequences.len(),
            summary.train.len(),
            summary.test.len(),
            summary.root.display(),
            ev as f64 / secs / 1e6
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        a: SynthArgs,
    }

    #[test]
    fn documented_demo_command_builds_the_demo_preset() {
        let w = Wrap::parse_from(
            "x --out D --sequences 4 --duration 8 --classes mini2,mini3,tello,air75 --drones 1-2 --span 24-40 --seed 0"
                .split(' '),
        );
        let got = serde_json::to_string(&config(&w.a).unwrap()).unwrap();
        let want = serde_json::to_string(&DatasetConfig::demo(0)).unwrap();
        assert_eq!(got, want);
    }
}
