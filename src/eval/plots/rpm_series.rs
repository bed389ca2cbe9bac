//! RPM over time per track: the estimates used by the RPM methods (markers) and, on synthetic
//! data, the true mean rotor RPM (line) in the same colour, the legend beside the data.

use crate::error::Result;
use crate::eval::output_path::Staged;
use crate::eval::results_dir::RpmRow;
use crate::track::methods::RpmSeries;
use crate::track::DT_S;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::style::{axes, legend, line, style, Entry, Mark};
use super::{e2s, figure};

pub fn stage(
    set: &mut Staged,
    dir: &Path,
    id: &str,
    est: &[RpmRow],
    truth: Option<&RpmSeries>,
    paths: &mut Vec<PathBuf>,
) -> Result<()> {
    let stem = format!("rpm_{id}");
    figure!(set, dir, stem, (1250, 600), paths, |root| draw(id, est, truth, &root));
    Ok(())
}

fn draw<DB: DrawingBackend>(
    id: &str,
    est: &[RpmRow],
    truth: Option<&RpmSeries>,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(e2s)?;
    let t = |k: i64| k as f64 * DT_S;
    let tracks: BTreeSet<u32> = est
        .iter()
        .map(|r| r.track)
        .chain(truth.iter().flat_map(|s| s.keys().map(|k| k.0)))
        .collect();
    let all_t =
        est.iter().map(|r| t(r.k)).chain(truth.iter().flat_map(|s| s.keys().map(|k| t(k.1))));
    let (tmin, tmax) = all_t.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    let (tmin, tmax) = if tmin < tmax { (tmin, tmax) } else { (0.0, 1.0) };
    let vals = est.iter().map(|r| r.rpm).chain(truth.iter().flat_map(|s| s.values().copied()));
    let (lo, hi) = vals.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    let (lo, hi) = if lo < hi { (lo * 0.9, hi * 1.08) } else { (0.0, 1.0) };
    let what = if truth.is_some() { "estimated (markers) and true (line)" } else { "estimated" };
    // The legend gets its own column right of the data, so that it never covers a point.
    let (plot, side) = root.split_horizontally(root.dim_in_pixel().0 - LEGEND_W);
    let mut chart = ChartBuilder::on(&plot)
        .caption(format!("Sequence {id}: RPM per track, {what}"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(tmin..tmax, lo..hi)
        .map_err(e2s)?;
    axes(&mut chart, "time (s)", "rotor speed (RPM)", 14)?;
    let mut keys = Vec::new();
    for (i, &tid) in tracks.iter().enumerate() {
        let st = style(i);
        let pts: Vec<(f64, f64)> =
            est.iter().filter(|r| r.track == tid).map(|r| (t(r.k), r.rpm)).collect();
        chart.draw_series(pts.iter().map(|p| Mark::new(*p, st, 3))).map_err(e2s)?;
        keys.push(Entry::new(
            Mark::shape((0, 0), st.colour, st.shape, 4),
            format!("track {tid} estimate"),
        ));
        if let Some(s) = truth {
            let line_pts: Vec<(f64, f64)> =
                s.range((tid, i64::MIN)..=(tid, i64::MAX)).map(|(k, v)| (t(k.1), *v)).collect();
            line(&mut chart, &line_pts, st.colour, st.dash, 2)?;
            keys.push(Entry::new(
                Mark::line((0, 0), st.colour, st.dash, 2),
                format!("track {tid} truth"),
            ));
        }
    }
    legend(&side, None, keys, 14)?;
    Ok(())
}

/// Width of the legend column.
const LEGEND_W: u32 = 190;
