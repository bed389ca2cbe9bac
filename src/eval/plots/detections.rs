//! The figure of event-only detection (`rotorcast detect --plots DIR`, docs/method.md §8), for
//! the frame with the most reported boxes ([`crate::detect::snapshot`]): on the left the events
//! of the frame's 33 ms block with the detected boxes (one colour per track id, labelled with
//! the id and the blade-pass frequency) and the ground truth's boxes (black, dashed) when there
//! is one; on the right the frequency map of the window (Hz where a pixel has steady periods;
//! candidate pixels in full colour, the other steady pixels faded) with the discs. Both images
//! have square pixels and axes in px; the sequence id and the frame are in the title and the
//! file name, `detect_<id>_k<k>.svg` (and `.png`).

use crate::detect::cluster::{disc_verdict, DiscVerdict, PixelBox};
use crate::detect::snapshot::{ChosenBy, Snapshot};
use crate::detect::DetectConfig;
use crate::error::{Error, Result};
use crate::eval::output_path::Staged;
use crate::fred::annotations::{Annotations, BBox};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

use super::overlay::frame_grey;
use super::style::{
    colour_bar_range, image_chart, legend, line, style, Chart, Dash, Entry, ImageAxes, Mark, Shape,
};
use super::{e2s, register_font};

/// The ground truth drawn over the event frame: its file's name and its boxes at the frame.
pub struct Truth {
    pub file: String,
    /// (id, box) at the snapshot's frame.
    pub boxes: Vec<(u32, BBox)>,
}

impl Truth {
    /// The boxes of `ann` at frame `k`.
    pub fn at(file: impl Into<String>, ann: &Annotations, k: i64) -> Truth {
        let boxes = ann
            .tracks
            .iter()
            .flat_map(|t| t.frames.iter().filter(|f| f.k == k).map(|f| (t.id, f.bbox)))
            .collect();
        Truth { file: file.into(), boxes }
    }
}

/// What the figure shows.
pub struct DetectFigure<'a> {
    /// The sequence (its folder's name, or the event file's).
    pub id: &'a str,
    pub snapshot: &'a Snapshot,
    pub truth: Option<Truth>,
    pub cfg: &'a DetectConfig,
}

/// The figure's file name without extension.
pub fn file_stem(id: &str, k: i64) -> String {
    format!("detect_{id}_k{k}")
}

/// Stage `detect_<id>_k<k>.svg` and `.png` into `dir`.
pub fn stage(
    set: &mut Staged,
    dir: &Path,
    fig: &DetectFigure,
    paths: &mut Vec<PathBuf>,
) -> Result<()> {
    register_font()?;
    let stem = file_stem(fig.id, fig.snapshot.k);
    let size = figure_size(fig.snapshot);
    let svg = dir.join(format!("{stem}.svg"));
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw(fig, &root)
            .and_then(|_| root.present().map_err(e2s))
            .map_err(|e| Error::write(&svg, std::io::Error::other(e)))?;
    }
    // The images are embedded PNGs, which plotters-svg types as `png`: SVG readers want the
    // MIME type.
    let text = text.replace("href=\"data:png;base64,", "href=\"data:image/png;base64,");
    set.add(&svg, text.as_bytes())?;
    let png = dir.join(format!("{stem}.png"));
    set.add_by_path(&png, |p| {
        let root = BitMapBackend::new(p, size).into_drawing_area();
        draw(fig, &root)?;
        root.present().map_err(e2s)
    })?;
    paths.push(png);
    paths.push(svg);
    Ok(())
}

const FIG_W: u32 = 2200;
/// Width of the column right of each image: its legend, then its colour bar.
const SIDE_W: u32 = 250;
const AXES: ImageAxes =
    ImageAxes { y_label: 65, x_label: 50, pad: 12, tick_font: 15, desc_font: 16 };
/// Height above and below the plot areas: title, panel caption, x axis, margins.
const CHROME_H: u32 = 170;

/// The figure's size: two panels side by side, as high as the sensor's aspect needs.
fn figure_size(s: &Snapshot) -> (u32, u32) {
    let plot_w = (FIG_W / 2 - SIDE_W - AXES.y_label - 2 * AXES.pad) as f64;
    let plot_h = plot_w * s.geometry.height.max(1) as f64 / s.geometry.width.max(1) as f64;
    (FIG_W, (CHROME_H + plot_h.round() as u32).clamp(560, 1400))
}

/// Ground truth: black, dashed (the palette has no black: it is the truth's in every figure).
const TRUTH: RGBColor = BLACK;
const SMALL_DISC: RGBColor = RGBColor(120, 120, 120);
const FLICKER_DISC: RGBColor = RGBColor(170, 0, 0);
const DROPPED_DRONE: RGBColor = RGBColor(150, 150, 150);

/// The colour of track `id` (ids from 1).
pub fn track_colour(id: u32) -> RGBColor {
    style(id.saturating_sub(1) as usize).colour
}

/// Viridis (a perceptually uniform map that prints in grey scale) on `v ∈ [0, 1]`.
fn viridis(v: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let x = v.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A colour seven tenths of the way to white (steady pixels that are not candidates).
fn faded(c: RGBColor) -> RGBColor {
    let f = |v: u8| (v as f64 + (255.0 - v as f64) * 0.7).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// A round step for about five ticks over `span`.
fn nice_step(span: f64) -> f64 {
    let raw = (span / 5.0).max(1e-9);
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * mag).find(|&s| s >= raw).unwrap_or(10.0 * mag)
}

/// The frequency axis: the 1st to 99th percentile of the steady pixels' frequencies, widened to
/// round values (the band when no pixel is steady).
fn frequency_range(s: &Snapshot, cfg: &DetectConfig) -> (f64, f64) {
    let mut hz: Vec<f64> =
        s.mean_period_us.iter().filter(|&&p| p > 0).map(|&p| 1e6 / p as f64).collect();
    let (mut lo, mut hi) = if hz.is_empty() {
        (cfg.min_hz, cfg.max_hz)
    } else {
        hz.sort_by(f64::total_cmp);
        let q = |f: f64| hz[((hz.len() - 1) as f64 * f).round() as usize];
        (q(0.01), q(0.99))
    };
    // At least 100 Hz wide: one drone's pixels alone would give a bar of decimals.
    if hi - lo < 100.0 {
        let c = (lo + hi) / 2.0;
        (lo, hi) = (c - 50.0, c + 50.0);
    }
    let step = nice_step(hi - lo);
    let lo = ((lo / step).floor() * step).max(0.0);
    let hi = ((hi / step).ceil() * step).max(lo + step);
    (lo, hi)
}

/// The pixels of a plot area of `size` backend pixels showing the whole sensor: each gets the
/// colour `pick` gives the sensor pixels it covers (several when the image is shrunk).
fn raster(
    size: (u32, u32),
    sensor: (u32, u32),
    pick: impl Fn(u32, u32, u32, u32) -> RGBColor,
) -> Vec<u8> {
    let (pw, ph) = (size.0.max(1), size.1.max(1));
    let (sw, sh) = sensor;
    let span = |i: u32, n: u32, s: u32| {
        let a = (i as u64 * s as u64 / n as u64) as u32;
        let b = ((i as u64 + 1) * s as u64 / n as u64) as u32;
        (a.min(s.saturating_sub(1)), b.max(a + 1).min(s))
    };
    let mut buf = Vec::with_capacity((pw * ph * 3) as usize);
    for j in 0..ph {
        let (y0, y1) = span(j, ph, sh);
        for i in 0..pw {
            let (x0, x1) = span(i, pw, sw);
            let c = pick(x0, x1, y0, y1);
            buf.extend_from_slice(&[c.0, c.1, c.2]);
        }
    }
    buf
}

/// Draw a raster over the whole plot area of `chart`.
fn blit<DB: DrawingBackend>(
    chart: &Chart<DB>,
    sensor: (u32, u32),
    pick: impl Fn(u32, u32, u32, u32) -> RGBColor,
) -> Result<(), String> {
    let area = chart.plotting_area().strip_coord_spec();
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let size = ((xr.end - xr.start).max(1) as u32, (yr.end - yr.start).max(1) as u32);
    let buf = raster(size, sensor, pick);
    let img = BitMapElement::with_owned_buffer((0, 0), size, buf).ok_or("raster size")?;
    area.draw(&img).map_err(e2s)
}

/// A box's outline as a closed path (pixel edges: `[x1, x2) × [y1, y2)`).
fn outline(b: (f64, f64, f64, f64)) -> Vec<(f64, f64)> {
    vec![(b.0, b.1), (b.2, b.1), (b.2, b.3), (b.0, b.3), (b.0, b.1)]
}

fn pixel_box(b: &PixelBox) -> (f64, f64, f64, f64) {
    (b.x1 as f64, b.y1 as f64, b.x2 as f64, b.y2 as f64)
}

fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

fn draw<DB: DrawingBackend>(f: &DetectFigure, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
    let s = f.snapshot;
    let (sw, sh) = (s.geometry.width, s.geometry.height);
    let full = (0.0, 0.0, sw as f64, sh as f64);
    root.fill(&WHITE).map_err(e2s)?;
    let truth = match &f.truth {
        Some(t) => format!(", {}", plural(t.boxes.len(), "ground-truth box", "ground-truth boxes")),
        None => ", no ground truth".into(),
    };
    let found = match s.chosen_by {
        ChosenBy::Boxes => plural(s.boxes.len(), "detected box", "detected boxes"),
        ChosenBy::Events => "no box reported (the frame with the most events)".into(),
    };
    let title = format!(
        "Sequence {}, frame {} (t = {:.3} s): {found}{truth}",
        f.id,
        s.k,
        s.t_us() as f64 * 1e-6
    );
    let root = root.titled(&title, ("sans-serif", 26)).map_err(e2s)?;
    let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);

    // Left: the event frame with the boxes.
    let caption = format!(
        "Events of the frame's 33 ms block ({})",
        plural(s.block_events as usize, "event", "events")
    );
    let left = left.titled(&caption, ("sans-serif", 18)).map_err(e2s)?;
    let (image, side) = left.split_horizontally(left.dim_in_pixel().0 - SIDE_W);
    let mut chart = image_chart(&image, full, &AXES)?;
    // The bar's top at the 99.5th percentile of the pixels with events: a few hot pixels do not
    // wash out the rest (pixels above it are drawn at its colour).
    let mut nz: Vec<u16> = s.events.iter().copied().filter(|&c| c > 0).collect();
    nz.sort_unstable();
    let clip = nz
        .get(((nz.len().saturating_sub(1)) as f64 * 0.995).round() as usize)
        .copied()
        .unwrap_or(1)
        .max(1) as f64;
    let clipped = nz.last().is_some_and(|&m| m as f64 > clip);
    blit(&chart, (sw, sh), |x0, x1, y0, y1| {
        let mut m = 0u16;
        for y in y0..y1 {
            let row = &s.events[(y * sw) as usize..];
            m = m.max(row[x0 as usize..x1 as usize].iter().copied().max().unwrap_or(0));
        }
        if m == 0 {
            WHITE
        } else {
            frame_grey((m as f64 / clip).min(1.0))
        }
    })?;
    let px = chart.plotting_area().get_pixel_range().0;
    let scale = (px.end - px.start).max(1) as f64 / sw.max(1) as f64;
    if let Some(t) = &f.truth {
        for (_, b) in &t.boxes {
            line(&mut chart, &outline((b.x1, b.y1, b.x2, b.y2)), TRUTH, Dash::Short, 2)?;
        }
    }
    let label_font = 16;
    for b in &s.boxes {
        let c = track_colour(b.id);
        chart
            .draw_series([PathElement::new(outline(pixel_box(&b.bbox)), c.stroke_width(3))])
            .map_err(e2s)?;
        // Above the box, or below it when the box touches the top.
        let room = (label_font as f64 + 6.0) / scale;
        let (y, v) = if (b.bbox.y1 as f64) < room {
            (b.bbox.y2 as f64 + 3.0 / scale, VPos::Top)
        } else {
            (b.bbox.y1 as f64 - 3.0 / scale, VPos::Bottom)
        };
        let style = ("sans-serif", label_font).into_font().color(&c).pos(Pos::new(HPos::Left, v));
        chart
            .draw_series([Text::new(
                format!("{}: {:.0} Hz", b.id, b.frequency_hz),
                (b.bbox.x1 as f64, y),
                style,
            )])
            .map_err(e2s)?;
    }
    let mut keys = Vec::new();
    const MAX_KEYS: usize = 8;
    for b in s.boxes.iter().take(if s.boxes.len() > MAX_KEYS { MAX_KEYS - 1 } else { MAX_KEYS }) {
        keys.push(Entry::new(
            Mark::line((0, 0), track_colour(b.id), Dash::Solid, 3),
            format!("track {}: {:.0} Hz", b.id, b.frequency_hz),
        ));
    }
    if s.boxes.len() > MAX_KEYS {
        keys.push(Entry::new(
            Mark::line((0, 0), WHITE, Dash::Solid, 1),
            format!("… {} more tracks", s.boxes.len() - (MAX_KEYS - 1)),
        ));
    }
    if let Some(t) = &f.truth {
        let mut e = Entry::new(Mark::line((0, 0), TRUTH, Dash::Short, 2), "ground truth");
        e.note = Some(t.file.clone());
        keys.push(e);
    }
    let used = if keys.is_empty() {
        0
    } else {
        legend(&side, Some("boxes (track: frequency)"), keys, 15)?
    };
    let label =
        if clipped { "events per pixel (33 ms, clipped)" } else { "events per pixel (33 ms)" };
    bar_below(&side, used, (0.0, clip), label, frame_grey)?;

    // Right: the frequency map with the candidates and the discs.
    let window_ms = f.cfg.window_frames as f64 * 100.0 / 3.0;
    let caption = format!(
        "Frequency map over the {window_ms:.0} ms window: {}, {}",
        plural(s.candidates.len(), "candidate pixel", "candidate pixels"),
        plural(s.drones.len(), "drone", "drones")
    );
    let right = right.titled(&caption, ("sans-serif", 18)).map_err(e2s)?;
    let (image, side) = right.split_horizontally(right.dim_in_pixel().0 - SIDE_W);
    let mut chart = image_chart(&image, full, &AXES)?;
    let (lo, hi) = frequency_range(s, f.cfg);
    let colour = |hz: f64| viridis((hz - lo) / (hi - lo));
    let mut is_cand = vec![false; s.mean_period_us.len()];
    for &(x, y) in &s.candidates {
        if let Some(c) = is_cand.get_mut(y as usize * sw as usize + x as usize) {
            *c = true;
        }
    }
    blit(&chart, (sw, sh), |x0, x1, y0, y1| {
        // A candidate first, then any steady pixel the plot pixel covers.
        let mut steady = None;
        for y in y0..y1 {
            for x in x0..x1 {
                let i = (y * sw + x) as usize;
                let p = s.mean_period_us[i];
                if p == 0 {
                    continue;
                }
                if is_cand[i] {
                    return colour(1e6 / p as f64);
                }
                steady.get_or_insert(p);
            }
        }
        steady.map_or(WHITE, |p| faded(colour(1e6 / p as f64)))
    })?;
    let (mut kept, mut orphan, mut small, mut flicker) = (0, 0, 0, 0);
    let in_drone = |b: &PixelBox| {
        s.drones.iter().any(|d| {
            d.bbox.x1 <= b.x1 && d.bbox.y1 <= b.y1 && b.x2 <= d.bbox.x2 && b.y2 <= d.bbox.y2
        })
    };
    for d in &s.discs {
        let b = pixel_box(&d.bbox);
        match disc_verdict(d, f.cfg) {
            DiscVerdict::Kept if in_drone(&d.bbox) => {
                kept += 1;
                chart
                    .draw_series([PathElement::new(outline(b), BLACK.stroke_width(2))])
                    .map_err(e2s)?;
            }
            DiscVerdict::Kept => {
                orphan += 1;
                chart
                    .draw_series([PathElement::new(outline(b), DROPPED_DRONE.stroke_width(2))])
                    .map_err(e2s)?;
            }
            DiscVerdict::Small => {
                small += 1;
                line(&mut chart, &outline(b), SMALL_DISC, Dash::Dot, 2)?;
            }
            DiscVerdict::Flicker => {
                flicker += 1;
                line(&mut chart, &outline(b), FLICKER_DISC, Dash::Short, 2)?;
            }
        }
    }
    let mid = colour((lo + hi) / 2.0);
    let mut keys = vec![
        Entry::new(Mark::shape((0, 0), mid, Shape::Square, 8), "candidate pixel"),
        Entry::new(Mark::shape((0, 0), faded(mid), Shape::Square, 8), "steady, not a candidate"),
        Entry::new(Mark::line((0, 0), BLACK, Dash::Solid, 2), format!("disc of a drone ({kept})")),
    ];
    if orphan > 0 {
        let mut e = Entry::new(
            Mark::line((0, 0), DROPPED_DRONE, Dash::Solid, 2),
            format!("disc, drone dropped ({orphan})"),
        );
        e.note = Some("too few pixels, or in phase".into());
        keys.push(e);
    }
    if small > 0 {
        keys.push(Entry::new(
            Mark::line((0, 0), SMALL_DISC, Dash::Dot, 2),
            format!("disc too small ({small})"),
        ));
    }
    if flicker > 0 {
        keys.push(Entry::new(
            Mark::line((0, 0), FLICKER_DISC, Dash::Short, 2),
            format!("disc in phase: flicker ({flicker})"),
        ));
    }
    let used = legend(&side, None, keys, 15)?;
    bar_below(&side, used, (lo, hi), "blade-pass frequency (Hz)", viridis)?;
    Ok(())
}

/// A colour bar in `side` below the legend's `used` pixels.
fn bar_below<DB: DrawingBackend>(
    side: &DrawingArea<DB, Shift>,
    used: i32,
    range: (f64, f64),
    label: &str,
    colour: impl Fn(f64) -> RGBColor,
) -> Result<(), String> {
    let (_, below) = side.split_vertically((used + 16) as u32);
    let h = below.dim_in_pixel().1.min(320);
    let (bar, _) = below.split_vertically(h);
    let (bar, _) = bar.split_horizontally(140);
    colour_bar_range(&bar, range, label, colour, 14)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frequency_ticks_are_round_and_the_raster_covers_every_sensor_pixel() {
        assert_eq!(nice_step(1000.0), 200.0);
        assert_eq!(nice_step(37.0), 10.0);
        // Shrunk 3:2 and enlarged 1:2: every sensor pixel falls in some plot pixel's span.
        for (plot, sensor) in [((4u32, 2u32), (6u32, 3u32)), ((8, 6), (4, 3))] {
            let seen = std::cell::RefCell::new(vec![false; (sensor.0 * sensor.1) as usize]);
            let buf = raster(plot, sensor, |x0, x1, y0, y1| {
                assert!(x0 < x1 && y0 < y1 && x1 <= sensor.0 && y1 <= sensor.1);
                for y in y0..y1 {
                    for x in x0..x1 {
                        seen.borrow_mut()[(y * sensor.0 + x) as usize] = true;
                    }
                }
                WHITE
            });
            assert_eq!(buf.len(), (plot.0 * plot.1 * 3) as usize);
            assert!(seen.borrow().iter().all(|&s| s));
        }
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
    }
}
