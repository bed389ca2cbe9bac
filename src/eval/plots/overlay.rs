//! Trajectory overlays: for a chosen window, the past track (k−4…k), the true future and each
//! method's forecast at 0.8 s, drawn over the event frame at `t_k` (events of the last frame
//! period, `(t_k − 33.3 ms, t_k]`, accumulated per pixel, with its colour bar), in sensor pixel
//! coordinates with square pixels. Every method of the run is in the legend, beside the image;
//! one without a forecast at the window says why.

use crate::error::Result;
use crate::eval::output_path::Staged;
use crate::eval::results_dir::Record;
use crate::events::{EventBatch, DEFAULT_BATCH};
use crate::fred::annotations::{self, frame_time_us, ParseOptions};
use crate::fred::sequence::{AnnotationFile, Sequence};
use crate::track::methods::centres;
use crate::track::{forecast_track, Method, RpmInputs, TrackConfig, DT_S, HORIZONS};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

use super::style::{
    colour_bar, image_chart, legend, line, method_style, Dash, Entry, ImageAxes, Mark, Shape, Style,
};
use super::{e2s, figure};

/// Events counted per pixel over a crop of the sensor.
pub struct EventFrame {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    pub counts: Vec<u32>,
}

/// A method's predicted centres h = 1…H at a window, or why it has none there.
pub type ForecastPath = std::result::Result<Vec<[f64; 2]>, String>;

pub struct Overlay {
    pub id: String,
    pub track: u32,
    pub k: i64,
    pub past: Vec<[f64; 2]>,
    pub future: Vec<[f64; 2]>,
    /// Every method of the run, in its order, with its predicted centres h = 1…H or why it has
    /// none at this window.
    pub forecasts: Vec<(Method, ForecastPath)>,
    pub frame: Option<EventFrame>,
}

/// The window to show for a sequence: the one with the median `kalman` FDE at 0.8 s (a typical
/// window, neither the best nor the worst), or the first method's when kalman did not run.
pub fn typical_window(record: &Record, methods: &[Method]) -> Option<(u32, i64)> {
    let r = record.result(Path::new("<record>")).ok()??;
    let m = if methods.contains(&Method::Kalman) { Method::Kalman } else { *methods.first()? };
    let s = r.scores(m, HORIZONS.len() - 1)?;
    let mut w: Vec<_> = s.windows.iter().collect();
    w.sort_by(|a, b| a.fde.total_cmp(&b.fde).then((a.track, a.k).cmp(&(b.track, b.k))));
    w.get(w.len() / 2).map(|w| (w.track, w.k))
}

/// Rebuild the window's tracks and forecasts from the record (its annotation file and RPM rows)
/// and render the event frame from the sequence's event file. `None` when the window is gone
/// (the annotations changed since).
pub fn build(
    record: &Record,
    which: AnnotationFile,
    methods: &[Method],
    cfg: &TrackConfig,
    open: &crate::formats::OpenOptions,
    (tid, k): (u32, i64),
) -> Result<Option<Overlay>> {
    let Some(ann_path) = record.input.files.first().map(|f| f.path.clone()) else {
        return Ok(None);
    };
    let ann = annotations::read(&ann_path, ParseOptions::default())?;
    let Some(track) = ann.track(tid) else { return Ok(None) };
    let rpm: crate::track::methods::RpmSeries =
        record.rpm.iter().map(|r| ((r.track, r.k), r.rpm)).collect();
    let truth = match record.input.files.iter().find(|f| f.path.ends_with("truth_rpm.csv")) {
        Some(f) => Some(crate::eval::rpm_csv::read_truth(&f.path)?),
        None => None,
    };
    // Per-rotor RPM is not kept in the record, only in the CSV it was read from (when it was).
    let rpm_csv = Path::new(&record.input.rpm_source);
    let rotor_rpm = match rpm_csv.is_file() {
        true => crate::eval::rpm_csv::read_with_rotors(rpm_csv)?.1,
        false => None,
    };
    let inputs = RpmInputs {
        rpm: (!record.rpm.is_empty()).then_some(&rpm),
        rotor_rpm: rotor_rpm.as_ref(),
        true_rpm: truth.as_ref(),
    };
    let h = HORIZONS[HORIZONS.len() - 1];
    let segs = track.segments();
    let Some((si, i)) = segs
        .iter()
        .enumerate()
        .find_map(|(si, s)| s.iter().position(|f| f.k == k).map(|i| (si, i)))
    else {
        return Ok(None);
    };
    let c = centres(segs[si]);
    if i < 4 || i + h >= c.len() {
        return Ok(None);
    }
    let mut forecasts = Vec::new();
    for &m in methods {
        let path = match forecast_track(m, cfg, track, &inputs) {
            Err(e) => Err(e.to_string()),
            Ok(motions) => match motions.get(si).and_then(|s| s.get(i)) {
                Some(Some(motion)) => Ok((1..=h).map(|s| motion.at(s as f64 * DT_S)).collect()),
                _ => Err("no forecast at this frame".to_string()),
            },
        };
        forecasts.push((m, path));
    }
    let mut ov = Overlay {
        id: record.id.clone(),
        track: tid,
        k,
        past: c[i - 4..=i].to_vec(),
        future: c[i + 1..=i + h].to_vec(),
        forecasts,
        frame: None,
    };
    let dir = ann_path.parent().unwrap_or(Path::new("."));
    if let Ok(seq) = Sequence::open(dir, which) {
        ov.frame = event_frame(&seq, open, &ov, frame_time_us(k))?;
    }
    Ok(Some(ov))
}

fn bounds(ov: &Overlay) -> (f64, f64, f64, f64) {
    let all = ov
        .past
        .iter()
        .chain(&ov.future)
        .chain(ov.forecasts.iter().filter_map(|f| f.1.as_ref().ok()).flatten());
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in all {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    // Room around the paths for the drone itself; at least 240 × 160 px so a hover still shows.
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (mut w, mut hh) = ((x1 - x0 + 120.0).max(240.0), (y1 - y0 + 120.0).max(160.0));
    // About the plot area's aspect in [`draw`]'s layout, so that little of it is left empty
    // (the pixels are square whatever the aspect).
    const ASPECT: f64 = 1.33;
    if w / hh < ASPECT {
        w = hh * ASPECT;
    } else {
        hh = w / ASPECT;
    }
    (cx - w / 2.0, cy - hh / 2.0, cx + w / 2.0, cy + hh / 2.0)
}

fn event_frame(
    seq: &Sequence,
    open: &crate::formats::OpenOptions,
    ov: &Overlay,
    t_k: i64,
) -> Result<Option<EventFrame>> {
    let Some(mut src) = seq.open_events(open)? else { return Ok(None) };
    let g = src.geometry();
    let (bx0, by0, bx1, by1) = bounds(ov);
    let x0 = bx0.max(0.0) as u32;
    let y0 = by0.max(0.0) as u32;
    let x1 = (bx1.max(0.0) as u32).min(g.width);
    let y1 = (by1.max(0.0) as u32).min(g.height);
    if x1 <= x0 || y1 <= y0 {
        return Ok(None);
    }
    let (width, height) = (x1 - x0, y1 - y0);
    let mut counts = vec![0u32; (width * height) as usize];
    let t_from = t_k - 33_333;
    let mut batch = EventBatch::with_capacity(DEFAULT_BATCH);
    'read: while src.next_batch(&mut batch, DEFAULT_BATCH)? {
        for e in batch.iter() {
            if e.t > t_k {
                break 'read;
            }
            let (x, y) = (u32::from(e.x), u32::from(e.y));
            if e.t > t_from && x >= x0 && x < x1 && y >= y0 && y < y1 {
                counts[((y - y0) * width + (x - x0)) as usize] += 1;
            }
        }
    }
    Ok(Some(EventFrame { x0, y0, width, height, counts }))
}

pub fn stage(set: &mut Staged, dir: &Path, ov: &Overlay, paths: &mut Vec<PathBuf>) -> Result<()> {
    let stem = format!("overlay_{}_t{}_k{}", ov.id, ov.track, ov.k);
    figure!(set, dir, stem, (1300, 820), paths, |root| draw(ov, &root));
    Ok(())
}

/// Width of the column right of the image: legend, then the image's colour bar.
const SIDE_W: u32 = 280;
const PAST: RGBColor = RGBColor(220, 0, 0);

/// Grey of an event-frame pixel with `v = count / max`: a square-root scale, so that a few hot
/// propeller pixels do not wash out the body.
pub(super) fn frame_grey(v: f64) -> RGBColor {
    let g = ((1.0 - v.clamp(0.0, 1.0).sqrt() * 0.85) * 255.0) as u8;
    RGBColor(g, g, g)
}

/// The overlay's axes: label areas, margin and fonts.
const OVERLAY_AXES: ImageAxes =
    ImageAxes { y_label: 65, x_label: 50, pad: 12, tick_font: 14, desc_font: 15 };

fn draw<DB: DrawingBackend>(ov: &Overlay, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
    root.fill(&WHITE).map_err(e2s)?;
    let (x0, y0, x1, y1) = match &ov.frame {
        Some(f) => (f.x0 as f64, f.y0 as f64, (f.x0 + f.width) as f64, (f.y0 + f.height) as f64),
        None => bounds(ov),
    };
    let caption = format!(
        "Sequence {}, track {}, frame {} (t = {:.2} s): 0.8 s forecasts",
        ov.id,
        ov.track,
        ov.k,
        frame_time_us(ov.k) as f64 * 1e-6
    );
    let root = root.titled(&caption, ("sans-serif", 22)).map_err(e2s)?;
    let (plot, side) = root.split_horizontally(root.dim_in_pixel().0 - SIDE_W);
    let mut chart = image_chart(&plot, (x0, y0, x1, y1), &OVERLAY_AXES)?;
    let mut frame_max = None;
    if let Some(f) = &ov.frame {
        let max = f.counts.iter().copied().max().unwrap_or(0).max(1) as f64;
        frame_max = Some(max);
        let cells = f.counts.iter().enumerate().filter(|(_, &c)| c > 0).map(|(i, &c)| {
            let (px, py) = ((i as u32 % f.width + f.x0) as f64, (i as u32 / f.width + f.y0) as f64);
            Rectangle::new([(px, py), (px + 1.0, py + 1.0)], frame_grey(c as f64 / max).filled())
        });
        chart.draw_series(cells).map_err(e2s)?;
    }
    let to = |v: &[[f64; 2]]| v.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
    let past = to(&ov.past);
    let now = *past.last().unwrap_or(&(0.0, 0.0));
    let mut keys = Vec::new();
    let dot = |c: RGBColor| Style { colour: c, shape: Shape::Circle, dash: Dash::Solid };
    keys.push(Entry::new(Mark::key((0, 0), dot(PAST), 4, 3), "past (k−4…k)"));
    keys.push(Entry::new(Mark::key((0, 0), dot(BLACK), 3, 3), "true future (0.8 s)"));
    for (m, path) in &ov.forecasts {
        let st = method_style(*m);
        let mut key = Entry::new(Mark::key((0, 0), st, 6, 2), m.name());
        match path {
            Ok(pts) => {
                let mut l = vec![now];
                l.extend(to(pts));
                line(&mut chart, &l, st.colour, st.dash, 2)?;
                // Marker at 0.8 s and a smaller one at 0.4 s.
                let mid = HORIZONS[0].min(pts.len()).saturating_sub(1);
                chart
                    .draw_series(pts.get(mid).map(|p| Mark::new((p[0], p[1]), st, 4)))
                    .map_err(e2s)?;
                chart.draw_series(l.last().map(|p| Mark::new(*p, st, 7))).map_err(e2s)?;
            }
            Err(why) => key.note = Some(format!("no forecast: {why}")),
        }
        keys.push(key);
    }
    // The track itself last, on top of the forecasts that start from it.
    let mut future = vec![now];
    future.extend(to(&ov.future));
    line(&mut chart, &future, BLACK, Dash::Solid, 3)?;
    chart.draw_series(future.iter().skip(1).map(|p| Mark::new(*p, dot(BLACK), 3))).map_err(e2s)?;
    line(&mut chart, &past, PAST, Dash::Solid, 3)?;
    chart.draw_series(past.iter().map(|p| Mark::new(*p, dot(PAST), 4))).map_err(e2s)?;
    let used = legend(&side, Some("markers: 0.4 s (small), 0.8 s"), keys, 15)?;
    if let Some(max) = frame_max {
        let (_, below) = side.split_vertically((used + 20) as u32);
        let h = below.dim_in_pixel().1.min(300);
        let (bar, _) = below.split_vertically(h);
        let (bar, _) = bar.split_horizontally(130);
        colour_bar(&bar, max, "events per pixel in 33 ms", frame_grey, 13)?;
    }
    Ok(())
}
