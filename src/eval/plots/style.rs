//! What the figures share: one style (colour, marker, dash) per series, drawn the same in the
//! data and in the legends; legends and colour bars drawn beside the data, never over it; tick
//! labels without a spurious ".0"; plot areas with square pixels for images.

use crate::track::Method;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::{Drawable, PointCollection};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters_backend::{BackendCoord, DrawingErrorKind};

use super::e2s;

/// Ten colours a colour-blind reader can tell apart on white: Okabe–Ito without black (the
/// ground truth) and yellow (unreadable on white), then Paul Tol's indigo, olive and wine.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(213, 94, 0),
    RGBColor(140, 86, 75),
    RGBColor(51, 34, 136),
    RGBColor(153, 153, 51),
    RGBColor(136, 34, 85),
];

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Shape {
    Circle,
    Triangle,
    Square,
    Diamond,
    TriangleDown,
    Plus,
    Cross,
}

/// Seven shapes: coprime with the ten colours, so (colour, shape) first repeats at series 70.
pub const SHAPES: [Shape; 7] = [
    Shape::Circle,
    Shape::Triangle,
    Shape::Square,
    Shape::Diamond,
    Shape::TriangleDown,
    Shape::Plus,
    Shape::Cross,
];

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dash {
    Solid,
    Long,
    Short,
    Dot,
}

pub const DASHES: [Dash; 4] = [Dash::Solid, Dash::Long, Dash::Short, Dash::Dot];

impl Dash {
    /// (dash, gap) in pixels; `None` for a solid line.
    pub fn pattern(self) -> Option<(u32, u32)> {
        match self {
            Dash::Solid => None,
            Dash::Long => Some((12, 5)),
            Dash::Short => Some((6, 4)),
            Dash::Dot => Some((2, 4)),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Style {
    pub colour: RGBColor,
    pub shape: Shape,
    pub dash: Dash,
}

/// The style of series `i`: every (colour, shape) pair differs for the first 70 series and
/// every (colour, shape, dash) triple for the first 140, so any two series differ in colour
/// and in marker or dash.
pub fn style(i: usize) -> Style {
    Style {
        colour: PALETTE[i % PALETTE.len()],
        shape: SHAPES[i % SHAPES.len()],
        dash: DASHES[i % DASHES.len()],
    }
}

/// A method's style, by its place in [`Method::ALL`], so that a method looks the same in every
/// figure and whichever methods a run chose.
pub fn method_style(m: Method) -> Style {
    style(Method::ALL.iter().position(|&a| a == m).unwrap_or(0))
}

impl Shape {
    /// Outline, relative to the centre, of a marker of radius `r` pixels.
    fn outline(self, r: i32) -> Vec<BackendCoord> {
        let rf = r as f64;
        let poly = |pts: &[(f64, f64)]| {
            pts.iter().map(|&(x, y)| ((x * rf).round() as i32, (y * rf).round() as i32)).collect()
        };
        let plus = [
            (-0.35, -1.0),
            (0.35, -1.0),
            (0.35, -0.35),
            (1.0, -0.35),
            (1.0, 0.35),
            (0.35, 0.35),
            (0.35, 1.0),
            (-0.35, 1.0),
            (-0.35, 0.35),
            (-1.0, 0.35),
            (-1.0, -0.35),
            (-0.35, -0.35),
        ];
        match self {
            Shape::Circle => poly(
                &(0..16)
                    .map(|i| i as f64 * std::f64::consts::PI / 8.0)
                    .map(|a| (a.cos(), a.sin()))
                    .collect::<Vec<_>>(),
            ),
            Shape::Triangle => poly(&[(0.0, -1.15), (1.0, 0.7), (-1.0, 0.7)]),
            Shape::TriangleDown => poly(&[(0.0, 1.15), (1.0, -0.7), (-1.0, -0.7)]),
            Shape::Square => poly(&[(-0.8, -0.8), (0.8, -0.8), (0.8, 0.8), (-0.8, 0.8)]),
            Shape::Diamond => poly(&[(0.0, -1.15), (1.0, 0.0), (0.0, 1.15), (-1.0, 0.0)]),
            Shape::Plus => poly(&plus.map(|(x, y)| (x * 1.1, y * 1.1))),
            Shape::Cross => {
                let s = std::f64::consts::FRAC_1_SQRT_2 * 1.2;
                poly(&plus.map(|(x, y)| ((x - y) * s, (x + y) * s)))
            }
        }
    }
}

/// A marker and, for legends, a short line sample through it, both in one series' style.
pub struct Mark<C> {
    at: C,
    colour: RGBColor,
    shape: Option<Shape>,
    size: i32,
    /// A line sample of this dash and width (legends only).
    line: Option<(Dash, u32)>,
}

impl<C> Mark<C> {
    pub fn new(at: C, st: Style, size: i32) -> Self {
        Mark { at, colour: st.colour, shape: Some(st.shape), size, line: None }
    }
    /// A legend key: the line sample with the marker on it.
    pub fn key(at: C, st: Style, size: i32, width: u32) -> Self {
        Mark { at, colour: st.colour, shape: Some(st.shape), size, line: Some((st.dash, width)) }
    }
    /// A legend key that is a line only (solid or dashed), no marker.
    pub fn line(at: C, colour: RGBColor, dash: Dash, width: u32) -> Self {
        Mark { at, colour, shape: None, size: 0, line: Some((dash, width)) }
    }
    /// A marker of an explicit colour and shape.
    pub fn shape(at: C, colour: RGBColor, shape: Shape, size: i32) -> Self {
        Mark { at, colour, shape: Some(shape), size, line: None }
    }
}

impl<'a, C: 'a> PointCollection<'a, C> for &'a Mark<C> {
    type Point = &'a C;
    type IntoIter = std::iter::Once<&'a C>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::once(&self.at)
    }
}

/// Half the length of a legend's line sample.
const KEY_HALF: i32 = 16;

impl<C, DB: DrawingBackend> Drawable<DB> for Mark<C> {
    fn draw<I: Iterator<Item = BackendCoord>>(
        &self,
        mut pos: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let Some((x, y)) = pos.next() else { return Ok(()) };
        if let Some((dash, width)) = self.line {
            let stroke = self.colour.stroke_width(width);
            match dash.pattern() {
                None => backend.draw_line((x - KEY_HALF, y), (x + KEY_HALF, y), &stroke)?,
                Some((on, off)) => {
                    let mut a = x - KEY_HALF;
                    while a < x + KEY_HALF {
                        let b = (a + on as i32).min(x + KEY_HALF);
                        backend.draw_line((a, y), (b, y), &stroke)?;
                        a = b + off as i32;
                    }
                }
            }
        }
        if let Some(shape) = self.shape {
            let pts: Vec<BackendCoord> =
                shape.outline(self.size).into_iter().map(|(dx, dy)| (x + dx, y + dy)).collect();
            backend.fill_polygon(pts.iter().copied(), &self.colour)?;
            // A white rim keeps markers that overlap each other (or a dark image) apart.
            let mut rim = pts.clone();
            rim.push(pts[0]);
            backend.draw_path(rim, &WHITE.stroke_width(1))?;
        }
        Ok(())
    }
}

pub type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A series' line in its dash.
pub fn line<DB: DrawingBackend>(
    chart: &mut Chart<DB>,
    pts: &[(f64, f64)],
    colour: RGBColor,
    dash: Dash,
    width: u32,
) -> Result<(), String> {
    let stroke = colour.stroke_width(width);
    match dash.pattern() {
        None => {
            chart.draw_series(LineSeries::new(pts.iter().copied(), stroke)).map(|_| ()).map_err(e2s)
        }
        Some((on, off)) => chart
            .draw_series(DashedLineSeries::new(pts.iter().copied(), on, off, stroke))
            .map(|_| ())
            .map_err(e2s),
    }
}

/// One legend row: its key, its label and an optional second, smaller line (a note).
pub struct Entry {
    pub key: Mark<(i32, i32)>,
    pub label: String,
    pub note: Option<String>,
}

impl Entry {
    pub fn new(key: Mark<(i32, i32)>, label: impl Into<String>) -> Entry {
        Entry { key, label: label.into(), note: None }
    }
}

/// Draws the entries as a column from the top of `area` (which lies beside the data); returns
/// the height used.
pub fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: Option<&str>,
    entries: Vec<Entry>,
    font: u32,
) -> Result<i32, String> {
    let row = font as i32 + 9;
    let mut y = 8;
    let left =
        TextStyle::from(("sans-serif", font).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    if let Some(t) = title {
        area.draw_text(t, &left, (6, y + row / 2)).map_err(e2s)?;
        y += row;
    }
    for e in entries {
        let mid = y + row / 2;
        let mut key = e.key;
        key.at = (6 + KEY_HALF, mid);
        area.draw(&key).map_err(e2s)?;
        area.draw_text(&e.label, &left, (12 + 2 * KEY_HALF, mid)).map_err(e2s)?;
        y += row;
        if let Some(note) = e.note {
            let small = ("sans-serif", font - 3)
                .into_font()
                .color(&RGBColor(80, 80, 80))
                .pos(Pos::new(HPos::Left, VPos::Center));
            for l in wrap(&note, 30) {
                area.draw_text(&l, &small, (12 + 2 * KEY_HALF, y + row / 3)).map_err(e2s)?;
                y += row * 3 / 4;
            }
        }
    }
    Ok(y)
}

/// `text` in lines of at most `width` characters, broken at spaces or after hyphens (a single
/// longer word keeps its own line).
pub fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut words = Vec::new();
    for w in text.split(' ') {
        let mut rest = w;
        while let Some(i) = rest.find('-').filter(|&i| i + 1 < rest.len()) {
            words.push((rest[..=i].to_string(), false));
            rest = &rest[i + 1..];
        }
        words.push((rest.to_string(), true));
    }
    let mut lines: Vec<String> = Vec::new();
    let mut cur = String::new();
    let mut space = false;
    for (w, spaced) in words {
        let add = if space && !cur.is_empty() { 1 } else { 0 };
        if !cur.is_empty() && cur.chars().count() + add + w.chars().count() > width {
            lines.push(std::mem::take(&mut cur));
        } else if add == 1 {
            cur.push(' ');
        }
        cur.push_str(&w);
        space = spaced;
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

/// A tick label: integers without ".0", other values with as few decimals as they need (the
/// ticks plotters picks are round numbers, so 1e-6 is below any step it uses here).
pub fn tick(v: &f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    if r == 0.0 {
        "0".into()
    } else {
        format!("{r}")
    }
}

/// Margins (left, right, top, bottom) around a chart of `area` pixels with label areas
/// `y_labels` wide and `x_labels` high, so that its plot area shows `units` (width, height of
/// the data range) with square pixels, as large as fits and centred; `pad` on every side at least.
pub fn square_margins(
    area: (u32, u32),
    y_labels: u32,
    x_labels: u32,
    units: (f64, f64),
    pad: u32,
) -> (u32, u32, u32, u32) {
    let aw = area.0.saturating_sub(y_labels + 2 * pad) as f64;
    let ah = area.1.saturating_sub(x_labels + 2 * pad) as f64;
    let s = (aw / units.0.max(1e-9)).min(ah / units.1.max(1e-9));
    let extra_w = (aw - units.0 * s).max(0.0).floor() as u32;
    let extra_h = (ah - units.1 * s).max(0.0).floor() as u32;
    (pad + extra_w / 2, pad + extra_w - extra_w / 2, pad + extra_h / 2, pad + extra_h - extra_h / 2)
}

/// A vertical colour bar over `0..=max` in `area`, its axis named `label` (with units).
pub fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    max: f64,
    label: &str,
    colour: impl Fn(f64) -> RGBColor,
    font: u32,
) -> Result<(), String> {
    colour_bar_range(area, (0.0, max), label, colour, font)
}

/// A vertical colour bar over `lo..=hi` in `area` (`colour` takes the position in it, 0…1), its
/// axis named `label` (with units).
pub fn colour_bar_range<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (lo, hi): (f64, f64),
    label: &str,
    colour: impl Fn(f64) -> RGBColor,
    font: u32,
) -> Result<(), String> {
    // Ticks on the right, the bar short of the axis: the bitmap backend draws tick labels a few
    // pixels left of where the SVG one does, which the gap keeps off the bar.
    let mut chart = ChartBuilder::on(area)
        .margin_top(10)
        .margin_bottom(10)
        .margin_left(4)
        .set_label_area_size(LabelAreaPosition::Right, font * 3 + 18)
        .build_cartesian_2d(0f64..1.35f64, lo..hi)
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .y_label_formatter(&tick)
        .y_labels(6)
        .label_style(("sans-serif", font))
        .axis_desc_style(("sans-serif", font))
        .draw()
        .map_err(e2s)?;
    const STEPS: usize = 128;
    chart
        .draw_series((0..STEPS).map(|i| {
            let (a, b) = (i as f64 / STEPS as f64, (i + 1) as f64 / STEPS as f64);
            Rectangle::new(
                [(0.0, lo + a * (hi - lo)), (1.0, lo + b * (hi - lo))],
                colour((a + b) / 2.0).filled(),
            )
        }))
        .map_err(e2s)?;
    chart
        .draw_series([Rectangle::new([(0.0, lo), (1.0, hi)], BLACK.stroke_width(1))])
        .map_err(e2s)?;
    Ok(())
}

/// Sizes of an image chart's axes: label areas (px), margin around the plot (px), tick and
/// axis-title font sizes.
pub struct ImageAxes {
    pub y_label: u32,
    pub x_label: u32,
    pub pad: u32,
    pub tick_font: u32,
    pub desc_font: u32,
}

/// The axes of a data chart in the figures' style: no light grid lines, ticks through
/// [`tick`], the axis descriptions `x_desc` and `y_desc`, tick labels at `font` px and the
/// descriptions one px larger.
pub fn axes<DB: DrawingBackend>(
    chart: &mut Chart<DB>,
    x_desc: &str,
    y_desc: &str,
    font: u32,
) -> Result<(), String> {
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", font))
        .axis_desc_style(("sans-serif", font + 1))
        .draw()
        .map_err(e2s)
}

/// A chart over the pixel box `[x0, x1) × [y0, y1)` in `area`, with square pixels, y growing
/// downwards as in images, and axes in px.
pub fn image_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    (x0, y0, x1, y1): (f64, f64, f64, f64),
    a: &ImageAxes,
) -> Result<Chart<'a, DB>, String> {
    let (ml, mr, mt, mb) =
        square_margins(area.dim_in_pixel(), a.y_label, a.x_label, (x1 - x0, y1 - y0), a.pad);
    let mut chart = ChartBuilder::on(area)
        .margin_left(ml)
        .margin_right(mr)
        .margin_top(mt)
        .margin_bottom(mb)
        .x_label_area_size(a.x_label)
        .y_label_area_size(a.y_label)
        .build_cartesian_2d(x0..x1, y1..y0)
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .x_desc("x (px)")
        .y_desc("y (px)")
        .label_style(("sans-serif", a.tick_font))
        .axis_desc_style(("sans-serif", a.desc_font))
        .draw()
        .map_err(e2s)?;
    Ok(chart)
}
