//! Stage 4, clustering: candidate pixels into rotor discs, discs into drones.
//!
//! **Discs.** The sensor is divided into square cells of `cell_px`; a cell holding a candidate
//! is on. Discs are the 8-connected components of the on cells, labelled in ascending cell
//! order (breadth first), so the labels do not depend on anything but the mask. A disc keeps its
//! candidate pixels' count, period sums, pixel bounding box and phase coherence (stage 3). A disc
//! with fewer than `min_disc_pixels` pixels is dropped (speckle, hot pixels that came in pairs),
//! and one of at least `coherence_min_pixels` with coherence ≥ `coherence_max` is a lamp and
//! dropped. Smaller discs are judged with their drone: a few pixels of a rotor (a fast drone's
//! disc is only partly steady yet) can have phases close together by chance, since `R` of `N`
//! random phases is about `1/√N`.
//!
//! **Drones.** Two discs belong to the same drone when the gap between their boxes (the larger
//! of the horizontal and vertical gaps, 0 when they overlap) is at most `group_gap` times the
//! longer side of the larger disc and their mean frequencies differ by at most
//! `group_freq_tolerance` of the higher one; drones are the transitive closure (union-find).
//! A drone's box is the union of its discs' boxes, kept when it has `min_drone_pixels` pixels
//! and the coherence over all its discs' pixels is below `coherence_max` (each pixel's phase
//! at its own disc's period).
//! Drones are listed by their box's (x1, y1).

use super::candidates::Candidate;
use super::config::DetectConfig;
use super::flicker::PhaseSum;

use crate::events::Geometry;

/// A box in whole pixels, `[x1, x2) × [y1, y2)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct PixelBox {
    pub x1: u32,
    pub y1: u32,
    pub x2: u32,
    pub y2: u32,
}

impl PixelBox {
    fn point(x: u32, y: u32) -> Self {
        PixelBox { x1: x, y1: y, x2: x + 1, y2: y + 1 }
    }
    fn include(&mut self, o: &PixelBox) {
        self.x1 = self.x1.min(o.x1);
        self.y1 = self.y1.min(o.y1);
        self.x2 = self.x2.max(o.x2);
        self.y2 = self.y2.max(o.y2);
    }
    pub fn longer_side(&self) -> u32 {
        (self.x2 - self.x1).max(self.y2 - self.y1)
    }
    /// The larger of the horizontal and vertical gaps between the boxes, 0 when they overlap.
    pub fn gap(&self, o: &PixelBox) -> u32 {
        let gx = self.x1.saturating_sub(o.x2).max(o.x1.saturating_sub(self.x2));
        let gy = self.y1.saturating_sub(o.y2).max(o.y1.saturating_sub(self.y2));
        gx.max(gy)
    }
}

/// One rotor disc (a component of candidate cells).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Disc {
    pub bbox: PixelBox,
    pub pixels: u32,
    /// Σ periods and Σ period lengths (µs) over its pixels' windows.
    pub periods: u64,
    pub period_sum: u64,
    /// Phase coherence `R` (stage 3).
    pub coherence: f64,
    /// The phase sums behind `coherence`.
    #[serde(skip)]
    pub phase: PhaseSum,
}

impl Disc {
    /// Mean blade-pass frequency, Hz.
    pub fn frequency_hz(&self) -> f64 {
        if self.period_sum == 0 {
            0.0
        } else {
            self.periods as f64 * 1e6 / self.period_sum as f64
        }
    }
}

/// One drone found in a frame.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Drone {
    pub bbox: PixelBox,
    pub pixels: u32,
    pub discs: u32,
    /// Mean blade-pass frequency over its discs' periods, Hz.
    pub frequency_hz: f64,
}

/// What one frame's clustering dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClusterCounts {
    pub discs: usize,
    pub small_discs: usize,
    pub flicker_discs: usize,
    pub small_drones: usize,
}

/// Reusable per-sensor cell labels (stamped per frame, so nothing is cleared between frames).
pub struct Clusterer {
    cell_px: u32,
    cells_w: u32,
    cells_h: u32,
    stamp: Vec<u32>,
    label: Vec<u32>,
    frame: u32,
}

const UNLABELLED: u32 = u32::MAX;

impl Clusterer {
    pub fn new(g: Geometry, cfg: &DetectConfig) -> Self {
        let cell_px = cfg.cell_px.max(1);
        let cells_w = g.width.div_ceil(cell_px);
        let cells_h = g.height.div_ceil(cell_px);
        let n = cells_w as usize * cells_h as usize;
        Clusterer {
            cell_px,
            cells_w,
            cells_h,
            stamp: vec![0; n],
            label: vec![UNLABELLED; n],
            frame: 0,
        }
    }

    /// Discs of one frame's candidates: all of them (before the size and coherence filters),
    /// with each candidate's disc index in `of`.
    pub fn discs(&mut self, cands: &[Candidate], of: &mut Vec<u32>) -> Vec<Disc> {
        self.frame = self.frame.wrapping_add(1);
        if self.frame == 0 {
            // The stamps wrapped: clear them once every 2³² frames.
            self.stamp.fill(0);
            self.frame = 1;
        }
        let frame = self.frame;
        let mut cells: Vec<u32> = Vec::new();
        for c in cands {
            let cell = (c.y / self.cell_px) * self.cells_w + c.x / self.cell_px;
            if self.stamp[cell as usize] != frame {
                self.stamp[cell as usize] = frame;
                self.label[cell as usize] = UNLABELLED;
                cells.push(cell);
            }
        }
        cells.sort_unstable();
        let mut n_discs = 0u32;
        let mut queue = Vec::new();
        for &start in &cells {
            if self.label[start as usize] != UNLABELLED {
                continue;
            }
            self.label[start as usize] = n_discs;
            queue.clear();
            queue.push(start);
            while let Some(cell) = queue.pop() {
                let (cx, cy) = ((cell % self.cells_w) as i64, (cell / self.cells_w) as i64);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (nx, ny) = (cx + dx, cy + dy);
                        if nx < 0
                            || ny < 0
                            || nx >= self.cells_w as i64
                            || ny >= self.cells_h as i64
                        {
                            continue;
                        }
                        let nc = (ny * self.cells_w as i64 + nx) as usize;
                        if self.stamp[nc] == frame && self.label[nc] == UNLABELLED {
                            self.label[nc] = n_discs;
                            queue.push(nc as u32);
                        }
                    }
                }
            }
            n_discs += 1;
        }
        // Every label has at least one candidate, so no box stays empty.
        let empty = PixelBox { x1: u32::MAX, y1: u32::MAX, x2: 0, y2: 0 };
        let mut discs = vec![
            Disc {
                bbox: empty,
                pixels: 0,
                periods: 0,
                period_sum: 0,
                coherence: 0.0,
                phase: PhaseSum::default()
            };
            n_discs as usize
        ];
        of.clear();
        for c in cands {
            let d = self.label[((c.y / self.cell_px) * self.cells_w + c.x / self.cell_px) as usize];
            of.push(d);
            let b = PixelBox::point(c.x, c.y);
            let disc = &mut discs[d as usize];
            disc.bbox.include(&b);
            disc.pixels += 1;
            disc.periods += c.stats.periods as u64;
            disc.period_sum += c.stats.sum as u64;
        }
        // Coherence needs each disc's mean period: a second pass over the candidates.
        let mut phase = vec![PhaseSum::default(); discs.len()];
        for (c, &d) in cands.iter().zip(of.iter()) {
            let disc = &discs[d as usize];
            phase[d as usize].add(c.age, disc.period_sum as f64 / disc.periods.max(1) as f64);
        }
        for (disc, p) in discs.iter_mut().zip(&phase) {
            disc.coherence = p.resultant();
            disc.phase = *p;
        }
        discs
    }
}

/// What the disc filters decide about one disc.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiscVerdict {
    /// Grouped into drones (which may still be dropped as a whole).
    Kept,
    /// Fewer than `min_disc_pixels` pixels.
    Small,
    /// At least `coherence_min_pixels` pixels in phase (coherence ≥ `coherence_max`): a lamp.
    Flicker,
}

/// The size and flicker filters of one disc.
pub fn disc_verdict(d: &Disc, cfg: &DetectConfig) -> DiscVerdict {
    if d.pixels < cfg.min_disc_pixels {
        DiscVerdict::Small
    } else if d.pixels >= cfg.coherence_min_pixels && d.coherence >= cfg.coherence_max {
        DiscVerdict::Flicker
    } else {
        DiscVerdict::Kept
    }
}

/// Stage 4 after the discs: the size and flicker filters, then grouping into drones.
pub fn drones(discs: &[Disc], cfg: &DetectConfig) -> (Vec<Drone>, ClusterCounts) {
    let mut counts = ClusterCounts { discs: discs.len(), ..ClusterCounts::default() };
    let mut kept: Vec<&Disc> = Vec::new();
    for d in discs {
        match disc_verdict(d, cfg) {
            DiscVerdict::Small => counts.small_discs += 1,
            DiscVerdict::Flicker => counts.flicker_discs += 1,
            DiscVerdict::Kept => kept.push(d),
        }
    }
    let mut parent: Vec<usize> = (0..kept.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for i in 0..kept.len() {
        for j in i + 1..kept.len() {
            let (a, b) = (kept[i], kept[j]);
            let reach = cfg.group_gap * a.bbox.longer_side().max(b.bbox.longer_side()) as f64;
            let (fa, fb) = (a.frequency_hz(), b.frequency_hz());
            let similar = (fa - fb).abs() <= cfg.group_freq_tolerance * fa.max(fb);
            if a.bbox.gap(&b.bbox) as f64 <= reach && similar {
                let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                parent[ri.max(rj)] = ri.min(rj);
            }
        }
    }
    let mut out: Vec<(usize, Drone, u64, u64, PhaseSum)> = Vec::new();
    for (i, d) in kept.iter().enumerate() {
        let r = root(&mut parent, i);
        match out.iter_mut().find(|(g, ..)| *g == r) {
            Some((_, drone, n, s, ph)) => {
                drone.bbox.include(&d.bbox);
                drone.pixels += d.pixels;
                drone.discs += 1;
                *n += d.periods;
                *s += d.period_sum;
                ph.cos += d.phase.cos;
                ph.sin += d.phase.sin;
                ph.n += d.phase.n;
            }
            None => out.push((
                r,
                Drone { bbox: d.bbox, pixels: d.pixels, discs: 1, frequency_hz: 0.0 },
                d.periods,
                d.period_sum,
                d.phase,
            )),
        }
    }
    let mut drones: Vec<Drone> = Vec::new();
    for (_, mut d, n, s, ph) in out {
        if d.pixels < cfg.min_drone_pixels {
            counts.small_drones += 1;
            continue;
        }
        if ph.resultant() >= cfg.coherence_max {
            counts.flicker_discs += d.discs as usize;
            continue;
        }
        d.frequency_hz = if s == 0 { 0.0 } else { n as f64 * 1e6 / s as f64 };
        drones.push(d);
    }
    drones.sort_by_key(|d| (d.bbox.x1, d.bbox.y1, d.bbox.x2, d.bbox.y2));
    (drones, counts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::freq_map::WindowStats;

    fn cand(x: u32, y: u32, period: u32, age: u32) -> Candidate {
        Candidate { x, y, stats: WindowStats { periods: 4, steady: 4, sum: 4 * period }, age }
    }

    /// A filled square of candidates with phases spread by position (not coherent).
    fn square(x0: u32, y0: u32, side: u32, period: u32) -> Vec<Candidate> {
        let mut v = Vec::new();
        for y in y0..y0 + side {
            for x in x0..x0 + side {
                v.push(cand(x, y, period, (x * 7919 + y * 104_729) % period));
            }
        }
        v
    }

    fn run(cands: &[Candidate]) -> (Vec<Disc>, Vec<Drone>, ClusterCounts) {
        let cfg = DetectConfig::default();
        let mut cl = Clusterer::new(Geometry { width: 200, height: 100 }, &cfg);
        let mut of = Vec::new();
        let discs = cl.discs(cands, &mut of);
        let (drones, counts) = drones(&discs, &cfg);
        (discs, drones, counts)
    }

    #[test]
    fn nearby_discs_of_similar_frequency_make_one_drone_and_far_ones_two() {
        // Two 12×12 discs 4 px apart (gap ≤ 0.5·12) at 200 Hz: one drone; a third far away: another.
        // (Cells of 4 px: 8..19 and 24..35 are in cells 2–4 and 6–8, not adjacent.)
        let mut c = square(8, 10, 12, 5000);
        c.extend(square(24, 10, 12, 5000));
        c.extend(square(100, 50, 12, 5000));
        let (discs, drones, counts) = run(&c);
        assert_eq!(discs.len(), 3);
        assert_eq!(counts, ClusterCounts { discs: 3, ..Default::default() });
        assert_eq!(drones.len(), 2);
        assert_eq!(drones[0].bbox, PixelBox { x1: 8, y1: 10, x2: 36, y2: 22 });
        assert_eq!((drones[0].discs, drones[0].pixels), (2, 288));
        assert!((drones[0].frequency_hz - 200.0).abs() < 1e-9);
        assert_eq!(drones[1].bbox, PixelBox { x1: 100, y1: 50, x2: 112, y2: 62 });
        // 5 px apart (gap 5 > 0.5·8 for 8-px discs): not grouped.
        let mut c = square(8, 10, 8, 5000);
        c.extend(square(21, 10, 8, 5000));
        assert_eq!(run(&c).1.len(), 2);
    }

    #[test]
    fn discs_do_not_depend_on_the_order_of_the_candidates() {
        // Candidates arrive in tile order, which need not be the cells' label order.
        let mut c = square(8, 10, 12, 5000);
        c.extend(square(100, 50, 12, 5000));
        let forward = run(&c).0;
        c.reverse();
        assert_eq!(
            run(&c).0.iter().map(|d| (d.bbox, d.pixels)).collect::<Vec<_>>(),
            forward.iter().map(|d| (d.bbox, d.pixels)).collect::<Vec<_>>()
        );
        assert_eq!(forward[0].bbox, PixelBox { x1: 8, y1: 10, x2: 20, y2: 22 });
    }

    #[test]
    fn different_frequencies_small_discs_and_lamps_are_kept_apart_or_dropped() {
        // Same spacing but 200 Hz against 400 Hz: two drones.
        let mut c = square(8, 10, 12, 5000);
        c.extend(square(24, 10, 12, 2500));
        assert_eq!(run(&c).1.len(), 2);
        // A 3×3 speckle is too small; a coherent (all ages equal) 8×8 patch is a lamp.
        let mut c = square(10, 10, 3, 5000);
        c.extend((0..64).map(|i| cand(60 + i % 8, 60 + i / 8, 10_000, 1234)));
        let (discs, drones, counts) = run(&c);
        assert_eq!(discs.len(), 2);
        assert!(discs[1].coherence > 0.999);
        assert!(drones.is_empty());
        assert_eq!((counts.small_discs, counts.flicker_discs), (1, 1));
    }

    #[test]
    fn small_discs_are_judged_for_flicker_with_their_drone() {
        // A coherent 5×5 patch (25 px: over min_disc_pixels, under coherence_min_pixels)
        // passes the disc test and is rejected as a drone; the same patch with spread phases
        // is a drone.
        let lamp: Vec<Candidate> =
            (0..25).map(|i| cand(60 + i % 5, 60 + i / 5, 10_000, 77)).collect();
        let (discs, drones, counts) = run(&lamp);
        assert_eq!((discs.len(), discs[0].pixels), (1, 25));
        assert!(discs[0].coherence > 0.999);
        assert!(drones.is_empty());
        assert_eq!((counts.small_discs, counts.flicker_discs), (0, 1));
        let (_, drones, _) = run(&square(60, 60, 5, 10_000));
        assert_eq!(drones.len(), 1);
    }

    #[test]
    fn cells_bridge_small_holes_and_box_gaps_are_chebyshev() {
        // Two pixels 3 px apart in x fall in adjacent 4-px cells: one component.
        let (discs, ..) = run(&[cand(3, 0, 5000, 0), cand(6, 0, 5000, 0)]);
        assert_eq!(discs.len(), 1);
        let a = PixelBox { x1: 0, y1: 0, x2: 10, y2: 10 };
        assert_eq!(a.gap(&PixelBox { x1: 13, y1: 12, x2: 20, y2: 20 }), 3);
        assert_eq!(a.gap(&PixelBox { x1: 5, y1: 5, x2: 20, y2: 20 }), 0);
    }
}
