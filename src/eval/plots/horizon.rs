//! Mean displacement error at each step of the 0.8 s horizon, one line per method with its own
//! colour, marker and dash so that overlapping methods stay distinguishable, the legend beside
//! the data; methods whose curves coincide are named in a note.

use crate::eval::Evaluation;
use crate::track::{DT_S, HORIZONS};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::e2s;
use super::style::{axes, legend, line, method_style, Entry, Mark};

/// A method's curve: its index in the run's list, its name, (seconds ahead, mean error).
type Curve<'a> = (usize, &'a str, Vec<(f64, f64)>);

pub fn draw<DB: DrawingBackend>(
    ev: &Evaluation,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(e2s)?;
    let (w, h_px) = root.dim_in_pixel();
    let (root, foot) = root.split_vertically(h_px - 30);
    // The legend gets its own column right of the data, so that it never covers a curve.
    let (plot, side) = root.split_horizontally(w - LEGEND_W);
    let hi = HORIZONS.len() - 1;
    let h = HORIZONS[hi];
    let curves: Vec<Curve> = ev
        .methods
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let hs = m.shared.as_ref().unwrap_or(&m.horizons);
            let pts = hs[hi]
                .step_mean
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(|(s, v)| ((s + 1) as f64 * DT_S, *v))
                .collect();
            (i, m.method.name(), pts)
        })
        .collect();
    let ymax = curves.iter().flat_map(|c| c.2.iter().map(|p| p.1)).fold(1.0, f64::max) * 1.05;
    let shared = ev.methods.iter().any(|m| m.shared.is_some());
    let caption = format!(
        "Mean displacement error vs time ahead ({}{})",
        ev.split,
        if shared { ", windows all methods share" } else { "" }
    );
    let mut chart = ChartBuilder::on(&plot)
        .caption(caption, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(65)
        .build_cartesian_2d(0f64..(h as f64 * DT_S * 1.02), 0f64..ymax)
        .map_err(e2s)?;
    axes(&mut chart, "time ahead (s)", "mean displacement error (px)", 15)?;
    let mut keys = Vec::new();
    for (i, name, pts) in &curves {
        let st = method_style(ev.methods[*i].method);
        let mut key = Entry::new(Mark::key((0, 0), st, 5, 2), *name);
        if pts.is_empty() {
            key.note = Some("no windows".into());
            keys.push(key);
            continue;
        }
        keys.push(key);
        line(&mut chart, pts, st.colour, st.dash, 2)?;
        // Markers on every third step, offset per method so that coinciding curves still show
        // each method's marker.
        let marked = pts.iter().copied().skip(*i % 3).step_by(3);
        chart.draw_series(marked.map(|p| Mark::new(p, st, 5))).map_err(e2s)?;
    }
    legend(&side, Some("method"), keys, 15)?;
    let same = coinciding(&curves);
    if !same.is_empty() {
        let note = format!("Curves within 0.5 % of each other overlap: {}", same.join("; "));
        foot.draw(&Text::new(note, (80, 5), ("sans-serif", 15))).map_err(e2s)?;
    }
    Ok(())
}

/// Width of the legend column.
const LEGEND_W: u32 = 210;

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
            let close =
                curves[a].2.len() == curves[b].2.len()
                    && curves[a].2.iter().zip(&curves[b].2).all(|(p, q)| {
                        (p.1 - q.1).abs() <= 0.005 * p.1.abs().max(q.1.abs()).max(1e-9)
                    });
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
