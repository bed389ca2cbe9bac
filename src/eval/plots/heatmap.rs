//! One RPM job as the paper's Figure 3: the frequency map `F` over the box, the propeller mask
//! (`F ≥ τ`) with the rotor centres, and the period histogram `H` with its peak and the RPM.

use crate::error::Result;
use crate::eval::output::Staged;
use crate::rpm::RpmEstimate;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

use super::{e2s, figure};

/// Stage the figure of a job that was run with `keep_plots` (others have nothing to draw).
pub fn stage(set: &mut Staged, dir: &Path, job: &RpmEstimate, paths: &mut Vec<PathBuf>) -> Result<bool> {
    if job.plot.is_none() {
        return Ok(false);
    }
    let stem = format!("heatmap_t{}_k{}", job.track_id, job.k);
    figure!(set, dir, stem, (1500, 520), paths, |root| draw(job, &root));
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

fn draw<DB: DrawingBackend>(job: &RpmEstimate, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
    let Some(p) = &job.plot else { return Ok(()) };
    root.fill(&WHITE).map_err(e2s)?;
    let rpm = job.rpm.map_or("no estimate".to_string(), |r| format!("{r:.0} RPM"));
    let title = format!("Track {}, frame {} (t = {:.3} s): {rpm}, {} samples, {} blades", job.track_id, job.k, job.time_s, job.samples, job.blades);
    let root = root.titled(&title, ("sans-serif", 22)).map_err(e2s)?;
    let panels = root.split_evenly((1, 3));
    let (x0, y0) = (p.x0 as f64, p.y0 as f64);
    let (x1, y1) = (x0 + p.width as f64, y0 + p.height as f64);
    let max = p.freq_map.iter().copied().max().unwrap_or(0).max(1) as f64;
    let tau = job.threshold.tau;
    for (pi, panel) in panels.iter().take(2).enumerate() {
        let caption = if pi == 0 {
            format!("Frequency map F: events per pixel in 100 ms (black 0, white {max:.0})")
        } else {
            format!("Propeller mask F ≥ τ = {tau} ({} of {} active px), rotor centres", job.threshold.propeller, job.threshold.active)
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(x0..x1, y1..y0)
            .map_err(e2s)?;
        chart.configure_mesh().disable_mesh().label_style(("sans-serif", 12)).draw().map_err(e2s)?;
        let cells = p.freq_map.iter().enumerate().map(|(i, &f)| {
            let (px, py) = (x0 + (i as u32 % p.width) as f64, y0 + (i as u32 / p.width) as f64);
            let c = if pi == 0 {
                heat(f as f64 / max)
            } else if f > 0 && job.threshold.is_propeller(f) {
                RGBColor(30, 30, 30)
            } else if f > 0 {
                RGBColor(200, 200, 200)
            } else {
                WHITE
            };
            Rectangle::new([(px, py), (px + 1.0, py + 1.0)], c.filled())
        });
        chart.draw_series(cells).map_err(e2s)?;
        if pi == 1 {
            for (ri, r) in job.rotors.iter().enumerate() {
                chart.draw_series([Cross::new((r.cx, r.cy), 9, RGBColor(0, 200, 120).stroke_width(4))]).map_err(e2s)?;
                chart
                    .draw_series([Text::new(format!("R{}", ri + 1), (r.cx + 1.5, r.cy - 1.5), ("sans-serif", 16).into_font().color(&RGBColor(230, 0, 0)))])
                    .map_err(e2s)?;
            }
        }
    }
    let hist = &p.hist;
    let hmax = hist.iter().copied().max().unwrap_or(0).max(1) as f64;
    // Up to the last bin holding 1 % of the peak's count (and past the peak): the rest is empty.
    let last = hist.iter().rposition(|&c| c as f64 >= 0.01 * hmax).unwrap_or(hist.len() - 1).max(job.peak_bin.unwrap_or(0) as usize);
    let xmax = ((last + 1) as f64 * 0.1 * 1.5).min(hist.len() as f64 * 0.1);
    let mut chart = ChartBuilder::on(&panels[2])
        .caption("Histogram H of ON→ON intervals (100 µs bins)", ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..xmax, 0f64..hmax * 1.1)
        .map_err(e2s)?;
    chart.configure_mesh().x_desc("interval (ms)").y_desc("count").label_style(("sans-serif", 12)).draw().map_err(e2s)?;
    chart
        .draw_series(hist.iter().enumerate().filter(|(_, &c)| c > 0).map(|(b, &c)| Rectangle::new([(b as f64 * 0.1, 0.0), ((b + 1) as f64 * 0.1, c as f64)], RGBColor(0, 114, 178).filled())))
        .map_err(e2s)?;
    if let Some(b) = job.peak_bin {
        let x = (b as f64 + 0.5) * 0.1;
        chart.draw_series([PathElement::new(vec![(x, 0.0), (x, hmax * 1.05)], RED.stroke_width(2))]).map_err(e2s)?;
        chart.draw_series([Text::new(format!("peak b* = {b}: T = {:.2} ms", x), (x + xmax * 0.02, hmax * 1.02), ("sans-serif", 14).into_font().color(&RED))]).map_err(e2s)?;
    }
    // The rotor list on the side of the panel away from the peak.
    let peak_x = job.peak_bin.map_or(0.0, |b| (b as f64 + 0.5) * 0.1);
    let list_x = if peak_x > xmax / 2.0 { xmax * 0.04 } else { xmax * 0.62 };
    for (ri, r) in job.rotors.iter().enumerate() {
        let v = r.rpm.map_or("no estimate".to_string(), |v| format!("{v:.0} RPM"));
        chart
            .draw_series([Text::new(format!("R{}: {v}", ri + 1), (list_x, hmax * (0.9 - 0.07 * ri as f64)), ("sans-serif", 14))])
            .map_err(e2s)?;
    }
    Ok(())
}
