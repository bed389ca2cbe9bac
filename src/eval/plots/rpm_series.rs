//! RPM over time per track: the estimates used by the RPM methods (points) and, on synthetic
//! data, the true mean rotor RPM (line) in the same colour.

use crate::error::Result;
use crate::eval::output::Staged;
use crate::eval::store::RpmRow;
use crate::track::methods::RpmSeries;
use crate::track::DT_S;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::{colour, e2s, figure};

pub fn stage(set: &mut Staged, dir: &Path, id: &str, est: &[RpmRow], truth: Option<&RpmSeries>, paths: &mut Vec<PathBuf>) -> Result<()> {
    let stem = format!("rpm_{id}");
    figure!(set, dir, stem, (1100, 600), paths, |root| draw(id, est, truth, &root));
    Ok(())
}

fn draw<DB: DrawingBackend>(id: &str, est: &[RpmRow], truth: Option<&RpmSeries>, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
    root.fill(&WHITE).map_err(e2s)?;
    let t = |k: i64| k as f64 * DT_S;
    let tracks: BTreeSet<u32> = est.iter().map(|r| r.track).chain(truth.iter().flat_map(|s| s.keys().map(|k| k.0))).collect();
    let all_t = est.iter().map(|r| t(r.k)).chain(truth.iter().flat_map(|s| s.keys().map(|k| t(k.1))));
    let (tmin, tmax) = all_t.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    let (tmin, tmax) = if tmin < tmax { (tmin, tmax) } else { (0.0, 1.0) };
    let vals = est.iter().map(|r| r.rpm).chain(truth.iter().flat_map(|s| s.values().copied()));
    let (lo, hi) = vals.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    let (lo, hi) = if lo < hi { (lo * 0.9, hi * 1.08) } else { (0.0, 1.0) };
    let what = if truth.is_some() { "estimated (points) and true (line)" } else { "estimated" };
    let mut chart = ChartBuilder::on(root)
        .caption(format!("Sequence {id}: RPM per track, {what}"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(tmin..tmax, lo..hi)
        .map_err(e2s)?;
    chart.configure_mesh().x_desc("time (s)").y_desc("RPM").label_style(("sans-serif", 13)).draw().map_err(e2s)?;
    for (i, &tid) in tracks.iter().enumerate() {
        let c = colour(i);
        let pts: Vec<(f64, f64)> = est.iter().filter(|r| r.track == tid).map(|r| (t(r.k), r.rpm)).collect();
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 2, c.filled())))
            .map_err(e2s)?
            .label(format!("track {tid} estimate"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
        if let Some(s) = truth {
            let line: Vec<(f64, f64)> = s.range((tid, i64::MIN)..=(tid, i64::MAX)).map(|(k, v)| (t(k.1), *v)).collect();
            chart
                .draw_series(LineSeries::new(line, c.stroke_width(2)))
                .map_err(e2s)?
                .label(format!("track {tid} truth"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    Ok(())
}
