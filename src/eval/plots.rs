//! SVG plots: per-sequence boxplots of ADE/FDE per method and horizon (the paper's figure), and
//! mean displacement error against forecast step.

use crate::error::{Error, Result};
use crate::eval::report::horizon_label;
use crate::eval::Evaluation;
use crate::track::{DT_S, HORIZONS};
use plotters::prelude::*;
use crate::eval::output::Staged;
use std::path::Path;

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/DejaVu-LICENSE.txt`), built in so that
/// text renders the same on every machine, with or without system fonts.
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Register the built-in font as `sans-serif` (once per process).
pub fn register_font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    ok.then_some(()).ok_or_else(|| Error::Runtime("the built-in plot font could not be loaded".into()))
}

const COLOURS: [RGBColor; 7] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// Writes `boxplot.svg` and `error_vs_horizon.svg` into `dir` (created if missing).
pub fn write_plots(ev: &Evaluation, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::write(dir, e))?;
    let mut set = Staged::default();
    let paths = stage_plots(ev, dir, &mut set)?;
    set.commit()?;
    Ok(paths)
}

/// Stage the figures into `set` (renamed into place with the other outputs).
pub fn stage_plots(ev: &Evaluation, dir: &Path, set: &mut Staged) -> Result<Vec<std::path::PathBuf>> {
    register_font()?;
    let a = dir.join("boxplot.svg");
    set.add_by_path(&a, |p| boxplot(ev, p))?;
    let b = dir.join("error_vs_horizon.svg");
    set.add_by_path(&b, |p| error_vs_step(ev, p))?;
    Ok(vec![a, b])
}

/// Four panels (ADE/FDE × 0.4/0.8 s); per method a box from q1 to q3 with the median and
/// whiskers to min and max of the per-sequence means.
fn boxplot(ev: &Evaluation, path: &Path) -> std::result::Result<(), String> {
    let root = SVGBackend::new(path, (1200, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((2, 2));
    let n = ev.methods.len();
    for (pi, panel) in panels.iter().enumerate() {
        let (fde, hi) = (pi / 2 == 1, pi % 2);
        let qs: Vec<_> = ev
            .methods
            .iter()
            .map(|m| if fde { m.horizons[hi].fde_per_sequence } else { m.horizons[hi].ade_per_sequence })
            .collect();
        let ymax = qs.iter().flatten().map(|q| q.max).fold(1.0, f64::max) * 1.05;
        let title = format!("{} {} s (per-sequence means, px)", if fde { "FDE" } else { "ADE" }, horizon_label(HORIZONS[hi]));
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..ymax)
            .map_err(|e| e.to_string())?;
        let names: Vec<&str> = ev.methods.iter().map(|m| m.method.name()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| names.get(x.round() as usize).map_or(String::new(), |s| s.to_string()))
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, q) in qs.iter().enumerate() {
            let Some(q) = q else { continue };
            let x = i as f64;
            let c = COLOURS[i % COLOURS.len()];
            chart
                .draw_series([Rectangle::new([(x - 0.3, q.q1), (x + 0.3, q.q3)], c.mix(0.3).filled())])
                .map_err(|e| e.to_string())?;
            for seg in [
                vec![(x - 0.3, q.median), (x + 0.3, q.median)],
                vec![(x, q.min), (x, q.q1)],
                vec![(x, q.q3), (x, q.max)],
                vec![(x - 0.15, q.min), (x + 0.15, q.min)],
                vec![(x - 0.15, q.max), (x + 0.15, q.max)],
            ] {
                chart.draw_series([PathElement::new(seg, c.stroke_width(2))]).map_err(|e| e.to_string())?;
            }
        }
    }
    root.present().map_err(|e| e.to_string())
}

/// Mean error at each step h of the 0.8 s horizon, one line per method.
fn error_vs_step(ev: &Evaluation, path: &Path) -> std::result::Result<(), String> {
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let hi = HORIZONS.len() - 1;
    let h = HORIZONS[hi];
    let ymax = ev
        .methods
        .iter()
        .flat_map(|m| m.horizons[hi].step_mean.iter().copied())
        .filter(|v| v.is_finite())
        .fold(1.0, f64::max)
        * 1.05;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("Mean displacement error vs forecast time ({})", ev.split), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..(h as f64 * DT_S), 0f64..ymax)
        .map_err(|e| e.to_string())?;
    chart.configure_mesh().x_desc("seconds ahead").y_desc("px").draw().map_err(|e| e.to_string())?;
    for (i, m) in ev.methods.iter().enumerate() {
        let pts: Vec<(f64, f64)> = m.horizons[hi]
            .step_mean
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(s, v)| ((s + 1) as f64 * DT_S, *v))
            .collect();
        if pts.is_empty() {
            continue;
        }
        let c = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(m.method.name())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}
