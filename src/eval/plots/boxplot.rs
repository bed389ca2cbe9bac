//! Per-sequence ADE/FDE per method and horizon, as the paper's boxplots: one panel per error and
//! horizon; box q1–q3, line at the median, whiskers to the smallest and largest per-sequence
//! mean (no point is called an outlier), n sequences under each box.

use crate::eval::report::horizon_label;
use crate::eval::Evaluation;
use crate::track::HORIZONS;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{colour, e2s};

pub fn draw<DB: DrawingBackend>(ev: &Evaluation, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
    root.fill(&WHITE).map_err(e2s)?;
    let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 - 40);
    let rule = "Box: quartiles of the per-sequence means; line: median; whiskers: min and max; n: sequences with windows";
    bottom.draw(&Text::new(rule, (20, 10), ("sans-serif", 16).into_font().color(&BLACK))).map_err(e2s)?;
    let panels = top.split_evenly((2, 2));
    let n = ev.methods.len();
    let names: Vec<&str> = ev.methods.iter().map(|m| m.method.name()).collect();
    for (pi, panel) in panels.iter().enumerate() {
        let (fde, hi) = (pi / 2 == 1, pi % 2);
        let qs: Vec<_> = ev.methods.iter().map(|m| if fde { m.horizons[hi].fde_per_sequence } else { m.horizons[hi].ade_per_sequence }).collect();
        let ymax = qs.iter().flatten().map(|q| q.max).fold(1.0, f64::max) * 1.12;
        let title = format!("{} at {} s, per-sequence means (px)", if fde { "FDE" } else { "ADE" }, horizon_label(HORIZONS[hi]));
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..ymax)
            .map_err(e2s)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| names.get(x.round() as usize).map_or(String::new(), |s| s.to_string()))
            .y_desc("px")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(e2s)?;
        for (i, q) in qs.iter().enumerate() {
            let x = i as f64;
            let c = colour(i);
            let sequences = ev.methods[i].horizons[hi].sequences;
            let Some(q) = q else {
                chart.draw_series([Text::new("n/a", (x - 0.12, ymax * 0.05), ("sans-serif", 14))]).map_err(e2s)?;
                continue;
            };
            chart.draw_series([Rectangle::new([(x - 0.3, q.q1), (x + 0.3, q.q3)], c.mix(0.35).filled())]).map_err(e2s)?;
            chart.draw_series([Rectangle::new([(x - 0.3, q.q1), (x + 0.3, q.q3)], c.stroke_width(2))]).map_err(e2s)?;
            for seg in [
                vec![(x - 0.3, q.median), (x + 0.3, q.median)],
                vec![(x, q.min), (x, q.q1)],
                vec![(x, q.q3), (x, q.max)],
                vec![(x - 0.15, q.min), (x + 0.15, q.min)],
                vec![(x - 0.15, q.max), (x + 0.15, q.max)],
            ] {
                chart.draw_series([PathElement::new(seg, c.stroke_width(2))]).map_err(e2s)?;
            }
            chart
                .draw_series([Text::new(format!("n={sequences}"), (x - 0.15, q.max + ymax * 0.03), ("sans-serif", 13))])
                .map_err(e2s)?;
        }
    }
    Ok(())
}
