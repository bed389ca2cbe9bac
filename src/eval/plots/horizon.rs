//! Mean displacement error at each step of the 0.8 s horizon, one line per method with its own
//! marker and dash so that overlapping methods stay distinguishable; methods whose curves
//! coincide are named in a note.

use crate::eval::Evaluation;
use crate::track::{DT_S, HORIZONS};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{colour, e2s};

/// A method's curve: its index in the run's list, its name, (seconds ahead, mean error).
type Curve<'a> = (usize, &'a str, Vec<(f64, f64)>);

pub fn draw<DB: DrawingBackend>(ev: &Evaluation, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
    root.fill(&WHITE).map_err(e2s)?;
    let (root, foot) = root.split_vertically(root.dim_in_pixel().1 - 30);
    let hi = HORIZONS.len() - 1;
    let h = HORIZONS[hi];
    let curves: Vec<Curve> = ev
        .methods
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let hs = m.shared.as_ref().unwrap_or(&m.horizons);
            let pts = hs[hi].step_mean.iter().enumerate().filter(|(_, v)| v.is_finite()).map(|(s, v)| ((s + 1) as f64 * DT_S, *v)).collect();
            (i, m.method.name(), pts)
        })
        .collect();
    let ymax = curves.iter().flat_map(|c| c.2.iter().map(|p| p.1)).fold(1.0, f64::max) * 1.05;
    let shared = ev.methods.iter().any(|m| m.shared.is_some());
    let caption = format!("Mean displacement error vs time ahead ({}{})", ev.split, if shared { ", windows all methods share" } else { "" });
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..(h as f64 * DT_S * 1.02), 0f64..ymax)
        .map_err(e2s)?;
    chart.configure_mesh().x_desc("seconds ahead").y_desc("mean error (px)").label_style(("sans-serif", 14)).draw().map_err(e2s)?;
    for (i, name, pts) in &curves {
        if pts.is_empty() {
            continue;
        }
        let c = colour(*i);
        let style = c.stroke_width(2);
        // Dash lengths differ per method; markers differ by shape and by which steps carry them.
        let dash = 4 + 3 * (*i as u32 % 4);
        chart.draw_series(DashedLineSeries::new(pts.iter().copied(), dash, if *i == 0 { 0 } else { 4 }, style)).map_err(e2s)?;
        let marked = pts.iter().copied().skip(*i % 3).step_by(3);
        let label_series = match i % 3 {
            0 => chart.draw_series(marked.map(|p| Circle::new(p, 4, c.filled()))).map_err(e2s)?,
            1 => chart.draw_series(marked.map(|p| TriangleMarker::new(p, 5, c.filled()))).map_err(e2s)?,
            _ => chart.draw_series(marked.map(|p| Cross::new(p, 4, c.stroke_width(2)))).map_err(e2s)?,
        };
        let shape = i % 3;
        label_series.label(*name).legend(move |(x, y)| {
            let el: DynElement<_, _> = match shape {
                0 => Circle::new((x + 10, y), 4, c.filled()).into_dyn(),
                1 => TriangleMarker::new((x + 10, y), 5, c.filled()).into_dyn(),
                _ => Cross::new((x + 10, y), 4, c.stroke_width(2)).into_dyn(),
            };
            EmptyElement::at((0, 0)) + PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)) + el
        });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    let same = coinciding(&curves);
    if !same.is_empty() {
        let note = format!("Curves within 0.5 % of each other overlap: {}", same.join("; "));
        foot.draw(&Text::new(note, (80, 5), ("sans-serif", 15))).map_err(e2s)?;
    }
    Ok(())
}

/// Groups of methods whose curves agree within 0.5 % at every step.
fn coinciding(curves: &[Curve]) -> Vec<String> {
    let mut out = Vec::new();
    let mut used = vec![false; curves.len()];
    for a in 0..curves.len() {
        if used[a] || curves[a].2.is_empty() {
            continue;
        }
        let mut group = vec![curves[a].1];
        for b in a + 1..curves.len() {
            let close = curves[a].2.len() == curves[b].2.len()
                && curves[a].2.iter().zip(&curves[b].2).all(|(p, q)| (p.1 - q.1).abs() <= 0.005 * p.1.abs().max(q.1.abs()).max(1e-9));
            if close && !used[b] {
                used[b] = true;
                group.push(curves[b].1);
            }
        }
        if group.len() > 1 {
            out.push(group.join(" = "));
        }
    }
    out
}
