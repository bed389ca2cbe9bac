//! The figures, each as PNG and SVG (plotters, with a built-in font so text renders on any
//! machine): per-sequence ADE/FDE boxplots, error versus horizon, trajectory overlays on the
//! event frame, a job's frequency heatmap with its propeller mask (and rotor centres when they
//! were estimated), RPM over time per track with the ground truth of synthetic data, and the
//! frame of event-only detection (`detect --plots`). Every
//! method has one style (colour, marker, dash: [`style`]) in all of them. Files are staged and
//! renamed into place with the run's other outputs.

use crate::error::{Error, Result};
use crate::eval::output_path::Staged;
use crate::eval::Evaluation;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

mod boxplot;
pub mod detections;
pub mod heatmap;
mod horizon;
pub mod overlay;
pub mod rpm_series;
pub mod style;

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/DejaVu-LICENSE.txt`), built in so that
/// text renders the same on every machine, with or without system fonts.
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Register the built-in font as `sans-serif` (once per process).
pub fn register_font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    ok.then_some(())
        .ok_or_else(|| Error::Runtime("the built-in plot font could not be loaded".into()))
}

/// Plotters' errors as text (the caller names the file).
pub fn e2s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Stage `<stem>.svg` and `<stem>.png` drawn by the same generic function.
macro_rules! figure {
    ($set:expr, $dir:expr, $stem:expr, $size:expr, $paths:expr, |$root:ident| $body:expr) => {{
        let svg = $dir.join(format!("{}.svg", $stem));
        $set.add_by_path(&svg, |p| {
            let $root = plotters::prelude::SVGBackend::new(p, $size).into_drawing_area();
            $body?;
            $root.present().map_err(crate::eval::plots::e2s)
        })?;
        let png = $dir.join(format!("{}.png", $stem));
        $set.add_by_path(&png, |p| {
            let $root = plotters::prelude::BitMapBackend::new(p, $size).into_drawing_area();
            $body?;
            $root.present().map_err(crate::eval::plots::e2s)
        })?;
        $paths.push(png);
        $paths.push(svg);
    }};
}
pub(crate) use figure;

/// Writes the evaluation's figures into `dir` (created if missing).
pub fn write_plots(ev: &Evaluation, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::write(dir, e))?;
    let mut set = Staged::default();
    let paths = stage_plots(ev, dir, &mut set)?;
    set.commit()?;
    Ok(paths)
}

/// Stage the split-level figures (boxplot, error versus horizon) into `set`.
pub fn stage_plots(ev: &Evaluation, dir: &Path, set: &mut Staged) -> Result<Vec<PathBuf>> {
    register_font()?;
    let mut paths = Vec::new();
    figure!(set, dir, "boxplot", (1600, 1000), paths, |root| boxplot::draw(ev, &root));
    figure!(set, dir, "error_vs_horizon", (1200, 680), paths, |root| horizon::draw(ev, &root));
    Ok(paths)
}

/// What the per-sequence figures need beyond the evaluation.
pub struct SequencePlots<'a> {
    pub records: &'a [crate::eval::results_dir::Record],
    pub methods: &'a [crate::track::Method],
    pub config: &'a crate::track::TrackConfig,
    pub open: crate::formats::OpenOptions,
    /// Windows to overlay, `(sequence, track, k)`; empty: a typical window of each of the first
    /// [`DEFAULT_SEQUENCES`] sequences.
    pub windows: &'a [(String, u32, i64)],
}

/// Sequences that get an overlay and an RPM figure when no window is chosen.
pub const DEFAULT_SEQUENCES: usize = 3;

/// Stage trajectory overlays and RPM-over-time figures.
pub fn stage_sequence_plots(
    sp: &SequencePlots,
    dir: &Path,
    set: &mut Staged,
) -> Result<Vec<PathBuf>> {
    register_font()?;
    let mut paths = Vec::new();
    let scored: Vec<&crate::eval::results_dir::Record> =
        sp.records.iter().filter(|r| r.failure.is_none()).collect();
    let chosen: Vec<(&crate::eval::results_dir::Record, (u32, i64))> = if sp.windows.is_empty() {
        scored
            .iter()
            .take(DEFAULT_SEQUENCES)
            .filter_map(|r| overlay::typical_window(r, sp.methods).map(|w| (*r, w)))
            .collect()
    } else {
        let mut v = Vec::new();
        for (id, t, k) in sp.windows {
            let r = scored.iter().find(|r| &r.id == id).ok_or_else(|| {
                Error::Usage(format!("--window {id}:{t}:{k}: sequence {id} has no scored result"))
            })?;
            v.push((*r, (*t, *k)));
        }
        v
    };
    for (r, w) in chosen {
        let which = r
            .input
            .files
            .first()
            .and_then(|f| f.path.file_name())
            .and_then(|n| crate::eval::dataset::annotation_kind(&n.to_string_lossy()).ok())
            .unwrap_or_default();
        match overlay::build(r, which, sp.methods, sp.config, &sp.open, w)? {
            Some(ov) => overlay::stage(set, dir, &ov, &mut paths)?,
            None if !sp.windows.is_empty() => {
                return Err(Error::Usage(format!("--window {}:{}:{}: no such window (track, frame with 4 frames before and 0.8 s after)", r.id, w.0, w.1)))
            }
            None => {}
        }
    }
    for r in scored.iter().filter(|r| !r.rpm.is_empty()).take(DEFAULT_SEQUENCES) {
        let truth = match r.input.files.iter().find(|f| f.path.ends_with("truth_rpm.csv")) {
            Some(f) => Some(crate::eval::rpm_csv::read_truth(&f.path)?),
            None => None,
        };
        rpm_series::stage(set, dir, &r.id, &r.rpm, truth.as_ref(), &mut paths)?;
    }
    Ok(paths)
}
