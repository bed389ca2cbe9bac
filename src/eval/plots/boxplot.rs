//! Per-sequence ADE/FDE per method and horizon, as the paper's boxplots: one panel per error and
//! horizon; box q1–q3, line at the median, whiskers to the smallest and largest per-sequence
//! mean (no point is called an outlier), n sequences above each box. Method names are wrapped
//! at hyphens to fit under their box, however many methods ran.

use crate::eval::report::horizon_label;
use crate::eval::Evaluation;
use crate::track::HORIZONS;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::e2s;
use super::style::{method_style, tick, wrap, Mark};

/// Names under the boxes: their font and the room for three wrapped lines.
const LABEL_FONT: u32 = 14;
const LABEL_AREA: u32 = 3 * (LABEL_FONT + 3) + 14;

pub fn draw<DB: DrawingBackend>(
    ev: &Evaluation,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(e2s)?;
    let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 - 36);
    let rule = "Box: quartiles of the per-sequence means; line: median; whiskers: min and max; n: sequences with windows";
    bottom
        .draw(&Text::new(rule, (20, 10), ("sans-serif", 16).into_font().color(&BLACK)))
        .map_err(e2s)?;
    let panels = top.split_evenly((2, 2));
    let n = ev.methods.len();
    let names: Vec<&str> = ev.methods.iter().map(|m| m.method.name()).collect();
    for (pi, panel) in panels.iter().enumerate() {
        let (fde, hi) = (pi / 2 == 1, pi % 2);
        let qs: Vec<_> = ev
            .methods
            .iter()
            .map(|m| {
                if fde {
                    m.horizons[hi].fde_per_sequence
                } else {
                    m.horizons[hi].ade_per_sequence
                }
            })
            .collect();
        let ymax = qs.iter().flatten().map(|q| q.max).fold(1.0, f64::max) * 1.12;
        let what = if fde { "FDE" } else { "ADE" };
        let title =
            format!("{what} at {} s ahead, per-sequence means", horizon_label(HORIZONS[hi]));
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(LABEL_AREA)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..ymax)
            .map_err(e2s)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .light_line_style(TRANSPARENT)
            .x_labels(0)
            .y_label_formatter(&tick)
            .y_desc(format!("{what} (px)"))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .draw()
            .map_err(e2s)?;
        // The names under the boxes, wrapped to the distance between two boxes (DejaVu Sans
        // averages about 0.6 em per character).
        let pitch =
            (chart.backend_coord(&(1.0, 0.0)).0 - chart.backend_coord(&(0.0, 0.0)).0).max(1);
        let chars = ((pitch as f64 * 0.92) / (LABEL_FONT as f64 * 0.6)).floor().max(4.0) as usize;
        let centred = TextStyle::from(("sans-serif", LABEL_FONT).into_font())
            .pos(Pos::new(HPos::Center, VPos::Top));
        for (i, name) in names.iter().enumerate() {
            let (bx, by) = chart.backend_coord(&(i as f64, 0.0));
            for (li, l) in wrap(name, chars).iter().enumerate() {
                root.draw_text(l, &centred, (bx, by + 8 + li as i32 * (LABEL_FONT as i32 + 3)))
                    .map_err(e2s)?;
            }
        }
        for (i, q) in qs.iter().enumerate() {
            let x = i as f64;
            let st = method_style(ev.methods[i].method);
            let c = st.colour;
            let sequences = ev.methods[i].horizons[hi].sequences;
            let Some(q) = q else {
                chart
                    .draw_series([Text::new("n/a", (x - 0.12, ymax * 0.05), ("sans-serif", 14))])
                    .map_err(e2s)?;
                continue;
            };
            chart
                .draw_series([Rectangle::new(
                    [(x - 0.3, q.q1), (x + 0.3, q.q3)],
                    c.mix(0.35).filled(),
                )])
                .map_err(e2s)?;
            chart
                .draw_series([Rectangle::new(
                    [(x - 0.3, q.q1), (x + 0.3, q.q3)],
                    c.stroke_width(2),
                )])
                .map_err(e2s)?;
            for seg in [
                vec![(x - 0.3, q.median), (x + 0.3, q.median)],
                vec![(x, q.min), (x, q.q1)],
                vec![(x, q.q3), (x, q.max)],
                vec![(x - 0.15, q.min), (x + 0.15, q.min)],
                vec![(x - 0.15, q.max), (x + 0.15, q.max)],
            ] {
                chart.draw_series([PathElement::new(seg, c.stroke_width(2))]).map_err(e2s)?;
            }
            // The method's marker, as in the other figures.
            chart.draw_series([Mark::new((x, q.median), st, 6)]).map_err(e2s)?;
            chart
                .draw_series([Text::new(
                    format!("n={sequences}"),
                    (x - 0.15, q.max + ymax * 0.03),
                    ("sans-serif", 13),
                )])
                .map_err(e2s)?;
        }
    }
    Ok(())
}
