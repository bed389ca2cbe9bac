//! The scene model: drones (track id, class, body, rotors), their paths and RPM profiles, the
//! sensor parameters, and the ground truth per annotation frame.
//!
//! Geometry of a drone (units of its arm length, drawn in a tilted plane): rotor `i` sits at
//! angle `yaw + 45° + i·360°/R` at distance 1 from the centre; a rotor disc has radius
//! `rotor_radius`, a hub of `hub` (relative to the disc) that never produces blade events; the
//! body is a capsule along the yaw axis plus one capsule arm per rotor. Image coordinates are
//! `centre + px_per_unit · scale · (X, foreshortening · Y)`: discs appear as ellipses when the
//! drone is seen at an angle.

use super::distract::{self, Lamp, Mover};
use super::flight::{Bounds, Path, PathState, RotorRpm, RpmProfile};
use super::limits::{MAX_DRONES, MAX_DURATION_US, MAX_LAMPS, MAX_MOVERS, MAX_SIDE};
use super::rng::Rng;
use crate::error::{Error, Result};
use crate::events::Geometry;
use crate::fred::annotations::{BBox, FRAME_PERIOD_US};
use std::f64::consts::{FRAC_PI_4, TAU};

/// The drone models FRED annotates (names exactly as in its files).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub enum DroneClass {
    DjiMini2,
    DjiMini3,
    DjiTelloEdu,
    DarwinFpvCineape20,
    BetafpvAir75,
}

/// Class-typical numbers. RPM ranges: DJI Mini class 4 000–12 000, small FPV 10 000–30 000.
#[derive(Clone, Copy, Debug)]
pub struct ClassProfile {
    pub rpm_min: f64,
    pub rpm_hover: f64,
    pub rpm_max: f64,
    pub blades: u32,
    /// Disc radius relative to the arm length.
    pub rotor_radius: f64,
    /// Box width in pixels at scale 1 is drawn from this range.
    pub span_px: (f64, f64),
    /// Peak image accelerations of manoeuvres, pixels/s².
    pub accel: (f64, f64),
}

impl DroneClass {
    pub const ALL: [DroneClass; 5] = [
        DroneClass::DjiMini2,
        DroneClass::DjiMini3,
        DroneClass::DjiTelloEdu,
        DroneClass::DarwinFpvCineape20,
        DroneClass::BetafpvAir75,
    ];

    pub fn name(self) -> &'static str {
        match self {
            DroneClass::DjiMini2 => "DJI Mini 2",
            DroneClass::DjiMini3 => "DJI Mini 3",
            DroneClass::DjiTelloEdu => "DJI Tello EDU",
            DroneClass::DarwinFpvCineape20 => "DarwinFPV cineape20",
            DroneClass::BetafpvAir75 => "Betafpv air75",
        }
    }

    /// Parse a FRED class name (case-insensitive), or a short alias (`mini2`, `fpv`, …).
    pub fn from_name(s: &str) -> Option<DroneClass> {
        let l = s.trim().to_ascii_lowercase();
        DroneClass::ALL.into_iter().find(|c| c.name().to_ascii_lowercase() == l).or(
            match l.as_str() {
                "mini2" => Some(DroneClass::DjiMini2),
                "mini3" => Some(DroneClass::DjiMini3),
                "tello" => Some(DroneClass::DjiTelloEdu),
                "cineape20" | "fpv" => Some(DroneClass::DarwinFpvCineape20),
                "air75" => Some(DroneClass::BetafpvAir75),
                _ => None,
            },
        )
    }

    pub fn profile(self) -> ClassProfile {
        match self {
            DroneClass::DjiMini2 | DroneClass::DjiMini3 => ClassProfile {
                rpm_min: 4000.0,
                rpm_hover: if self == DroneClass::DjiMini2 { 5800.0 } else { 5400.0 },
                rpm_max: 12000.0,
                blades: 2,
                rotor_radius: 0.56,
                span_px: (36.0, 80.0),
                accel: (150.0, 700.0),
            },
            DroneClass::DjiTelloEdu => ClassProfile {
                rpm_min: 8000.0,
                rpm_hover: 11000.0,
                rpm_max: 20000.0,
                blades: 2,
                rotor_radius: 0.5,
                span_px: (30.0, 70.0),
                accel: (150.0, 600.0),
            },
            DroneClass::DarwinFpvCineape20 => ClassProfile {
                rpm_min: 10000.0,
                rpm_hover: 14000.0,
                rpm_max: 30000.0,
                blades: 3,
                rotor_radius: 0.6,
                span_px: (24.0, 56.0),
                accel: (300.0, 1500.0),
            },
            DroneClass::BetafpvAir75 => ClassProfile {
                rpm_min: 10000.0,
                rpm_hover: 18000.0,
                rpm_max: 30000.0,
                blades: 2,
                rotor_radius: 0.62,
                span_px: (24.0, 50.0),
                accel: (300.0, 1500.0),
            },
        }
    }
}

/// Sensor and contrast model. Log intensities are relative to the sky (sky = 1).
#[derive(Clone, Debug, serde::Serialize)]
pub struct SensorConfig {
    /// Blade and body brightness relative to the sky (both darker: < 1).
    pub blade_brightness: f64,
    pub body_brightness: f64,
    /// Contrast threshold (log intensity) and its per-pixel relative spread (1 σ).
    pub threshold: f64,
    pub threshold_mismatch: f64,
    /// Events per blade edge are `⌊contrast/threshold + u⌋` clamped to `1..=max_events_per_edge`.
    pub max_events_per_edge: u32,
    /// Longest time a blade edge takes to cross a pixel, µs (the events of one edge spread over it).
    pub max_edge_us: f64,
    /// Timestamp jitter, 1 σ in µs (clipped at ±4 σ).
    pub jitter_us: f64,
    /// Probability that a fired event is lost.
    pub drop_prob: f64,
    /// A pixel that fired ignores changes for this long, µs.
    pub refractory_us: i64,
    /// Background noise over the whole sensor, events/s (uniform in space and time).
    pub noise_rate: f64,
    /// Fraction of noise events that are ON.
    pub noise_on_fraction: f64,
    /// Number of hot pixels and the range of their rates (Hz each).
    pub hot_pixels: usize,
    pub hot_rate: (f64, f64),
    /// Event-rate controller: at most this many events/s per slice (None: no limit).
    pub max_rate: Option<f64>,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            blade_brightness: 0.3,
            body_brightness: 0.15,
            threshold: 0.6,
            threshold_mismatch: 0.1,
            max_events_per_edge: 3,
            max_edge_us: 200.0,
            jitter_us: 15.0,
            drop_prob: 0.05,
            refractory_us: 5,
            noise_rate: 50_000.0,
            noise_on_fraction: 0.5,
            hot_pixels: 16,
            hot_rate: (100.0, 1000.0),
            max_rate: None,
        }
    }
}

impl SensorConfig {
    /// No noise, no hot pixels, no drops, no jitter: only the drone's physics.
    pub fn clean() -> Self {
        SensorConfig {
            jitter_us: 0.0,
            drop_prob: 0.0,
            noise_rate: 0.0,
            hot_pixels: 0,
            ..SensorConfig::default()
        }
    }
}

/// How drones move.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum MotionKind {
    /// Manoeuvring flight with RPM bursts (the default).
    Manoeuvre,
    /// Fixed position, constant per-rotor RPM (for checking the physics).
    Steady,
}

/// Everything a scene is drawn from (with the seed).
#[derive(Clone, Debug, serde::Serialize)]
pub struct SceneConfig {
    pub geometry: Geometry,
    pub duration_s: f64,
    pub drones: usize,
    /// Classes to draw drones from (empty: all five).
    pub classes: Vec<DroneClass>,
    /// Blades per rotor for every drone (None: the class's).
    pub blades: Option<u32>,
    pub rotors: u32,
    /// Box width range in pixels (None: the class's).
    pub span_px: Option<(f64, f64)>,
    pub motion: MotionKind,
    pub sensor: SensorConfig,
    /// Generation slice length, µs: events are sorted and written per slice.
    pub slice_us: i64,
    /// Flickering lamps and moving non-rotating objects (see [`distract`]); none by default.
    /// Left out of `scene.json` when off, so that scenes without them keep their files.
    #[serde(skip_serializing_if = "is_zero")]
    pub lamps: usize,
    #[serde(skip_serializing_if = "is_zero")]
    pub movers: usize,
    /// Drones may start beyond the sensor's edge and fly in, or fly out and stay out.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub enter_leave: bool,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig {
            geometry: Geometry::GEN41,
            duration_s: 10.0,
            drones: 1,
            classes: Vec::new(),
            blades: None,
            rotors: 4,
            span_px: None,
            motion: MotionKind::Manoeuvre,
            sensor: SensorConfig::default(),
            slice_us: 1000,
            lamps: 0,
            movers: 0,
            enter_leave: false,
        }
    }
}

impl SceneConfig {
    /// Check the limits the generator has (key layout, EVT3 addresses) and that every
    /// parameter is in range. [`Scene::new`] and the generator assume a valid configuration.
    pub fn validate(&self) -> Result<()> {
        let s = self;
        let usage = |m: String| Err(Error::Usage(m));
        if s.geometry.width == 0
            || s.geometry.height == 0
            || s.geometry.width > MAX_SIDE
            || s.geometry.height > MAX_SIDE
        {
            return usage(format!(
                "sensor {} must be between 1x1 and {MAX_SIDE}x{MAX_SIDE}",
                s.geometry
            ));
        }
        if s.duration_s.is_nan()
            || s.duration_s <= 0.0
            || s.duration_s * 1e6 > MAX_DURATION_US as f64
        {
            return usage(format!(
                "duration {} s must be in (0, {}] s",
                s.duration_s,
                MAX_DURATION_US / 1_000_000
            ));
        }
        if s.drones > MAX_DRONES {
            return usage(format!("{} drones: at most {MAX_DRONES}", s.drones));
        }
        if s.lamps > MAX_LAMPS || s.movers > MAX_MOVERS {
            return usage(format!(
                "{} lamps, {} movers: at most {MAX_LAMPS} and {MAX_MOVERS}",
                s.lamps, s.movers
            ));
        }
        if s.enter_leave && s.motion == MotionKind::Steady {
            return usage("drones that enter and leave the view cannot also be steady".into());
        }
        if s.blades == Some(0) || s.rotors == 0 {
            return usage("blades and rotors must be at least 1".into());
        }
        if s.slice_us < 1 {
            return usage("slice must be at least 1 µs".into());
        }
        let se = &s.sensor;
        let prob = |p: f64| (0.0..=1.0).contains(&p);
        let non_neg = |v: f64| v >= 0.0 && v.is_finite();
        if !prob(se.drop_prob)
            || !prob(se.noise_on_fraction)
            || !non_neg(se.noise_rate)
            || !non_neg(se.jitter_us)
        {
            return usage(
                "drop probability and ON fraction must be in [0, 1], noise rate and jitter ≥ 0"
                    .into(),
            );
        }
        if !non_neg(se.hot_rate.0)
            || !non_neg(se.hot_rate.1)
            || se.refractory_us < 0
            || se.max_edge_us.is_nan()
            || se.max_edge_us <= 0.0
        {
            return usage("hot-pixel rates, refractory period and edge time must be ≥ 0".into());
        }
        if se.max_rate.is_some_and(|r| r.is_nan() || r <= 0.0) {
            return usage("the rate cap must be > 0 events/s".into());
        }
        if let Some((lo, hi)) = s.span_px {
            if !(lo > 0.0 && lo <= hi && hi.is_finite()) {
                return usage(format!("span {lo}-{hi}: need 0 < min ≤ max pixels"));
            }
        }
        let unit_open = |v: f64| v > 0.0 && v < 1.0;
        if se.threshold.is_nan()
            || se.threshold <= 0.0
            || !unit_open(se.blade_brightness)
            || !unit_open(se.body_brightness)
        {
            return usage(
                "threshold must be > 0 and blade/body brightness in (0, 1) (darker than the sky)"
                    .into(),
            );
        }
        Ok(())
    }
}

/// One rotor's fixed geometry.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Rotor {
    /// Angle of the arm in the drone plane (rad, includes yaw).
    pub angle: f64,
    /// +1 or −1: direction of rotation in the image.
    pub spin: f64,
    /// Blade angle at t = 0 (rad).
    pub phase0: f64,
    /// Rotor centre in the drone plane, `(cos angle, sin angle)` (arm lengths).
    pub plane: (f64, f64),
}

/// One drone of a scene.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Drone {
    pub track_id: u32,
    pub class: DroneClass,
    pub blades: u32,
    pub rotors: Vec<Rotor>,
    /// Pixels per arm length at scale 1.
    pub px_per_unit: f64,
    /// Vertical squash of the drone plane in the image (1 = seen from straight below).
    pub foreshortening: f64,
    pub yaw: f64,
    pub rotor_radius: f64,
    /// Hub radius relative to the disc radius.
    pub hub: f64,
    /// Blade chord relative to the disc radius (angular width at radius ρ is chord/ρ).
    pub chord: f64,
    /// Body capsule half-length and radius, arm half-width (arm lengths).
    pub body_half_length: f64,
    /// Half-axis of the body capsule in the drone plane: `body_half_length · (cos yaw, sin yaw)`.
    pub body_axis: (f64, f64),
    pub body_radius: f64,
    pub arm_half_width: f64,
    pub path: Path,
    pub rpm: RpmProfile,
}

/// The drone's image placement at one instant.
#[derive(Clone, Copy, Debug)]
pub struct Pose {
    pub cx: f64,
    pub cy: f64,
    /// Pixels per arm length now.
    pub s: f64,
    pub f: f64,
}

/// Ground truth of one drone at one annotation frame.
#[derive(Clone, Debug, PartialEq)]
pub struct DroneTruth {
    pub track_id: u32,
    pub class: DroneClass,
    pub blades: u32,
    /// True body centre (pixels).
    pub center: (f64, f64),
    /// Box of everything that can produce the drone's events, whole pixels, clipped to the
    /// sensor; None when the drone is out of view.
    pub bbox: Option<BBox>,
    pub rotor_rpm: Vec<f64>,
}

impl DroneTruth {
    pub fn mean_rpm(&self) -> f64 {
        self.rotor_rpm.iter().sum::<f64>() / self.rotor_rpm.len().max(1) as f64
    }
}

/// Capsule signed distance: from point p to segment a–b, minus radius r.
#[inline]
fn capsule(px: f64, py: f64, ax: f64, ay: f64, bx: f64, by: f64, r: f64) -> f64 {
    let (dx, dy) = (bx - ax, by - ay);
    let (qx, qy) = (px - ax, py - ay);
    let l2 = dx * dx + dy * dy;
    let h = if l2 > 0.0 { ((qx * dx + qy * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let (ex, ey) = (qx - h * dx, qy - h * dy);
    (ex * ex + ey * ey).sqrt() - r
}

/// Squared distance from point p to segment a–b (no square root: for inside/outside tests).
#[inline]
fn segment_d2(px: f64, py: f64, ax: f64, ay: f64, bx: f64, by: f64) -> f64 {
    let (dx, dy) = (bx - ax, by - ay);
    let (qx, qy) = (px - ax, py - ay);
    let l2 = dx * dx + dy * dy;
    let h = if l2 > 0.0 { ((qx * dx + qy * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let (ex, ey) = (qx - h * dx, qy - h * dy);
    ex * ex + ey * ey
}

impl Drone {
    pub fn pose(&self, t_s: f64) -> Pose {
        let st: PathState = self.path.state(t_s);
        Pose { cx: st.x, cy: st.y, s: self.px_per_unit * st.scale, f: self.foreshortening }
    }

    /// Rotor `i`'s centre in the drone plane (arm lengths).
    #[inline]
    pub fn rotor_plane(&self, i: usize) -> (f64, f64) {
        self.rotors[i].plane
    }

    /// Rotor `i`'s centre in the image.
    pub fn rotor_center(&self, pose: &Pose, i: usize) -> (f64, f64) {
        let (x, y) = self.rotor_plane(i);
        (pose.cx + pose.s * x, pose.cy + pose.s * pose.f * y)
    }

    /// Signed distance (in pixels, ≥ the true image distance when foreshortened) from image
    /// point (x, y) to the body (capsule plus arms); negative inside.
    pub fn body_sdf_px(&self, pose: &Pose, x: f64, y: f64) -> f64 {
        let u = (x - pose.cx) / pose.s;
        let v = (y - pose.cy) / (pose.s * pose.f);
        let (hx, hy) = self.body_axis;
        let mut d = capsule(u, v, -hx, -hy, hx, hy, self.body_radius);
        for r in &self.rotors {
            d = d.min(capsule(u, v, 0.0, 0.0, r.plane.0, r.plane.1, self.arm_half_width));
        }
        d * pose.s
    }

    /// True when image point (x, y), inside rotor `i`'s disc, lies under the body or an arm
    /// (within half a pixel): blades over the dark body give no events there. Only the rotor's
    /// own arm and the body capsule can reach into its disc when arms are ≥ 60° apart.
    pub fn occludes_rotor(&self, pose: &Pose, i: usize, x: f64, y: f64) -> bool {
        if self.rotors.len() > 6 {
            return self.body_sdf_px(pose, x, y) < 0.5;
        }
        let u = (x - pose.cx) / pose.s;
        let v = (y - pose.cy) / (pose.s * pose.f);
        let (hx, hy) = self.body_axis;
        let (rx, ry) = self.rotors[i].plane;
        let half_px = 0.5 / pose.s;
        segment_d2(u, v, -hx, -hy, hx, hy) < (self.body_radius + half_px).powi(2)
            || segment_d2(u, v, 0.0, 0.0, rx, ry) < (self.arm_half_width + half_px).powi(2)
    }

    /// Image extent (x1, y1, x2, y2) of the body capsule and arms.
    pub fn body_extent(&self, pose: &Pose) -> (f64, f64, f64, f64) {
        let hx = self.body_axis.0.abs() + self.body_radius;
        let hy = self.body_axis.1.abs() + self.body_radius;
        let (mut x1, mut y1) = (pose.cx - hx * pose.s, pose.cy - hy * pose.s * pose.f);
        let (mut x2, mut y2) = (pose.cx + hx * pose.s, pose.cy + hy * pose.s * pose.f);
        for i in 0..self.rotors.len() {
            let (rx, ry) = self.rotor_center(pose, i);
            let w = self.arm_half_width * pose.s;
            x1 = x1.min(rx - w);
            x2 = x2.max(rx + w);
            y1 = y1.min(ry - w * pose.f);
            y2 = y2.max(ry + w * pose.f);
        }
        (x1, y1, x2, y2)
    }

    /// Image extent of everything that produces events: body, arms and rotor discs.
    pub fn extent(&self, pose: &Pose) -> (f64, f64, f64, f64) {
        let (mut x1, mut y1, mut x2, mut y2) = self.body_extent(pose);
        let r = self.rotor_radius * pose.s;
        for i in 0..self.rotors.len() {
            let (rx, ry) = self.rotor_center(pose, i);
            x1 = x1.min(rx - r);
            x2 = x2.max(rx + r);
            y1 = y1.min(ry - r * pose.f);
            y2 = y2.max(ry + r * pose.f);
        }
        (x1, y1, x2, y2)
    }

    pub fn rotor_rpm(&self, i: usize, t_s: f64) -> f64 {
        self.rpm.rpm(&self.path, i, t_s)
    }

    /// Truth at time `t_s`: centre, the annotated box (whole pixels: every pixel that can hold an
    /// event of this drone lies in `[x1, x2) × [y1, y2)`), rotor RPMs.
    pub fn truth(&self, t_s: f64, g: Geometry) -> DroneTruth {
        let pose = self.pose(t_s);
        let (x1, y1, x2, y2) = self.extent(&pose);
        let (x1, y1) = (x1.floor().max(0.0), y1.floor().max(0.0));
        let (x2, y2) = (x2.ceil().min(g.width as f64), y2.ceil().min(g.height as f64));
        let bbox = (x2 > x1 && y2 > y1).then_some(BBox { x1, y1, x2, y2 });
        DroneTruth {
            track_id: self.track_id,
            class: self.class,
            blades: self.blades,
            center: (pose.cx, pose.cy),
            bbox,
            rotor_rpm: (0..self.rotors.len()).map(|i| self.rotor_rpm(i, t_s)).collect(),
        }
    }

    fn draw(cfg: &SceneConfig, track_id: u32, rng: &mut Rng) -> Drone {
        let pool: &[DroneClass] =
            if cfg.classes.is_empty() { &DroneClass::ALL } else { &cfg.classes };
        let class = pool[rng.below(pool.len() as u64) as usize];
        let prof = class.profile();
        let blades = cfg.blades.unwrap_or(prof.blades).max(1);
        let n_rot = cfg.rotors.max(1) as usize;
        let yaw = rng.range(0.0, TAU);
        let foreshortening = rng.range(0.55, 1.0);
        let span = cfg.span_px.unwrap_or(prof.span_px);
        let span_px = rng.range(span.0, span.1.max(span.0));
        // Box width ≈ 2·(arm + disc radius) arm lengths.
        let px_per_unit = span_px / (2.0 * (1.0 + prof.rotor_radius));
        let rotors: Vec<Rotor> = (0..n_rot)
            .map(|i| {
                let angle = yaw + FRAC_PI_4 + TAU * i as f64 / n_rot as f64;
                Rotor {
                    angle,
                    spin: if i % 2 == 0 { 1.0 } else { -1.0 },
                    phase0: rng.range(0.0, TAU),
                    plane: (angle.cos(), angle.sin()),
                }
            })
            .collect();
        let mut drone = Drone {
            track_id,
            class,
            blades,
            rotors,
            px_per_unit,
            foreshortening,
            yaw,
            rotor_radius: prof.rotor_radius,
            hub: 0.18,
            chord: 0.2,
            body_half_length: 0.35,
            body_axis: (0.35 * yaw.cos(), 0.35 * yaw.sin()),
            body_radius: 0.22,
            arm_half_width: 0.07,
            path: Path::fixed([0.0, 0.0, 1.0]),
            rpm: RpmProfile { rotors: Vec::new(), lead_s: 0.0, a_ref: 1.0, steady: true },
        };
        let (x1, y1, x2, y2) =
            drone.extent(&Pose { cx: 0.0, cy: 0.0, s: px_per_unit, f: foreshortening });
        let bounds = Bounds {
            width: cfg.geometry.width as f64,
            height: cfg.geometry.height as f64,
            half_extent: ((x2 - x1) / 2.0, (y2 - y1) / 2.0),
            scale_range: (0.8, 1.25),
        };
        let steady = cfg.motion == MotionKind::Steady;
        drone.path = if steady {
            let b = Bounds { scale_range: (1.0, 1.0), ..bounds };
            Path::fixed(b.random_waypoint(rng))
        } else {
            Path::plan(rng, &bounds, cfg.duration_s, prof.accel)
        };
        if cfg.enter_leave {
            // The first drone always enters or leaves (or both), the others half the time.
            let mode =
                if track_id == 1 { 1 + rng.below(3) } else { rng.below(6).saturating_sub(2) };
            // Entries and exits are brisk: the class's hardest acceleration.
            let a = prof.accel.1;
            if mode & 1 != 0 {
                let from = bounds.outside_near(drone.path.moves[0].from);
                drone.path.enter_from(from, a);
            }
            if mode & 2 != 0 {
                let t_exit = rng.range(0.2, 0.6) * cfg.duration_s;
                drone.path.leave_after(t_exit, &bounds, a);
            }
        }
        let hover = prof.rpm_hover * rng.range(0.9, 1.1);
        let rotor_rpm = (0..n_rot)
            .map(|i| {
                let (x, y) = drone.rotor_plane(i);
                let (dx, dy) = (x, y * foreshortening);
                let n = (dx * dx + dy * dy).sqrt().max(1e-9);
                let fl = |rng: &mut Rng| {
                    (rng.range(0.005, 0.02), rng.range(0.2, 1.0), rng.range(0.0, TAU))
                };
                RotorRpm {
                    hover: (hover * (1.0 + 0.03 * rng.normal())).clamp(prof.rpm_min, prof.rpm_max),
                    min: prof.rpm_min,
                    max: prof.rpm_max,
                    flutter: [fl(rng), fl(rng)],
                    dir: (dx / n, dy / n),
                }
            })
            .collect();
        drone.rpm = RpmProfile {
            rotors: rotor_rpm,
            lead_s: rng.range(0.1, 0.25),
            a_ref: prof.accel.1,
            steady,
        };
        drone
    }
}

/// A drawn scene: drones plus sensor parameters. Deterministic for `(config, seed)`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Scene {
    pub config: SceneConfig,
    pub seed: u64,
    pub drones: Vec<Drone>,
    /// Hot pixels: (x, y, rate Hz).
    pub hot_pixels: Vec<(u16, u16, f64)>,
    /// Distractors (none unless the configuration asks for them).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lamps: Vec<Lamp>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub movers: Vec<Mover>,
}

impl Scene {
    /// Draw a scene. Occlusion between drones is not modelled, so drones are drawn apart: a
    /// drone whose box would touch an earlier drone's (4 px margin) at any frame is redrawn, up
    /// to 50 times (after that it is kept: only possible when the sensor is crowded).
    pub fn new(config: SceneConfig, seed: u64) -> Scene {
        let mut rng = Rng::new(&[seed, 0x5CE2E]);
        let mut drones: Vec<Drone> = Vec::with_capacity(config.drones);
        let frames = (config.duration_s * 1e6) as i64 / FRAME_PERIOD_US + 1;
        for i in 0..config.drones {
            let mut d = Drone::draw(&config, i as u32 + 1, &mut rng);
            for _ in 0..50 {
                if !drones.iter().any(|o| Self::boxes_meet(&d, o, frames)) {
                    break;
                }
                d = Drone::draw(&config, i as u32 + 1, &mut rng);
            }
            drones.push(d);
        }
        let g = config.geometry;
        let hot_pixels = (0..config.sensor.hot_pixels)
            .map(|_| {
                let x = rng.below(g.width as u64) as u16;
                let y = rng.below(g.height as u64) as u16;
                let (lo, hi) = config.sensor.hot_rate;
                (x, y, rng.range(lo, hi.max(lo)))
            })
            .collect();
        // Distractors come from their own stream, so that the drones and hot pixels are those
        // of the same seed without them.
        let mut drng = Rng::new(&[seed, 0xD157]);
        let avoid: Vec<(f64, f64, f64, f64)> = if config.lamps == 0 {
            Vec::new()
        } else {
            (0..frames)
                .flat_map(|k| {
                    let t = (k * FRAME_PERIOD_US) as f64 * 1e-6;
                    drones.iter().map(move |d| d.extent(&d.pose(t)))
                })
                .collect()
        };
        let lamps = distract::draw_lamps(config.lamps, config.geometry, &mut drng, &avoid, 1);
        let movers = distract::draw_movers(
            config.movers,
            config.geometry,
            config.duration_s,
            &mut drng,
            1 + lamps.len() as u32,
        );
        Scene { config, seed, drones, hot_pixels, lamps, movers }
    }

    fn boxes_meet(a: &Drone, b: &Drone, frames: i64) -> bool {
        (0..frames).any(|k| {
            let t = (k * FRAME_PERIOD_US) as f64 * 1e-6;
            let (ax1, ay1, ax2, ay2) = a.extent(&a.pose(t));
            let (bx1, by1, bx2, by2) = b.extent(&b.pose(t));
            let m = 4.0;
            ax1 < bx2 + m && bx1 < ax2 + m && ay1 < by2 + m && by1 < ay2 + m
        })
    }

    pub fn duration_us(&self) -> i64 {
        (self.config.duration_s * 1e6).round() as i64
    }

    /// Annotation frames `k = 0..frames()` have `t_k = 33 333·k µs ≤ duration`.
    pub fn frames(&self) -> i64 {
        self.duration_us() / FRAME_PERIOD_US + 1
    }

    /// Mean over rotors and over `(t0_s, t1_s]` of drone `i`'s RPM (1 ms steps): the truth to
    /// compare with an estimator that averages over a window, e.g. docs/method.md's 100 ms.
    pub fn window_mean_rpm(&self, i: usize, t0_s: f64, t1_s: f64) -> f64 {
        let d = &self.drones[i];
        let n = (((t1_s - t0_s) * 1000.0).round() as usize).max(1);
        let step = (t1_s - t0_s) / n as f64;
        let mut sum = 0.0;
        for j in 1..=n {
            let t = (t0_s + j as f64 * step).max(0.0);
            sum +=
                (0..d.rotors.len()).map(|r| d.rotor_rpm(r, t)).sum::<f64>() / d.rotors.len() as f64;
        }
        sum / n as f64
    }

    /// Ground truth of every drone at frame k (time 33 333·k µs).
    pub fn truth_at(&self, k: i64) -> Vec<DroneTruth> {
        let t = (k * FRAME_PERIOD_US) as f64 * 1e-6;
        self.drones.iter().map(|d| d.truth(t, self.config.geometry)).collect()
    }
}
