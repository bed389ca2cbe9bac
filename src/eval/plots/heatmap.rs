//! One RPM job as the paper's Figure 3: the frequency map `F` over the box with its colour bar,
//! the propeller mask (`F ≥ τ`, its colours explained under it) with the rotor centres when they
//! were estimated, and the period histogram `H` with its peak and the RPM. Images have square
//! pixels; sequence, track and frame are in the title and the file name.

use crate::error::Result;
use crate::eval::output_path::Staged;
use crate::rpm::RpmEstimate;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

use super::style::{axes, colour_bar, image_chart, ImageAxes, Mark, Shape};
use super::{e2s, figure};
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Stage the figure of a job that was run with `keep_plots` (others have nothing to draw).
/// `id` names the sequence (its folder).
pub fn stage(
    set: &mut Staged,
    dir: &Path,
    id: &str,
    job: &RpmEstimate,
    paths: &mut Vec<PathBuf>,
) -> Result<bool> {
    if job.plot.is_none() {
        return Ok(false);
    }
    let stem = format!("heatmap_{id}_t{}_k{}", job.track_id, job.k);
    figure!(set, dir, stem, (1750, 620), paths, |root| draw(id, job, &root));
    Ok(true)
}

/// Black → red → yellow → white on `v ∈ [0, 1]`.
fn heat(v: f64) -> RGBColor {
    let v = v.clamp(0.0, 1.0);
    let r = (v * 3.0).min(1.0);
    let g = (v * 3.0 - 1.0).clamp(0.0, 1.0);
    let b = (v * 3.0 - 2.0).clamp(0.0, 1.0);
    RGBColor((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8)
}

/// The heatmap panels' axes: label areas, margin and fonts.
const HEATMAP_AXES: ImageAxes =
    ImageAxes { y_label: 55, x_label: 45, pad: 8, tick_font: 13, desc_font: 14 };

/// Mask colours: propeller (`F ≥ τ`), active below τ, no event.
const PROPELLER: RGBColor = RGBColor(30, 30, 30);
const BELOW: RGBColor = RGBColor(200, 200, 200);
const CENTRE: RGBColor = RGBColor(0, 200, 120);

/// One row of swatches with their meaning, left to right.
fn swatches<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[(Option<RGBColor>, String)],
) -> Result<(), String> {
    let font =
        TextStyle::from(("sans-serif", 14).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    let (mut x, y) = (10, 14);
    for (c, label) in items {
        match c {
            Some(c) => {
                area.draw(&Rectangle::new([(x, y - 7), (x + 14, y + 7)], c.filled()))
                    .map_err(e2s)?;
                area.draw(&Rectangle::new([(x, y - 7), (x + 14, y + 7)], BLACK.stroke_width(1)))
                    .map_err(e2s)?;
            }
            None => area.draw(&Mark::shape((x + 7, y), CENTRE, Shape::Cross, 8)).map_err(e2s)?,
        }
        area.draw_text(label, &font, (x + 20, y)).map_err(e2s)?;
        x += 20 + area.estimate_text_size(label, &font).map_err(e2s)?.0 as i32 + 16;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    id: &str,
    job: &RpmEstimate,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let Some(p) = &job.plot else { return Ok(()) };
    root.fill(&WHITE).map_err(e2s)?;
    let rpm = job.rpm.map_or("no estimate".to_string(), |r| format!("{r:.0} RPM"));
    let title = format!(
        "Sequence {id}, track {}, frame {} (t = {:.3} s): {rpm}, {} samples, {} blades",
        job.track_id, job.k, job.time_s, job.samples, job.blades
    );
    let root = root.titled(&title, ("sans-serif", 22)).map_err(e2s)?;
    let w = root.dim_in_pixel().0;
    let (map_panel, rest) = root.split_horizontally(w * 36 / 100);
    let (mask_panel, hist_panel) = rest.split_horizontally(w * 32 / 100);
    let (x0, y0) = (p.x0 as f64, p.y0 as f64);
    let (x1, y1) = (x0 + p.width as f64, y0 + p.height as f64);
    let max = p.freq_map.iter().copied().max().unwrap_or(0).max(1) as f64;
    let tau = job.threshold.tau;
    let cell = |i: usize| (x0 + (i as u32 % p.width) as f64, y0 + (i as u32 / p.width) as f64);

    let map_panel = map_panel
        .titled("Frequency map F (events per pixel in the 100 ms window)", ("sans-serif", 15))
        .map_err(e2s)?;
    let (image, bar) = map_panel.split_horizontally(map_panel.dim_in_pixel().0 - 110);
    let mut chart = image_chart(&image, (x0, y0, x1, y1), &HEATMAP_AXES)?;
    chart
        .draw_series(p.freq_map.iter().enumerate().map(|(i, &f)| {
            let (px, py) = cell(i);
            Rectangle::new([(px, py), (px + 1.0, py + 1.0)], heat(f as f64 / max).filled())
        }))
        .map_err(e2s)?;
    let (bar, _) = bar.split_vertically(bar.dim_in_pixel().1 - 45);
    colour_bar(&bar, max, "F (events / px)", heat, 13)?;

    let with_rotors = !job.rotors.is_empty();
    let caption = format!(
        "Propeller mask F ≥ τ = {tau}: {} of {} active px{}",
        job.threshold.propeller,
        job.threshold.active,
        if with_rotors { ", rotor centres" } else { "" }
    );
    let mask_panel = mask_panel.titled(&caption, ("sans-serif", 15)).map_err(e2s)?;
    // Room on the left between the colour bar's axis name and this panel's.
    let (image, key) =
        mask_panel.margin(0, 0, 30, 0).split_vertically(mask_panel.dim_in_pixel().1 - 30);
    let mut chart = image_chart(&image, (x0, y0, x1, y1), &HEATMAP_AXES)?;
    chart
        .draw_series(p.freq_map.iter().enumerate().filter(|(_, &f)| f > 0).map(|(i, &f)| {
            let (px, py) = cell(i);
            let c = if job.threshold.is_propeller(f) { PROPELLER } else { BELOW };
            Rectangle::new([(px, py), (px + 1.0, py + 1.0)], c.filled())
        }))
        .map_err(e2s)?;
    for (ri, r) in job.rotors.iter().enumerate() {
        chart.draw_series([Mark::shape((r.cx, r.cy), CENTRE, Shape::Cross, 9)]).map_err(e2s)?;
        chart
            .draw_series([Text::new(
                format!("R{}", ri + 1),
                (r.cx + 1.5, r.cy - 1.5),
                ("sans-serif", 16).into_font().color(&RGBColor(230, 0, 0)),
            )])
            .map_err(e2s)?;
    }
    let mut items = vec![
        (Some(PROPELLER), format!("propeller (F ≥ {tau})")),
        (Some(BELOW), format!("active, F < {tau}")),
        (Some(WHITE), "no event".to_string()),
    ];
    if with_rotors {
        items.push((None, "rotor centre".to_string()));
    }
    swatches(&key, &items)?;

    let hist = &p.hist;
    let hmax = hist.iter().copied().max().unwrap_or(0).max(1) as f64;
    // Up to the last bin holding 1 % of the peak's count (and past the peak): the rest is empty.
    let last = hist
        .iter()
        .rposition(|&c| c as f64 >= 0.01 * hmax)
        .unwrap_or(hist.len() - 1)
        .max(job.peak_bin.unwrap_or(0) as usize);
    let xmax = ((last + 1) as f64 * 0.1 * 1.5).min(hist.len() as f64 * 0.1);
    let mut chart = ChartBuilder::on(&hist_panel)
        .caption("Histogram H of ON→ON intervals (100 µs bins)", ("sans-serif", 15))
        .margin(8)
        .margin_bottom(38)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..xmax, 0f64..hmax * 1.1)
        .map_err(e2s)?;
    axes(&mut chart, "ON→ON interval (ms)", "intervals per bin", 13)?;
    chart
        .draw_series(hist.iter().enumerate().filter(|(_, &c)| c > 0).map(|(b, &c)| {
            Rectangle::new(
                [(b as f64 * 0.1, 0.0), ((b + 1) as f64 * 0.1, c as f64)],
                RGBColor(0, 114, 178).filled(),
            )
        }))
        .map_err(e2s)?;
    if let Some(b) = job.peak_bin {
        let x = (b as f64 + 0.5) * 0.1;
        chart
            .draw_series([PathElement::new(vec![(x, 0.0), (x, hmax * 1.05)], RED.stroke_width(2))])
            .map_err(e2s)?;
        chart
            .draw_series([Text::new(
                format!("peak b* = {b}: T = {:.2} ms", x),
                (x + xmax * 0.02, hmax * 1.02),
                ("sans-serif", 14).into_font().color(&RED),
            )])
            .map_err(e2s)?;
    }
    // The rotor list on the side of the panel away from the peak.
    let peak_x = job.peak_bin.map_or(0.0, |b| (b as f64 + 0.5) * 0.1);
    let list_x = if peak_x > xmax / 2.0 { xmax * 0.04 } else { xmax * 0.62 };
    for (ri, r) in job.rotors.iter().enumerate() {
        let v = r.rpm.map_or("no estimate".to_string(), |v| format!("{v:.0} RPM"));
        chart
            .draw_series([Text::new(
                format!("R{}: {v}", ri + 1),
                (list_x, hmax * (0.9 - 0.07 * ri as f64)),
                ("sans-serif", 14),
            )])
            .map_err(e2s)?;
    }
    Ok(())
}
