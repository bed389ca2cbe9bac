//! Image-space flight paths and per-rotor RPM profiles.
//!
//! A path is a chain of minimum-jerk moves between waypoints `(x, y, scale)` separated by
//! hovers, plus a small hover wobble: position, velocity and acceleration are smooth and known
//! analytically. RPM follows the thrust the path needs: each rotor's RPM rises with the
//! acceleration the drone will have `lead_s` later (RPM rises before a manoeuvre), slightly more
//! on the rotors that lift the side the drone tilts away from, and with upward acceleration.

use super::rng::Rng;
use std::f64::consts::TAU;

/// One minimum-jerk move from `from` to `to` over `[t0, t1]` (seconds); `from == to` is a hover.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Move {
    pub t0: f64,
    pub t1: f64,
    pub from: [f64; 3],
    pub to: [f64; 3],
}

/// Position (x, y in pixels, scale factor), velocity and acceleration (pixels/s, pixels/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathState {
    pub x: f64,
    pub y: f64,
    pub scale: f64,
    pub vx: f64,
    pub vy: f64,
    pub ax: f64,
    pub ay: f64,
}

/// A whole flight path. Times outside the planned range hold the end points.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Path {
    pub moves: Vec<Move>,
    /// Hover wobble per axis: (amplitude px, frequency Hz, phase rad).
    pub wobble: [(f64, f64, f64); 2],
}

/// Where waypoints may lie: the centre stays `half_extent · scale + margin` inside the sensor.
#[derive(Clone, Copy, Debug)]
pub struct Bounds {
    pub width: f64,
    pub height: f64,
    /// Half the drone's box size (x, y) in pixels at scale 1.
    pub half_extent: (f64, f64),
    pub scale_range: (f64, f64),
}

impl Bounds {
    fn clamp_center(&self, x: f64, y: f64, s: f64) -> (f64, f64) {
        let mx = self.half_extent.0 * s + 3.0;
        let my = self.half_extent.1 * s + 3.0;
        let cx =
            if 2.0 * mx >= self.width { self.width / 2.0 } else { x.clamp(mx, self.width - mx) };
        let cy =
            if 2.0 * my >= self.height { self.height / 2.0 } else { y.clamp(my, self.height - my) };
        (cx, cy)
    }

    /// A random waypoint whose box lies inside the sensor.
    pub fn random_waypoint(&self, rng: &mut Rng) -> [f64; 3] {
        let s = rng.range(self.scale_range.0, self.scale_range.1);
        let (x, y) = self.clamp_center(rng.range(0.0, self.width), rng.range(0.0, self.height), s);
        [x, y, s]
    }

    /// The point beyond the sensor side nearest to `at` (same scale) whose box is wholly
    /// outside, 10 px clear: where a drone entering or leaving the view flies from or to.
    pub fn outside_near(&self, at: [f64; 3]) -> [f64; 3] {
        let [x, y, s] = at;
        let mx = self.half_extent.0 * s + 10.0;
        let my = self.half_extent.1 * s + 10.0;
        let gaps = [x, self.width - x, y, self.height - y];
        let side = (0..4).min_by(|&a, &b| gaps[a].total_cmp(&gaps[b])).unwrap_or(0);
        match side {
            0 => [-mx, y, s],
            1 => [self.width + mx, y, s],
            2 => [x, -my, s],
            _ => [x, self.height + my, s],
        }
    }
}

/// Minimum-jerk blend s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives.
fn min_jerk(tau: f64) -> (f64, f64, f64) {
    let t2 = tau * tau;
    let t3 = t2 * tau;
    (
        10.0 * t3 - 15.0 * t3 * tau + 6.0 * t3 * t2,
        30.0 * t2 - 60.0 * t3 + 30.0 * t3 * tau,
        60.0 * tau - 180.0 * t2 + 120.0 * t3,
    )
}

impl Path {
    /// A path that stays at one point (no wobble): for tests that need a steady drone.
    pub fn fixed(at: [f64; 3]) -> Path {
        Path {
            moves: vec![Move { t0: 0.0, t1: 0.0, from: at, to: at }],
            wobble: [(0.0, 0.0, 0.0); 2],
        }
    }

    /// Plan moves covering `[0, duration_s]`. Peak accelerations are drawn from `accel`
    /// (pixels/s²); hovers last 0.3–1.5 s.
    pub fn plan(rng: &mut Rng, bounds: &Bounds, duration_s: f64, accel: (f64, f64)) -> Path {
        let mut moves = Vec::new();
        let mut at = bounds.random_waypoint(rng);
        let mut t = 0.0;
        // Plan past the end so the RPM lead can look ahead.
        while t < duration_s + 2.0 {
            let hover = rng.range(0.3, 1.5);
            moves.push(Move { t0: t, t1: t + hover, from: at, to: at });
            t += hover;
            let to = bounds.random_waypoint(rng);
            let dist = ((to[0] - at[0]).powi(2) + (to[1] - at[1]).powi(2)).sqrt();
            // Peak acceleration of a minimum-jerk move is 5.77·D/T².
            let a_peak = rng.range(accel.0, accel.1);
            let dur = (5.7735 * dist / a_peak).sqrt().max(0.6);
            moves.push(Move { t0: t, t1: t + dur, from: at, to });
            t += dur;
            at = to;
        }
        let wob = |rng: &mut Rng| (rng.range(0.5, 2.0), rng.range(0.3, 1.2), rng.range(0.0, TAU));
        let wobble = [wob(rng), wob(rng)];
        Path { moves, wobble }
    }

    /// Start at `from` instead: a minimum-jerk flight (peak acceleration `accel` px/s²) to the
    /// planned start, with the rest of the plan delayed by its duration.
    pub fn enter_from(&mut self, from: [f64; 3], accel: f64) {
        let at = self.moves[0].from;
        let dur = (5.7735 * (at[0] - from[0]).hypot(at[1] - from[1]) / accel).sqrt().max(0.6);
        for m in &mut self.moves {
            m.t0 += dur;
            m.t1 += dur;
        }
        self.moves.insert(0, Move { t0: 0.0, t1: dur, from, to: at });
    }

    /// Fly out of view at `t_exit`, past the sensor side nearest to where the drone is, and
    /// stay there. The move under way then becomes a hover at its start until `t_exit` (moves
    /// start and end at rest, so the path stays smooth).
    pub fn leave_after(&mut self, t_exit: f64, bounds: &Bounds, accel: f64) {
        let i = self.moves.partition_point(|m| m.t1 < t_exit).min(self.moves.len() - 1);
        self.moves.truncate(i + 1);
        let m = &mut self.moves[i];
        let t_exit = t_exit.max(m.t0);
        (m.t1, m.to) = (t_exit, m.from);
        let (start, at) = (m.t1, m.to);
        let to = bounds.outside_near(at);
        let dur = (5.7735 * (to[0] - at[0]).hypot(to[1] - at[1]) / accel).sqrt().max(0.6);
        self.moves.push(Move { t0: start, t1: start + dur, from: at, to });
    }

    pub fn state(&self, t: f64) -> PathState {
        let i = self.moves.partition_point(|m| m.t1 < t).min(self.moves.len() - 1);
        let m = &self.moves[i];
        let dur = m.t1 - m.t0;
        let (s, ds, dds) = if dur <= 0.0 || t >= m.t1 {
            (1.0, 0.0, 0.0)
        } else if t <= m.t0 {
            (0.0, 0.0, 0.0)
        } else {
            let (s, ds, dds) = min_jerk((t - m.t0) / dur);
            (s, ds / dur, dds / (dur * dur))
        };
        let lerp = |j: usize| m.from[j] + (m.to[j] - m.from[j]) * s;
        let d = |j: usize| m.to[j] - m.from[j];
        let mut st = PathState {
            x: lerp(0),
            y: lerp(1),
            scale: lerp(2),
            vx: d(0) * ds,
            vy: d(1) * ds,
            ax: d(0) * dds,
            ay: d(1) * dds,
        };
        for (axis, &(amp, f, ph)) in self.wobble.iter().enumerate() {
            let w = TAU * f;
            let (sin, cos) = (w * t + ph).sin_cos();
            let (p, v, a) = (amp * sin, amp * w * cos, -amp * w * w * sin);
            if axis == 0 {
                st.x += p;
                st.vx += v;
                st.ax += a;
            } else {
                st.y += p;
                st.vy += v;
                st.ay += a;
            }
        }
        st
    }
}

/// RPM model of one rotor.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RotorRpm {
    /// RPM when hovering (this rotor's own trim).
    pub hover: f64,
    pub min: f64,
    pub max: f64,
    /// Slow RPM fluctuation: (relative amplitude, Hz, phase) pairs.
    pub flutter: [(f64, f64, f64); 2],
    /// Rotor direction from the body centre in the image (unit vector).
    pub dir: (f64, f64),
}

/// RPM profile of a drone: rotor models plus the coupling to its path.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RpmProfile {
    pub rotors: Vec<RotorRpm>,
    /// How far ahead of the acceleration the RPM responds (s).
    pub lead_s: f64,
    /// Acceleration (pixels/s²) at which rotors reach full burst.
    pub a_ref: f64,
    /// When true the RPM is constant at `hover` (steady test scenes).
    pub steady: bool,
}

impl RpmProfile {
    /// RPM of rotor `i` at time `t` (s).
    pub fn rpm(&self, path: &Path, i: usize, t: f64) -> f64 {
        let r = &self.rotors[i];
        if self.steady {
            return r.hover;
        }
        let st = path.state(t + self.lead_s);
        let (ax, ay) = (st.ax / self.a_ref, st.ay / self.a_ref);
        let mag = (ax * ax + ay * ay).sqrt();
        // Tilting towards the acceleration needs a little more thrust from the rotors on the
        // far side (a 10 % differential of the burst); climbing (image up, negative y) needs
        // more thrust from all rotors.
        let along = if mag > 1e-9 { (r.dir.0 * ax + r.dir.1 * ay) / mag } else { 0.0 };
        let boost = 0.75 * mag * (1.0 - 0.1 * along) - 0.25 * ay;
        let mut rpm = if boost >= 0.0 {
            r.hover + (r.max - r.hover) * boost
        } else {
            r.hover + (r.hover - r.min) * boost
        };
        for &(amp, f, ph) in &r.flutter {
            rpm *= 1.0 + amp * (TAU * f * t + ph).sin();
        }
        rpm.clamp(r.min, r.max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_velocity_and_acceleration_are_derivatives_of_position() {
        let mut rng = Rng::new(&[3]);
        let b = Bounds {
            width: 1280.0,
            height: 720.0,
            half_extent: (40.0, 30.0),
            scale_range: (0.8, 1.2),
        };
        let p = Path::plan(&mut rng, &b, 20.0, (200.0, 900.0));
        let h = 1e-4;
        for i in 0..200 {
            let t = 0.1 * i as f64 + 0.0123;
            let (a, m, c) = (p.state(t - h), p.state(t), p.state(t + h));
            assert!(((c.x - a.x) / (2.0 * h) - m.vx).abs() < 1e-2 * (1.0 + m.vx.abs()));
            assert!(((c.vy - a.vy) / (2.0 * h) - m.ay).abs() < 2e-2 * (1.0 + m.ay.abs()));
            assert!(m.x > 0.0 && m.x < 1280.0 && m.y > 0.0 && m.y < 720.0);
        }
    }
}
