//! Time alignment of an event file with its annotations: which `--event-time-offset-us` puts
//! the events on the annotation clock, found from the data.
//!
//! A drone makes events where its box is. For a candidate offset Δ, the events at file time
//! `t_k + Δ` (one frame around each annotated frame time `t_k`) are counted inside each box and
//! in a ring around it (as wide as half the box, clipped to the sensor); the offset whose
//! density contrast `(inside − ring) / (inside + ring)` over the frames is highest wins.
//! Counting goes through a coarse histogram of the events (cells of [`AlignOptions::cell_px`]
//! pixels, bins of half a frame) with a summed-area table per bin, so every candidate costs
//! four lookups per box: one pass over the file, memory bounded by
//! [`AlignOptions::max_cells`] (bins merge pairwise when a recording is longer).
//!
//! Edges: only frames whose window lies inside the events' time range count, and a candidate
//! needs [`AlignOptions::min_frames`] of them. A drone that does not move, or boxes that
//! cover the whole sensor, give a flat contrast: the runner-up (the best candidate more than
//! 1 s away) is then close to the best, and the estimate is reported as not confident.

use crate::error::{Error, Result};
use crate::events::{EventBatch, EventSource, DEFAULT_BATCH};
use crate::fred::annotations::{frame_time_us, Annotations, FRAME_PERIOD_US};

/// Knobs of [`estimate_offset`]; the defaults suit FRED (1280×720, 30 fps, drones of 20–300 px).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AlignOptions {
    /// Side of a histogram cell, pixels.
    pub cell_px: u32,
    /// Annotated frames scored per candidate at most (spread evenly over the annotations).
    pub max_frames: usize,
    /// Frames inside the events' time range a candidate needs.
    pub min_frames: usize,
    /// Most histogram entries (cells × bins) kept; longer recordings merge bins pairwise.
    pub max_cells: usize,
    /// Least margin of the best contrast over the runner-up for a confident estimate.
    pub confident_margin: f64,
}

impl Default for AlignOptions {
    fn default() -> Self {
        AlignOptions {
            cell_px: 32,
            max_frames: 600,
            min_frames: 10,
            max_cells: 1 << 25,
            confident_margin: 0.1,
        }
    }
}

/// What [`estimate_offset`] found.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Alignment {
    /// The `--event-time-offset-us` that aligns the events: file time − offset = annotation time.
    pub offset_us: i64,
    /// Resolution of the offset (the histogram's bin), µs.
    pub resolution_us: i64,
    /// Density contrast inside the boxes vs their rings at the offset, in [−1, 1].
    pub contrast: f64,
    /// The best candidate more than 1 s away, and its contrast.
    pub runner_up: Option<(i64, f64)>,
    /// Frames that scored the offset.
    pub frames: usize,
    pub candidates: usize,
    pub confident: bool,
    /// Event times (as in the file, no shift) and annotation times, µs.
    pub events_us: (i64, i64),
    pub annotations_us: (i64, i64),
    pub events: u64,
}

/// Event counts per (bin, cell) with a zero first row and column, turned into summed-area tables.
struct Histogram {
    origin_us: i64,
    bin_us: i64,
    cols: usize,
    rows: usize,
    cell_px: u32,
    /// Most entries kept (bins merge pairwise beyond it).
    max_cells: usize,
    /// `bins × (rows + 1) × (cols + 1)`.
    counts: Vec<u32>,
}

impl Histogram {
    fn stride(&self) -> usize {
        (self.rows + 1) * (self.cols + 1)
    }

    fn bins(&self) -> usize {
        self.counts.len() / self.stride()
    }

    fn add(&mut self, b: &EventBatch) {
        let stride = self.stride();
        for i in 0..b.len() {
            let mut bin = ((b.t[i] - self.origin_us) / self.bin_us) as usize;
            // A later time (or a jump) that would pass the bound coarsens the bins first.
            while (bin + 1).saturating_mul(stride) > self.max_cells && bin > 0 {
                self.merge_pairs();
                bin = ((b.t[i] - self.origin_us) / self.bin_us) as usize;
            }
            if bin >= self.bins() {
                self.counts.resize((bin + 1) * stride, 0);
            }
            let (cx, cy) =
                (b.x[i] as usize / self.cell_px as usize, b.y[i] as usize / self.cell_px as usize);
            self.counts[bin * stride + (cy + 1) * (self.cols + 1) + cx + 1] += 1;
        }
    }

    /// Halve the time resolution: bins merge pairwise.
    fn merge_pairs(&mut self) {
        let stride = self.stride();
        let bins = self.bins();
        for j in 0..bins.div_ceil(2) {
            for c in 0..stride {
                let a = self.counts[2 * j * stride + c];
                let b = if 2 * j + 1 < bins { self.counts[(2 * j + 1) * stride + c] } else { 0 };
                self.counts[j * stride + c] = a + b;
            }
        }
        self.counts.truncate(bins.div_ceil(2) * stride);
        self.bin_us *= 2;
    }

    fn integrate(&mut self) {
        let (w, stride) = (self.cols + 1, self.stride());
        for bin in self.counts.chunks_exact_mut(stride) {
            for r in 1..=self.rows {
                for c in 1..=self.cols {
                    bin[r * w + c] +=
                        bin[(r - 1) * w + c] + bin[r * w + c - 1] - bin[(r - 1) * w + c - 1];
                }
            }
        }
    }

    /// Events of bin `bin` in cells `[c0, c1) × [r0, r1)`.
    fn rect(&self, bin: usize, (c0, r0, c1, r1): (usize, usize, usize, usize)) -> u64 {
        let (w, base) = (self.cols + 1, bin * self.stride());
        let at = |r: usize, c: usize| self.counts[base + r * w + c] as u64;
        at(r1, c1) + at(r0, c0) - at(r0, c1) - at(r1, c0)
    }
}

/// One scored box: its cells and its ring's bounding cells, and both areas in cells.
struct Probe {
    t_us: i64,
    inner: (usize, usize, usize, usize),
    outer: (usize, usize, usize, usize),
    inner_area: u64,
    ring_area: u64,
}

fn probes(annotations: &Annotations, h: &Histogram, max_frames: usize) -> Vec<Probe> {
    let mut frames: Vec<(i64, crate::fred::annotations::BBox)> =
        annotations.tracks.iter().flat_map(|t| t.frames.iter().map(|f| (f.k, f.bbox))).collect();
    frames.sort_by_key(|f| f.0);
    let step = frames.len().div_ceil(max_frames.max(1)).max(1);
    let cell = h.cell_px as f64;
    let clamp = |v: f64, n: usize| (v.max(0.0) as usize).min(n);
    frames
        .iter()
        .step_by(step)
        .filter_map(|(k, b)| {
            let (c0, c1) =
                (clamp((b.x1 / cell).floor(), h.cols), clamp((b.x2 / cell).ceil(), h.cols));
            let (r0, r1) =
                (clamp((b.y1 / cell).floor(), h.rows), clamp((b.y2 / cell).ceil(), h.rows));
            if c1 <= c0 || r1 <= r0 {
                return None;
            }
            let pad = ((c1 - c0).max(r1 - r0)).div_ceil(2).max(1);
            let outer = (
                c0.saturating_sub(pad),
                r0.saturating_sub(pad),
                (c1 + pad).min(h.cols),
                (r1 + pad).min(h.rows),
            );
            let area = |(a, b, c, d): (usize, usize, usize, usize)| ((c - a) * (d - b)) as u64;
            let ring_area = area(outer) - area((c0, r0, c1, r1));
            (ring_area > 0).then(|| Probe {
                t_us: frame_time_us(*k),
                inner: (c0, r0, c1, r1),
                outer,
                inner_area: area((c0, r0, c1, r1)),
                ring_area,
            })
        })
        .collect()
}

/// Stream `source` once (its times as the file stores them: open it without a time shift) and
/// find the offset that puts its events on the annotations' clock.
pub fn estimate_offset(
    source: &mut dyn EventSource,
    annotations: &Annotations,
    path: &std::path::Path,
    opts: &AlignOptions,
) -> Result<Alignment> {
    let ann_times: Vec<i64> = annotations
        .tracks
        .iter()
        .flat_map(|t| t.frames.iter().map(|f| frame_time_us(f.k)))
        .collect();
    let (Some(&a0), Some(&a1)) = (ann_times.iter().min(), ann_times.iter().max()) else {
        return Err(Error::Usage("align: the annotations have no boxes".into()));
    };
    let g = source.geometry();
    let cell_px = opts.cell_px.max(1);
    let (cols, rows) = (g.width.div_ceil(cell_px) as usize, g.height.div_ceil(cell_px) as usize);
    let mut h = Histogram {
        origin_us: 0,
        bin_us: FRAME_PERIOD_US / 2,
        cols,
        rows,
        cell_px,
        max_cells: opts.max_cells,
        counts: Vec::new(),
    };
    let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
    let (mut e0, mut e1, mut n) = (i64::MAX, i64::MIN, 0u64);
    let mut started = false;
    while source.next_batch(&mut b, DEFAULT_BATCH)? {
        crate::cancel::check()?;
        let Some(&first) = b.t.first() else { continue };
        if !started {
            // A margin before the first event: times step back a little in real files.
            h.origin_us = first - 1_000_000;
            started = true;
        }
        // Events before the origin (a step back of over 1 s) are left out of the histogram.
        let lo = b.t.iter().copied().min().unwrap_or(first);
        if lo < h.origin_us {
            let keep: Vec<usize> = (0..b.len()).filter(|&i| b.t[i] >= h.origin_us).collect();
            let mut kept = EventBatch::with_capacity(keep.len());
            for i in keep {
                kept.push(b.get(i));
            }
            b = kept;
        }
        for &t in &b.t {
            e0 = e0.min(t);
            e1 = e1.max(t);
        }
        n += b.len() as u64;
        h.add(&b);
    }
    if n == 0 {
        return Err(Error::Usage(format!("align: {} has no events", path.display())));
    }
    h.integrate();
    let probes = probes(annotations, &h, opts.max_frames);
    let window_bins = (FRAME_PERIOD_US / h.bin_us).max(1) as usize;
    let window_us = window_bins as i64 * h.bin_us;
    // Every offset at which at least one frame's window lies inside the events.
    let lo = e0 - a1;
    let hi = e1 - a0;
    let mut best: Option<(i64, f64, usize)> = None;
    let mut scores: Vec<(i64, f64)> = Vec::new();
    let mut delta = lo - lo.rem_euclid(h.bin_us);
    while delta <= hi {
        crate::cancel::check()?;
        let (mut s_in, mut a_in, mut s_ring, mut a_ring, mut frames) =
            (0u64, 0u64, 0u64, 0u64, 0usize);
        for p in &probes {
            let start = p.t_us + delta - window_us / 2;
            if start < e0 || start + window_us > e1 {
                continue;
            }
            let first = ((start - h.origin_us) / h.bin_us) as usize;
            if first + window_bins > h.bins() {
                continue;
            }
            frames += 1;
            for bin in first..first + window_bins {
                let inside = h.rect(bin, p.inner);
                s_in += inside;
                s_ring += h.rect(bin, p.outer) - inside;
            }
            a_in += p.inner_area;
            a_ring += p.ring_area;
        }
        if frames >= opts.min_frames.min(probes.len()).max(1) && a_in > 0 && a_ring > 0 {
            let (d_in, d_ring) = (s_in as f64 / a_in as f64, s_ring as f64 / a_ring as f64);
            let contrast =
                if d_in + d_ring > 0.0 { (d_in - d_ring) / (d_in + d_ring) } else { 0.0 };
            scores.push((delta, contrast));
            if best.is_none_or(|(_, c, _)| contrast > c) {
                best = Some((delta, contrast, frames));
            }
        }
        delta += h.bin_us;
    }
    let Some((offset, contrast, frames)) = best else {
        return Err(Error::Usage(format!(
            "align: no offset puts {} annotated frames inside the events of {} ({:.3}–{:.3} s; annotations {:.3}–{:.3} s)",
            opts.min_frames,
            path.display(),
            e0 as f64 * 1e-6,
            e1 as f64 * 1e-6,
            a0 as f64 * 1e-6,
            a1 as f64 * 1e-6
        )));
    };
    let runner_up = scores
        .iter()
        .filter(|(d, _)| (d - offset).abs() > 1_000_000)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .copied();
    let confident =
        contrast > 0.0 && runner_up.is_none_or(|(_, c)| contrast - c >= opts.confident_margin);
    Ok(Alignment {
        offset_us: offset,
        resolution_us: h.bin_us,
        contrast,
        runner_up,
        frames,
        candidates: scores.len(),
        confident,
        events_us: (e0, e1),
        annotations_us: (a0, a1),
        events: n,
    })
}

/// The default RPM window's length (`RpmConfig::window_us`): a frame up to this long after the
/// last event still sees events.
const WINDOW_REACH_US: i64 = 100_000;

/// How an event file's time range meets its annotations: an error when no annotated frame's
/// RPM window can hold an event (they are on another clock) unless the user gave an offset (then a
/// warning), a warning when more than a second of annotated frames lies outside, else nothing.
/// `events_us` are the first and last event times after the shift in use.
pub fn check_overlap(
    events_us: (i64, i64),
    annotations: &Annotations,
    path: &std::path::Path,
    offset_given: bool,
) -> Result<Option<String>> {
    let times: Vec<i64> = annotations
        .tracks
        .iter()
        .flat_map(|t| t.frames.iter().map(|f| frame_time_us(f.k)))
        .collect();
    let (Some(&a0), Some(&a1)) = (times.iter().min(), times.iter().max()) else { return Ok(None) };
    let (e0, e1) = (events_us.0.min(events_us.1), events_us.0.max(events_us.1));
    // A frame counts when its RPM window `(t_k − 100 ms, t_k]` (docs/method.md §2, the default
    // window) can hold events, with one frame period of slack before the first event.
    let inside =
        times.iter().filter(|&&t| t >= e0 - FRAME_PERIOD_US && t <= e1 + WINDOW_REACH_US).count();
    let s = |us: i64| format!("{:.3}", us as f64 * 1e-6);
    let ranges = format!("events {} .. {} s, annotations {} .. {} s", s(e0), s(e1), s(a0), s(a1));
    if inside == 0 {
        let msg = format!(
            "event times and annotation times do not overlap ({ranges}): the events are on another clock; \
             `rotorcast align` estimates the --event-time-offset-us to use"
        );
        if offset_given {
            return Ok(Some(format!("{}: {msg} (with the offset given)", path.display())));
        }
        return Err(Error::Misaligned { path: path.to_path_buf(), msg });
    }
    // Frames outside the events' times beyond a second's worth (30 frames) at either end.
    if times.len() - inside > 30 {
        return Ok(Some(format!(
            "{}: {} of {} annotated frames lie outside the events' times ({ranges}; truncated event file or wrong time offset?)",
            path.display(),
            times.len() - inside,
            times.len()
        )));
    }
    Ok(None)
}
