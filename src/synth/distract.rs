//! Distractors: scene content that produces events but is no drone, for testing detectors
//! against the classic false positives.
//!
//! - **Lamps**: static discs whose brightness follows rectified mains, `base + amp·|sin θ(t)|`
//!   with `θ = 2π·f_mains·t + phase`, so they flicker at `2·f_mains` (100 or 120 Hz). Every
//!   pixel of a lamp sees the same waveform (edge pixels a weaker one, by their coverage), so
//!   the whole lamp fires in phase: ON events while the brightness rises (θ mod π in [0, π/2)),
//!   OFF while it falls.
//! - **Movers**: dark capsules crossing the sky with no rotating part: a *bird* gliding in a
//!   straight line, a *branch* swinging slowly (below 1 Hz) from a pivot at the sensor's edge.
//!
//! Lamps are placed clear of every drone's box at every frame where the sensor leaves room.

use super::rng::Rng;
use crate::events::Geometry;
use crate::fred::annotations::BBox;
use std::f64::consts::{PI, TAU};

/// A flickering lamp.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Lamp {
    /// Distractor id (unique in the sequence, shared with movers; see `distractors.csv`).
    pub id: u32,
    pub cx: f64,
    pub cy: f64,
    pub radius: f64,
    /// Mains frequency, Hz (50 or 60): the brightness flickers at twice this.
    pub mains_hz: f64,
    /// Mains phase at t = 0 (rad).
    pub phase: f64,
    /// Peak brightness relative to the sky, and modulation depth (dimmest = peak·(1 − depth)).
    pub peak: f64,
    pub depth: f64,
}

impl Lamp {
    /// Flicker (brightness) frequency, Hz.
    pub fn flicker_hz(&self) -> f64 {
        2.0 * self.mains_hz
    }

    /// The waveform's phase at time `t_s`: the brightness is lowest where it is a multiple of π.
    pub fn theta(&self, t_s: f64) -> f64 {
        TAU * self.mains_hz * t_s + self.phase
    }

    /// Fraction of pixel (x, y) the disc covers (from the distance of the pixel centre, as the
    /// drone bodies are anti-aliased).
    pub fn coverage(&self, x: u32, y: u32) -> f64 {
        let d = (x as f64 + 0.5 - self.cx).hypot(y as f64 + 0.5 - self.cy) - self.radius;
        (0.5 - d).clamp(0.0, 1.0)
    }

    /// Brightness of a pixel with coverage `cov`, relative to the sky: `base + amp·|sin θ|`.
    pub fn levels(&self, cov: f64) -> (f64, f64) {
        let base = 1.0 - cov + cov * self.peak * (1.0 - self.depth);
        (base, cov * self.peak * self.depth)
    }

    /// Whole-pixel box of every pixel the lamp covers, clipped to the sensor.
    pub fn bbox(&self, g: Geometry) -> Option<BBox> {
        clip_box(
            (self.cx - self.radius - 0.5).floor(),
            (self.cy - self.radius - 0.5).floor(),
            (self.cx + self.radius + 0.5).ceil(),
            (self.cy + self.radius + 0.5).ceil(),
            g,
        )
    }
}

/// How a mover moves.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub enum MoverMotion {
    /// A bird: a capsule of half-length `half_length` along its velocity, centred at `mid` at
    /// time `t_mid` (px, px/s, s).
    Glide { mid: (f64, f64), velocity: (f64, f64), t_mid: f64, half_length: f64 },
    /// A branch: a capsule from `pivot` of `length` px at angle `angle + swing·sin(2π·hz·t + phase)`.
    Swing { pivot: (f64, f64), length: f64, angle: f64, swing: f64, hz: f64, phase: f64 },
}

/// A moving object with no rotating part.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Mover {
    pub id: u32,
    pub motion: MoverMotion,
    /// Capsule radius, px.
    pub radius: f64,
    /// Brightness relative to the sky (darker: < 1).
    pub brightness: f64,
}

impl Mover {
    /// `bird` or `branch`, as `distractors.csv` names it.
    pub fn kind(&self) -> &'static str {
        match self.motion {
            MoverMotion::Glide { .. } => "bird",
            MoverMotion::Swing { .. } => "branch",
        }
    }

    /// The capsule's axis at time `t_s`: `[ax, ay, bx, by]`.
    pub fn segment(&self, t_s: f64) -> [f64; 4] {
        match self.motion {
            MoverMotion::Glide { mid, velocity, t_mid, half_length } => {
                let (cx, cy) =
                    (mid.0 + velocity.0 * (t_s - t_mid), mid.1 + velocity.1 * (t_s - t_mid));
                let v = velocity.0.hypot(velocity.1).max(1e-9);
                let (hx, hy) = (half_length * velocity.0 / v, half_length * velocity.1 / v);
                [cx - hx, cy - hy, cx + hx, cy + hy]
            }
            MoverMotion::Swing { pivot, length, angle, swing, hz, phase } => {
                let a = angle + swing * (TAU * hz * t_s + phase).sin();
                [pivot.0, pivot.1, pivot.0 + length * a.cos(), pivot.1 + length * a.sin()]
            }
        }
    }

    /// Fraction of pixel (x, y) the capsule with axis `seg` covers.
    #[inline]
    pub fn coverage(&self, seg: &[f64; 4], x: u32, y: u32) -> f64 {
        let d = segment_distance(x as f64 + 0.5, y as f64 + 0.5, seg) - self.radius;
        (0.5 - d).clamp(0.0, 1.0)
    }

    /// Whole-pixel box of every pixel the mover covers at `t_s`, clipped to the sensor; None
    /// when it is out of view.
    pub fn bbox(&self, t_s: f64, g: Geometry) -> Option<BBox> {
        let [ax, ay, bx, by] = self.segment(t_s);
        let r = self.radius + 0.5;
        clip_box(
            (ax.min(bx) - r).floor(),
            (ay.min(by) - r).floor(),
            (ax.max(bx) + r).ceil(),
            (ay.max(by) + r).ceil(),
            g,
        )
    }
}

fn clip_box(x1: f64, y1: f64, x2: f64, y2: f64, g: Geometry) -> Option<BBox> {
    let (x1, y1) = (x1.max(0.0), y1.max(0.0));
    let (x2, y2) = (x2.min(g.width as f64), y2.min(g.height as f64));
    (x2 > x1 && y2 > y1).then_some(BBox { x1, y1, x2, y2 })
}

/// Distance from point p to the segment `[ax, ay, bx, by]`.
#[inline]
pub fn segment_distance(px: f64, py: f64, s: &[f64; 4]) -> f64 {
    let (dx, dy) = (s[2] - s[0], s[3] - s[1]);
    let (qx, qy) = (px - s[0], py - s[1]);
    let l2 = dx * dx + dy * dy;
    let h = if l2 > 0.0 { ((qx * dx + qy * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let (ex, ey) = (qx - h * dx, qy - h * dy);
    // Not `hypot`: this runs per pixel per slice, and the libm call is several times slower.
    (ex * ex + ey * ey).sqrt()
}

/// The x range `[lo, hi]` of the row `y` inside the capsule of axis `s` and radius `r`
/// (capsules are convex, so it is one interval: the hull of the two end discs and the slab).
pub fn capsule_row(s: &[f64; 4], r: f64, y: f64) -> Option<(f64, f64)> {
    let [ax, ay, bx, by] = *s;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (cx, cy) in [(ax, ay), (bx, by)] {
        let dy = y - cy;
        if dy.abs() <= r {
            let h = (r * r - dy * dy).sqrt();
            lo = lo.min(cx - h);
            hi = hi.max(cx + h);
        }
    }
    let len = (bx - ax).hypot(by - ay);
    if len > 1e-9 {
        let (ux, uy) = ((bx - ax) / len, (by - ay) / len);
        // Slab: |n·(p − a)| ≤ r and 0 ≤ u·(p − a) ≤ len, each linear in x on this row.
        let (mut a, mut b) = (f64::NEG_INFINITY, f64::INFINITY);
        for (k, c, l, h) in
            [(-uy, ux * (y - ay) + uy * ax, -r, r), (ux, uy * (y - ay) - ux * ax, 0.0, len)]
        {
            if k.abs() < 1e-12 {
                if c < l || c > h {
                    (a, b) = (f64::INFINITY, f64::NEG_INFINITY);
                }
            } else {
                let (p, q) = ((l - c) / k, (h - c) / k);
                a = a.max(p.min(q));
                b = b.min(p.max(q));
            }
        }
        if a <= b {
            lo = lo.min(a);
            hi = hi.max(b);
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// Draw the scene's lamps, clear of `avoid` (drone boxes `(x1, y1, x2, y2)` over all frames)
/// and of each other by 4 px where possible: a lamp is redrawn up to 50 times and the draw
/// that meets the fewest boxes is kept.
pub fn draw_lamps(
    count: usize,
    geometry: Geometry,
    rng: &mut Rng,
    avoid: &[(f64, f64, f64, f64)],
    first_id: u32,
) -> Vec<Lamp> {
    let (w, h) = (geometry.width as f64, geometry.height as f64);
    let mut lamps: Vec<Lamp> = Vec::with_capacity(count);
    for i in 0..count {
        let mut best: Option<(usize, Lamp)> = None;
        for _ in 0..50 {
            // Log-uniform radius: small lamps are the common case, and a 40 px lamp alone
            // gives millions of events per second.
            let radius = (3f64.ln() + rng.f64() * (40f64 / 3.0).ln()).exp();
            let lamp = Lamp {
                id: first_id + i as u32,
                cx: rng.range(0.0, w),
                cy: rng.range(0.0, h),
                radius,
                mains_hz: if rng.chance(0.5) { 50.0 } else { 60.0 },
                phase: rng.range(0.0, TAU),
                peak: rng.range(2.0, 8.0),
                depth: rng.range(0.6, 0.95),
            };
            let m = radius + 4.5;
            let (x1, y1, x2, y2) = (lamp.cx - m, lamp.cy - m, lamp.cx + m, lamp.cy + m);
            let meets = |b: &(f64, f64, f64, f64)| x1 < b.2 && b.0 < x2 && y1 < b.3 && b.1 < y2;
            let others = lamps.iter().map(|l| {
                let r = l.radius + 0.5;
                (l.cx - r, l.cy - r, l.cx + r, l.cy + r)
            });
            let n = avoid.iter().filter(|b| meets(b)).count() + others.filter(|b| meets(b)).count();
            if best.as_ref().is_none_or(|(bn, _)| n < *bn) {
                best = Some((n, lamp));
            }
            if n == 0 {
                break;
            }
        }
        if let Some((_, l)) = best {
            lamps.push(l);
        }
    }
    lamps
}

/// Draw the scene's movers: about half birds, half branches.
pub fn draw_movers(
    count: usize,
    geometry: Geometry,
    duration_s: f64,
    rng: &mut Rng,
    first_id: u32,
) -> Vec<Mover> {
    let (w, h) = (geometry.width as f64, geometry.height as f64);
    let dur = duration_s;
    (0..count)
        .map(|i| {
            let radius = rng.range(1.5, 4.0);
            let brightness = rng.range(0.1, 0.4);
            let motion = if rng.chance(0.5) {
                let a = rng.range(0.0, TAU);
                let speed = rng.range(60.0, 300.0);
                MoverMotion::Glide {
                    mid: (rng.range(0.1 * w, 0.9 * w), rng.range(0.1 * h, 0.9 * h)),
                    velocity: (speed * a.cos(), speed * a.sin()),
                    t_mid: rng.range(0.2, 0.8) * dur,
                    half_length: rng.range(4.0, 15.0),
                }
            } else {
                // Pivot just beyond one side, pointing into the sensor.
                let side = rng.below(4);
                let u = rng.f64();
                let (pivot, inward, across) = match side {
                    0 => ((-3.0, u * h), 0.0, w),
                    1 => ((w + 3.0, u * h), PI, w),
                    2 => ((u * w, -3.0), 0.5 * PI, h),
                    _ => ((u * w, h + 3.0), 1.5 * PI, h),
                };
                MoverMotion::Swing {
                    pivot,
                    length: rng.range(0.15, 0.5) * across,
                    angle: inward + rng.range(-0.7, 0.7),
                    swing: rng.range(2f64, 10.0).to_radians(),
                    hz: rng.range(0.2, 1.0),
                    phase: rng.range(0.0, TAU),
                }
            };
            Mover { id: first_id + i as u32, motion, radius, brightness }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capsule_row_is_the_set_of_points_within_the_radius() {
        let mut rng = Rng::new(&[42]);
        for _ in 0..200 {
            let s = [
                rng.range(0.0, 50.0),
                rng.range(0.0, 50.0),
                rng.range(0.0, 50.0),
                rng.range(0.0, 50.0),
            ];
            let r = rng.range(0.5, 6.0);
            let y = rng.range(-5.0, 55.0);
            let inside: Vec<f64> = (0..2400)
                .map(|i| -10.0 + i as f64 * 0.03)
                .filter(|&x| segment_distance(x, y, &s) <= r)
                .collect();
            match capsule_row(&s, r, y) {
                None => {
                    assert!(inside.is_empty(), "{s:?} r {r} y {y}: {} points inside", inside.len())
                }
                // A row that grazes the capsule between two samples.
                Some((lo, hi)) if inside.is_empty() => {
                    assert!(hi - lo < 0.06, "{s:?} r {r} y {y}: {lo}..{hi}")
                }
                Some((lo, hi)) => {
                    assert!(
                        inside.iter().all(|&x| x >= lo - 1e-9 && x <= hi + 1e-9),
                        "{s:?} r {r} y {y}"
                    );
                    assert!(
                        (inside[0] - lo).abs() < 0.031
                            && (inside[inside.len() - 1] - hi).abs() < 0.031,
                        "{s:?} r {r} y {y}: {lo}..{hi}"
                    );
                }
            }
        }
    }
}
