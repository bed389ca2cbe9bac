//! Event generation from the scene geometry, slice by slice, in time order.
//!
//! Per slice `[t0, t1)` (default 1 ms):
//! - **Rotor discs.** A pixel at polar position (ρ, φ) in a disc is covered by a blade while the
//!   blade angle θ(t) lies in `[φ, φ + δ(ρ))` modulo the blade pitch `2π/N_b`, with angular width
//!   `δ = chord/ρ`. When the leading edge reaches it (θ ≡ φ) it gets OFF events (darker), when
//!   the trailing edge leaves (θ ≡ φ + δ) ON events: `⌊contrast/threshold + u⌋` of them (1 to
//!   `max_events_per_edge`), spread over the edge's crossing time of the pixel. θ(t) integrates
//!   the rotor's RPM profile (trapezoid per slice, linear inside). Pixels in the hub or under the
//!   body and arms give no blade events.
//! - **Body outline.** The body and arms are a dark shape moving over the bright sky; each pixel
//!   in its neighbourhood keeps a log-intensity reference and fires an event every time its
//!   anti-aliased log intensity moves one threshold away from it (an ideal DVS pixel).
//! - **Noise** uniform over the sensor (Poisson), and **hot pixels** firing at their own rates.
//! - **Lamps** (distractors): every lamp pixel sees `base + amp·|sin θ(t)|`. An ideal pixel
//!   in that steady flicker fires at the same levels of its reference lattice every half
//!   period, so the crossing phases (ON while rising, OFF while falling) are computed once per
//!   pixel, sorted by phase per lamp, and each slice emits the entries its phase range holds.
//!   The lamps flickered before the recording began: each pixel's lattice offset is drawn
//!   from a per-pixel hash, and no start-up transient is modelled.
//! - **Movers** (distractors): dark capsules, rendered with the same ideal pixel as the body
//!   outline, over the capsule's neighbourhood row by row, with a pixel state of their own
//!   (no occlusion with drones or lamps is modelled).
//!
//! Then every event gets nearly Gaussian timestamp jitter (bounded at ±3.46σ). Events are sorted within a
//! pending buffer and emitted once no later slice can produce an earlier one; on emission the
//! refractory period (per pixel), random drops, and the optional event-rate cap apply, in that
//! order. Randomness comes from per-slice streams keyed by (seed, slice), so the output depends
//! only on the scene and its seed. Memory: a few per-pixel arrays plus one slice of events.

use super::distract::capsule_row;
use super::limits::{MAX_DRONES, MAX_DURATION_US, MAX_LAMPS, MAX_MOVERS, MAX_SIDE};
use super::rng::{hash, splitmix64, unit, Rng};
use super::scene::{Drone, Pose, Scene};
use crate::error::Result;
use crate::events::{EventBatch, EventSink};
use std::f64::consts::{PI, TAU};

/// What produced an event (for tests and diagnostics; not written to files).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Origin {
    Noise,
    HotPixel,
    /// Body outline of drone index `i` (0-based position in `Scene::drones`).
    Body(usize),
    /// Blade edges of drone index `i`.
    Rotor(usize),
    /// Flicker of lamp index `i` (0-based position in `Scene::lamps`).
    Lamp(usize),
    /// Edges of mover index `i` (in `Scene::movers`).
    Mover(usize),
}

/// First origin codes of lamps and movers: above every drone's.
const LAMP_CODE: u64 = 2 + 2 * MAX_DRONES as u64;
const MOVER_CODE: u64 = LAMP_CODE + MAX_LAMPS as u64;
const _: () =
    assert!(MOVER_CODE + MAX_MOVERS as u64 <= 1 << 11, "origin codes must fit the key's 11 bits");

impl Origin {
    fn code(self) -> u64 {
        match self {
            Origin::Noise => 0,
            Origin::HotPixel => 1,
            Origin::Body(i) => 2 + 2 * i as u64,
            Origin::Rotor(i) => 3 + 2 * i as u64,
            Origin::Lamp(i) => LAMP_CODE + i as u64,
            Origin::Mover(i) => MOVER_CODE + i as u64,
        }
    }

    fn from_code(c: u64) -> Origin {
        match c {
            0 => Origin::Noise,
            1 => Origin::HotPixel,
            c if c >= MOVER_CODE => Origin::Mover((c - MOVER_CODE) as usize),
            c if c >= LAMP_CODE => Origin::Lamp((c - LAMP_CODE) as usize),
            c if c % 2 == 0 => Origin::Body((c as usize - 2) / 2),
            c => Origin::Rotor((c as usize - 3) / 2),
        }
    }

    /// The drone this event belongs to, if any.
    pub fn drone(self) -> Option<usize> {
        match self {
            Origin::Body(i) | Origin::Rotor(i) => Some(i),
            _ => None,
        }
    }
}

// Sort key: t (30 bits, µs) | y (11) | x (11) | p (1) | origin (11). Sorting keys sorts by time
// first and breaks ties by content, so the order never depends on generation order.
const T_SHIFT: u32 = 34;
// The scene limits fit the key's fields.
const _: () = assert!(MAX_DURATION_US < 1 << 30 && MAX_SIDE <= 1 << 11);

#[inline]
fn key(t: i64, x: u32, y: u32, p: u8, origin: u64) -> u64 {
    ((t as u64) << T_SHIFT) | ((y as u64) << 23) | ((x as u64) << 12) | ((p as u64) << 11) | origin
}

/// A cheap, nearly Gaussian deviate of unit variance from one random word (Irwin–Hall sum of
/// four 16-bit uniforms, scaled): bounded by ±3.46, which is the jitter clip.
#[inline]
fn approx_normal(bits: u64) -> f64 {
    let s = (bits & 0xFFFF) + ((bits >> 16) & 0xFFFF) + ((bits >> 32) & 0xFFFF) + (bits >> 48);
    (s as f64 / 65536.0 - 2.0) * 3f64.sqrt()
}

/// `x.floor()` without the libm call (baseline x86-64 has no rounding instruction).
#[inline]
fn floor(x: f64) -> f64 {
    let i = x as i64 as f64;
    if i > x {
        i - 1.0
    } else {
        i
    }
}

/// atan2 to within 1e-5 rad (Abramowitz & Stegun 4.4.49); at blade speeds that is < 0.1 µs.
#[inline]
fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (mn, mx) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if mx == 0.0 {
        return 0.0;
    }
    let a = mn / mx;
    let s = a * a;
    let mut r =
        a * (0.9998660 + s * (-0.3302995 + s * (0.1801410 + s * (-0.0851330 + s * 0.0208351))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 {
        -r
    } else {
        r
    }
}

/// Counts of what was emitted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct GenStats {
    pub events: u64,
    pub on: u64,
    /// Events suppressed by the refractory period, dropped at random, or cut by the rate cap.
    pub refractory: u64,
    pub dropped: u64,
    pub rate_capped: u64,
}

/// Streaming generator for one scene. Call [`Generator::step`] until it returns false.
pub struct Generator<'a> {
    scene: &'a Scene,
    slice: i64,
    n_slices: i64,
    /// Blade angle per drone per rotor (rad, reduced modulo 2π).
    phases: Vec<Vec<f64>>,
    /// Per pixel: current log intensity and the reference of the last event (body model).
    lum: Vec<f32>,
    lref: Vec<f32>,
    /// Per pixel: time of the last fired event (µs).
    last_fire: Vec<i32>,
    pending: Vec<u64>,
    fresh: Vec<u64>,
    stats: GenStats,
    /// Seed part of the per-pixel threshold hash.
    pixel_salt: u64,
    /// Body distance cache (see `body_events`): per pixel the signed distance last computed,
    /// the owner drone's travel then, and the owner (drone index + 1, 0 = none).
    sdf_cache: Vec<f32>,
    sdf_travel: Vec<f32>,
    sdf_owner: Vec<u16>,
    /// Per drone: a bound on how far any point of its body has moved since t = 0 (pixels).
    travel: Vec<f64>,
    /// Off only in the test that proves the cache changes nothing.
    use_sdf_cache: bool,
    /// Per lamp: its events of one half period, sorted by phase (see the module notes).
    lamp_tables: Vec<LampTable>,
    /// Movers' per-pixel log intensity and reference, and the slice that last updated each
    /// pixel (so that overlapping movers update it once); empty without movers.
    mover_lum: Vec<f32>,
    mover_ref: Vec<f32>,
    mover_stamp: Vec<u32>,
    mover_passes: u32,
}

/// One lamp's events over a half period `θ mod π ∈ [0, π)`, sorted by phase.
#[derive(Default)]
struct LampTable {
    phase: Vec<f64>,
    x: Vec<u16>,
    y: Vec<u16>,
    p: Vec<u8>,
}

const NEVER: i32 = i32::MIN / 2;

impl<'a> Generator<'a> {
    pub fn new(scene: &'a Scene) -> Generator<'a> {
        let g = scene.config.geometry;
        let n = g.width as usize * g.height as usize;
        let slice_us = scene.config.slice_us.max(1);
        let dur = scene.duration_us();
        let mut gen = Generator {
            scene,
            slice: 0,
            n_slices: (dur + slice_us - 1) / slice_us,
            phases: scene
                .drones
                .iter()
                .map(|d| d.rotors.iter().map(|r| r.phase0).collect())
                .collect(),
            lum: vec![0.0; n],
            lref: vec![0.0; n],
            last_fire: vec![NEVER; n],
            pending: Vec::new(),
            fresh: Vec::new(),
            stats: GenStats::default(),
            pixel_salt: hash(&[scene.seed, 3]),
            sdf_cache: vec![0.0; n],
            sdf_travel: vec![0.0; n],
            sdf_owner: vec![0; n],
            travel: vec![0.0; scene.drones.len()],
            use_sdf_cache: true,
            lamp_tables: Vec::new(),
            mover_lum: Vec::new(),
            mover_ref: Vec::new(),
            mover_stamp: Vec::new(),
            mover_passes: 0,
        };
        gen.lamp_tables = (0..scene.lamps.len()).map(|i| gen.lamp_table(i)).collect();
        if !scene.movers.is_empty() {
            gen.mover_lum = vec![0.0; n];
            gen.mover_ref = vec![0.0; n];
            gen.mover_stamp = vec![0; n];
            // As the bodies: each mover starts in place.
            gen.mover_pass(0, 0, None);
        }
        // Start with each body already in place, so t = 0 has no spurious burst.
        for d in &scene.drones {
            let pose = d.pose(0.0);
            let (x1, y1, x2, y2) = gen.region(d, &pose, &pose);
            for y in y1..y2 {
                for x in x1..x2 {
                    let l = gen.body_log(d, &pose, x, y);
                    let i = y as usize * g.width as usize + x as usize;
                    gen.lum[i] = l;
                    gen.lref[i] = l;
                }
            }
        }
        gen
    }

    pub fn stats(&self) -> GenStats {
        self.stats
    }

    /// Simulated time reached so far (µs).
    pub fn time_us(&self) -> i64 {
        (self.slice * self.scene.config.slice_us.max(1)).min(self.scene.duration_us())
    }

    /// Generate one slice and append every event that is now final (time-sorted) to `out`,
    /// with its origin to `origins` when given. Returns false once the scene is exhausted.
    pub fn step(&mut self, out: &mut EventBatch, origins: Option<&mut Vec<Origin>>) -> bool {
        if self.slice >= self.n_slices {
            return false;
        }
        let cfg = &self.scene.config;
        let slice_us = cfg.slice_us.max(1);
        let t0 = self.slice * slice_us;
        let t1 = (t0 + slice_us).min(self.scene.duration_us());
        let mut rng = Rng::new(&[self.scene.seed, 1, self.slice as u64]);
        self.fresh.clear();
        for (i, d) in self.scene.drones.iter().enumerate() {
            self.rotor_events(i, d, t0, t1, &mut rng);
            self.body_events(i, d, t0, t1, &mut rng);
        }
        self.noise_events(t0, t1, &mut rng);
        if !self.scene.lamps.is_empty() || !self.scene.movers.is_empty() {
            // Their own stream: the other sources draw the same numbers with or without them.
            let mut drng = Rng::new(&[self.scene.seed, 4, self.slice as u64]);
            self.lamp_events(t0, t1, &mut drng);
            self.mover_pass(t0, t1, Some(&mut drng));
        }
        self.pending.append(&mut self.fresh);
        self.pending.sort_unstable();
        self.slice += 1;
        let last = self.slice >= self.n_slices;
        let watermark = if last {
            self.scene.duration_us()
        } else {
            t1 - (3.5 * cfg.sensor.jitter_us).ceil() as i64 - 1
        };
        let n_ready = self.pending.partition_point(|&k| ((k >> T_SHIFT) as i64) < watermark);
        let mut erng = Rng::new(&[self.scene.seed, 2, self.slice as u64]);
        self.emit(n_ready, t1 - t0, out, origins, &mut erng);
        self.pending.drain(..n_ready);
        if last {
            self.pending.clear(); // events jittered past the end of the recording
        }
        true
    }

    fn emit(
        &mut self,
        n: usize,
        dt_us: i64,
        out: &mut EventBatch,
        mut origins: Option<&mut Vec<Origin>>,
        rng: &mut Rng,
    ) {
        let s = &self.scene.config.sensor;
        let w = self.scene.config.geometry.width as usize;
        let start = out.len();
        for &k in &self.pending[..n] {
            let t = (k >> T_SHIFT) as i64;
            let y = ((k >> 23) & 0x7FF) as u16;
            let x = ((k >> 12) & 0x7FF) as u16;
            let p = ((k >> 11) & 1) as u8;
            let idx = y as usize * w + x as usize;
            if (t as i32).wrapping_sub(self.last_fire[idx]) < s.refractory_us as i32 {
                self.stats.refractory += 1;
                continue;
            }
            self.last_fire[idx] = t as i32;
            if s.drop_prob > 0.0 && rng.chance(s.drop_prob) {
                self.stats.dropped += 1;
                continue;
            }
            out.t.push(t);
            out.x.push(x);
            out.y.push(y);
            out.p.push(p);
            if let Some(o) = origins.as_deref_mut() {
                o.push(Origin::from_code(k & 0x7FF));
            }
        }
        if let Some(cap) = s.max_rate {
            let allowed = cap * dt_us as f64 * 1e-6;
            let got = out.len() - start;
            if got as f64 > allowed {
                let keep_p = allowed / got as f64;
                let mut j = start;
                for i in start..out.len() {
                    if rng.chance(keep_p) {
                        out.t[j] = out.t[i];
                        out.x[j] = out.x[i];
                        out.y[j] = out.y[i];
                        out.p[j] = out.p[i];
                        if let Some(o) = origins.as_deref_mut() {
                            o[j] = o[i];
                        }
                        j += 1;
                    }
                }
                self.stats.rate_capped += (out.len() - j) as u64;
                out.truncate(j);
                if let Some(o) = origins {
                    o.truncate(j);
                }
            }
        }
        let added = &out.p[start..];
        self.stats.events += added.len() as u64;
        self.stats.on += added.iter().map(|&p| p as u64).sum::<u64>();
    }

    #[inline]
    fn push(&mut self, t: f64, x: u32, y: u32, p: u8, origin: Origin, rng: &mut Rng) {
        let j = self.scene.config.sensor.jitter_us;
        let t = if j > 0.0 { t + j * approx_normal(rng.next_u64()) } else { t };
        let t = (floor(t + 0.5) as i64).max(0);
        self.fresh.push(key(t, x, y, p, origin.code()));
    }

    /// Contrast threshold of pixel (x, y): the configured one with a fixed per-pixel mismatch.
    #[inline]
    fn threshold(&self, x: u32, y: u32) -> f64 {
        let s = &self.scene.config.sensor;
        if s.threshold_mismatch == 0.0 {
            return s.threshold;
        }
        let mut st = self.pixel_salt ^ ((x as u64) << 32 | y as u64);
        let h = splitmix64(&mut st);
        // Sum of three uniforms, scaled to unit variance: cheap and close to normal.
        let u = unit(h) + unit(h << 21) + unit(h << 42) - 1.5;
        (s.threshold * (1.0 + s.threshold_mismatch * 2.0 * u)).max(0.05)
    }

    fn rotor_events(&mut self, di: usize, d: &Drone, t0: i64, t1: i64, rng: &mut Rng) {
        let g = self.scene.config.geometry;
        let s = &self.scene.config.sensor;
        let (ts0, ts1) = (t0 as f64 * 1e-6, t1 as f64 * 1e-6);
        let dt_us = (t1 - t0) as f64;
        let pose = d.pose(0.5 * (ts0 + ts1));
        let pitch = TAU / d.blades as f64;
        let inv_pitch = 1.0 / pitch;
        let contrast = (1.0 / s.blade_brightness).ln();
        let max_n = s.max_events_per_edge.max(1);
        for ri in 0..d.rotors.len() {
            let rpm0 = d.rotor_rpm(ri, ts0);
            let rpm1 = d.rotor_rpm(ri, ts1);
            let dtheta = TAU * (rpm0 + rpm1) / 120.0 * (ts1 - ts0);
            let theta0 = self.phases[di][ri].rem_euclid(TAU);
            let theta1 = theta0 + dtheta;
            self.phases[di][ri] = theta1;
            if dtheta <= 0.0 {
                continue;
            }
            let omega = dtheta / dt_us; // rad per µs
            let spin = d.rotors[ri].spin;
            let (rcx, rcy) = d.rotor_center(&pose, ri);
            let rx = d.rotor_radius * pose.s;
            let ry = rx * pose.f;
            let ya = (rcy - ry).floor().max(0.0) as u32;
            let yb = ((rcy + ry).ceil().max(0.0) as u32).min(g.height);
            let hub2 = d.hub * d.hub;
            let wmax = g.width as f64 - 1.0;
            for y in ya..yb {
                let dy = (y as f64 + 0.5 - rcy) / ry;
                if dy * dy > 1.0 {
                    continue;
                }
                // Pixels of this row whose centres lie in the disc.
                let half = (1.0 - dy * dy).sqrt() * rx;
                let xl = floor(rcx - half - 0.5) + 1.0;
                let xr = floor(rcx + half - 0.5);
                if xr < 0.0 || xl > wmax {
                    continue;
                }
                for x in (xl.max(0.0) as u32)..=(xr.min(wmax) as u32) {
                    let dx = (x as f64 + 0.5 - rcx) / rx;
                    let r2 = dx * dx + dy * dy;
                    if !(hub2..=1.0).contains(&r2) {
                        continue;
                    }
                    if d.occludes_rotor(&pose, ri, x as f64 + 0.5, y as f64 + 0.5) {
                        continue;
                    }
                    let rho = r2.sqrt();
                    let phi = spin * atan2(dy, dx);
                    let phi = if phi < 0.0 { phi + TAU } else { phi };
                    let delta = (d.chord / rho).min(0.6 * pitch);
                    // Time for the edge to sweep across one pixel, µs.
                    let tau = (1.0 / (omega * rho * rx)).min(s.max_edge_us);
                    let n_mean = contrast / self.threshold(x, y);
                    for (edge, p) in [(phi, 0u8), (phi + delta, 1u8)] {
                        // Crossings θ = edge + m·pitch inside (θ0, θ1].
                        let mut m = floor((theta0 - edge) * inv_pitch) + 1.0;
                        loop {
                            let th = edge + m * pitch;
                            if th > theta1 {
                                break;
                            }
                            let te = t0 as f64 + (th - theta0) / omega;
                            let n = ((n_mean + rng.f64()).floor() as u32).clamp(1, max_n);
                            for k in 0..n {
                                let t = te + tau * (k as f64 + 0.5) / n as f64;
                                self.push(t, x, y, p, Origin::Rotor(di), rng);
                            }
                            m += 1.0;
                        }
                    }
                }
            }
        }
    }

    /// Pixel range covering the body at both poses, padded by a pixel, clipped to the sensor.
    fn region(&self, d: &Drone, a: &Pose, b: &Pose) -> (u32, u32, u32, u32) {
        let g = self.scene.config.geometry;
        let (ax1, ay1, ax2, ay2) = d.body_extent(a);
        let (bx1, by1, bx2, by2) = d.body_extent(b);
        let clip = |v: f64, hi: u32| (v.max(0.0) as u32).min(hi);
        (
            clip(ax1.min(bx1).floor() - 1.0, g.width),
            clip(ay1.min(by1).floor() - 1.0, g.height),
            clip(ax2.max(bx2).ceil() + 1.0, g.width),
            clip(ay2.max(by2).ceil() + 1.0, g.height),
        )
    }

    /// Log intensity of pixel (x, y) given the body at `pose` (area coverage from the signed
    /// distance of the pixel centre, so motion below a pixel changes the intensity smoothly).
    #[inline]
    fn body_log(&self, d: &Drone, pose: &Pose, x: u32, y: u32) -> f32 {
        self.log_of_sdf(d.body_sdf_px(pose, x as f64 + 0.5, y as f64 + 0.5))
    }

    #[inline]
    fn log_of_sdf(&self, sd: f64) -> f32 {
        let cov = (0.5 - sd).clamp(0.0, 1.0);
        let b = self.scene.config.sensor.body_brightness;
        (1.0 + (b - 1.0) * cov).ln() as f32
    }

    fn body_events(&mut self, di: usize, d: &Drone, t0: i64, t1: i64, rng: &mut Rng) {
        let w = self.scene.config.geometry.width as usize;
        let pose0 = d.pose(t0 as f64 * 1e-6);
        let pose1 = d.pose(t1 as f64 * 1e-6);
        let (x1, y1, x2, y2) = self.region(d, &pose0, &pose1);
        let dt = (t1 - t0) as f64;
        // At a fixed pixel the distance changes by at most `moved` per slice (a shift of the
        // centre by Δc changes it by ≤ |Δc|/f, a scale change by ≤ |Δs|·2·(reach + 1)/f over
        // the region), so a pixel whose cached distance exceeds the growth of `travel` since
        // by a pixel still has the same (zero or full) coverage: skip it.
        let reach = (1.0 + d.arm_half_width).max(d.body_half_length + d.body_radius);
        let moved = (((pose1.cx - pose0.cx).powi(2) + (pose1.cy - pose0.cy).powi(2)).sqrt()
            + (pose1.s - pose0.s).abs() * 2.0 * (reach + 1.0))
            / pose1.f;
        self.travel[di] += moved;
        let travel = self.travel[di];
        let owner = di as u16 + 1;
        for y in y1..y2 {
            for x in x1..x2 {
                let idx = y as usize * w + x as usize;
                if self.use_sdf_cache
                    && self.sdf_owner[idx] == owner
                    && (self.sdf_cache[idx].abs() as f64) - (travel - self.sdf_travel[idx] as f64)
                        > 1.0
                {
                    continue;
                }
                let sd = d.body_sdf_px(&pose1, x as f64 + 0.5, y as f64 + 0.5);
                self.sdf_cache[idx] = sd as f32;
                self.sdf_travel[idx] = travel as f32;
                self.sdf_owner[idx] = owner;
                let l_new = self.log_of_sdf(sd);
                let l_old = self.lum[idx];
                self.lum[idx] = l_new;
                let r = self.lref[idx];
                self.lref[idx] =
                    self.ideal_pixel(r, l_old, l_new, t0, dt, x, y, Origin::Body(di), rng);
            }
        }
    }

    /// An ideal DVS pixel whose log intensity went from `l_old` to `l_new` linearly over
    /// `[t0, t0 + dt]` with reference `r`: one event per threshold crossed, at the
    /// interpolated time. Returns the new reference.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn ideal_pixel(
        &mut self,
        mut r: f32,
        l_old: f32,
        l_new: f32,
        t0: i64,
        dt: f64,
        x: u32,
        y: u32,
        origin: Origin,
        rng: &mut Rng,
    ) -> f32 {
        let c = self.threshold(x, y) as f32;
        if (l_new - r).abs() < c {
            return r;
        }
        let span = l_new - l_old;
        while l_new - r >= c || r - l_new >= c {
            let (p, level) = if l_new > r { (1u8, r + c) } else { (0u8, r - c) };
            let frac = if span != 0.0 { ((level - l_old) / span).clamp(0.0, 1.0) } else { 1.0 };
            self.push(t0 as f64 + frac as f64 * dt, x, y, p, origin, rng);
            r = level;
        }
        r
    }

    /// The steady-flicker events of lamp `li` over one half period (see the module notes).
    fn lamp_table(&self, li: usize) -> LampTable {
        let lamp = &self.scene.lamps[li];
        let g = self.scene.config.geometry;
        let mut rows: Vec<(f64, u16, u16, u8)> = Vec::new();
        let Some(b) = lamp.bbox(g) else { return LampTable::default() };
        let salt = hash(&[self.scene.seed, 5, li as u64]);
        for y in b.y1 as u32..b.y2 as u32 {
            for x in b.x1 as u32..b.x2 as u32 {
                let cov = lamp.coverage(x, y);
                if cov <= 0.0 {
                    continue;
                }
                let (base, amp) = lamp.levels(cov);
                let (lmin, lmax) = (base.ln(), (base + amp).ln());
                let c = self.threshold(x, y);
                let mut st = salt ^ ((x as u64) << 32 | y as u64);
                let off = unit(splitmix64(&mut st)) * c;
                // Reference levels off + j·c inside [lmin, lmax]: falling, the pixel fires OFF
                // down to the lowest, rising ON up to the highest.
                let (j_lo, j_hi) =
                    (((lmin - off) / c).ceil() as i64, ((lmax - off) / c).floor() as i64);
                let phase_of =
                    |j: i64| (((off + j as f64 * c).exp() - base) / amp).clamp(0.0, 1.0).asin();
                for j in j_lo..j_hi {
                    rows.push((phase_of(j + 1), x as u16, y as u16, 1));
                    rows.push((PI - phase_of(j), x as u16, y as u16, 0));
                }
            }
        }
        rows.sort_unstable_by(|a, b| {
            a.0.total_cmp(&b.0).then((a.2, a.1, a.3).cmp(&(b.2, b.1, b.3)))
        });
        LampTable {
            phase: rows.iter().map(|r| r.0).collect(),
            x: rows.iter().map(|r| r.1).collect(),
            y: rows.iter().map(|r| r.2).collect(),
            p: rows.iter().map(|r| r.3).collect(),
        }
    }

    fn lamp_events(&mut self, t0: i64, t1: i64, rng: &mut Rng) {
        let tables = std::mem::take(&mut self.lamp_tables);
        let scene = self.scene;
        for (li, tab) in tables.iter().enumerate() {
            let lamp = &scene.lamps[li];
            let w = TAU * lamp.mains_hz * 1e-6; // rad per µs
            let (th0, th1) = (w * t0 as f64 + lamp.phase, w * t1 as f64 + lamp.phase);
            // Each half period k covers θ ∈ [kπ, (k + 1)π); this slice covers [th0, th1).
            let mut k = floor(th0 / PI);
            while k * PI < th1 {
                let base = k * PI;
                let (lo, hi) = ((th0 - base).max(0.0), (th1 - base).min(PI));
                let a = tab.phase.partition_point(|&v| v < lo);
                let b = tab.phase.partition_point(|&v| v < hi);
                for e in a..b {
                    let t = (base + tab.phase[e] - lamp.phase) / w;
                    self.push(t, tab.x[e] as u32, tab.y[e] as u32, tab.p[e], Origin::Lamp(li), rng);
                }
                k += 1.0;
            }
        }
        self.lamp_tables = tables;
    }

    /// Update every pixel near a mover to its intensity at `t1` (movers' coverage multiplies
    /// the sky's brightness), firing events when `rng` is given; without it (t = 0) only set
    /// the state. Only a pixel within half a pixel of the capsule's edge at `t0` or `t1` can
    /// change its coverage (motion per slice is well below the radius), so each row visits the
    /// hull of the capsules grown by half a pixel, less the part inside both shrunk by half a
    /// pixel.
    fn mover_pass(&mut self, t0: i64, t1: i64, mut rng: Option<&mut Rng>) {
        let g = self.scene.config.geometry;
        let w = g.width as usize;
        self.mover_passes += 1;
        let stamp = self.mover_passes;
        let (ts0, ts1) = (t0 as f64 * 1e-6, t1 as f64 * 1e-6);
        let scene = self.scene;
        let movers = &scene.movers;
        let segs: Vec<([f64; 4], [f64; 4])> =
            movers.iter().map(|m| (m.segment(ts0), m.segment(ts1))).collect();
        // Per mover: its box at t1 (pixels outside it have no coverage) and its log brightness.
        let boxes: Vec<[f64; 4]> = movers
            .iter()
            .zip(&segs)
            .map(|(m, (_, s))| {
                let r = m.radius + 0.5;
                [s[0].min(s[2]) - r, s[1].min(s[3]) - r, s[0].max(s[2]) + r, s[1].max(s[3]) + r]
            })
            .collect();
        let ln_b: Vec<f64> = movers.iter().map(|m| m.brightness.ln()).collect();
        let dt = (t1 - t0) as f64;
        for mi in 0..movers.len() {
            let (s0, s1) = &segs[mi];
            let (r, inner) = (movers[mi].radius + 0.51, movers[mi].radius - 0.51);
            let ylo = (s0[1].min(s0[3]).min(s1[1]).min(s1[3]) - r).floor().max(0.0) as u32;
            let yhi =
                ((s0[1].max(s0[3]).max(s1[1]).max(s1[3]) + r).ceil().max(0.0) as u32).min(g.height);
            for y in ylo..yhi {
                let yc = y as f64 + 0.5;
                let (a, b) = (capsule_row(s0, r, yc), capsule_row(s1, r, yc));
                let Some((lo, hi)) = (match (a, b) {
                    (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
                    (a, b) => a.or(b),
                }) else {
                    continue;
                };
                // Pixel centres x + 0.5 in [lo, hi] and not in [ilo, ihi].
                let xa = (lo - 0.5).ceil().max(0.0);
                let xb = (hi - 0.5).floor().min(g.width as f64 - 1.0);
                if xb < xa {
                    continue;
                }
                let (ilo, ihi) = match (inner > 0.0)
                    .then(|| (capsule_row(s0, inner, yc), capsule_row(s1, inner, yc)))
                {
                    Some((Some(a), Some(b))) => (a.0.max(b.0), a.1.min(b.1)),
                    _ => (f64::INFINITY, f64::NEG_INFINITY),
                };
                for x in xa as u32..=xb as u32 {
                    let xc = x as f64 + 0.5;
                    if xc > ilo && xc < ihi {
                        continue;
                    }
                    let idx = y as usize * w + x as usize;
                    if self.mover_stamp[idx] == stamp {
                        continue;
                    }
                    self.mover_stamp[idx] = stamp;
                    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                    let mut l = 0.0;
                    for (j, o) in movers.iter().enumerate() {
                        let bx = &boxes[j];
                        if px < bx[0] || px > bx[2] || py < bx[1] || py > bx[3] {
                            continue;
                        }
                        let cov = o.coverage(&segs[j].1, x, y);
                        if cov >= 1.0 {
                            l += ln_b[j];
                        } else if cov > 0.0 {
                            l += (1.0 + (o.brightness - 1.0) * cov).ln();
                        }
                    }
                    let l_new = l as f32;
                    let l_old = self.mover_lum[idx];
                    self.mover_lum[idx] = l_new;
                    match rng.as_deref_mut() {
                        Some(rng) => {
                            let r = self.mover_ref[idx];
                            self.mover_ref[idx] = self.ideal_pixel(
                                r,
                                l_old,
                                l_new,
                                t0,
                                dt,
                                x,
                                y,
                                Origin::Mover(mi),
                                rng,
                            );
                        }
                        None => self.mover_ref[idx] = l_new,
                    }
                }
            }
        }
    }

    fn noise_events(&mut self, t0: i64, t1: i64, rng: &mut Rng) {
        let s = &self.scene.config.sensor;
        let g = self.scene.config.geometry;
        let dt = (t1 - t0) as f64;
        let n = rng.poisson(s.noise_rate * dt * 1e-6);
        let on = s.noise_on_fraction;
        for _ in 0..n {
            let x = rng.below(g.width as u64) as u32;
            let y = rng.below(g.height as u64) as u32;
            let t = t0 as f64 + rng.f64() * dt;
            let p = rng.chance(on) as u8;
            self.push(t, x, y, p, Origin::Noise, rng);
        }
        for &(x, y, rate) in &self.scene.hot_pixels {
            let n = rng.poisson(rate * dt * 1e-6);
            for _ in 0..n {
                let t = t0 as f64 + rng.f64() * dt;
                let p = rng.chance(0.5) as u8;
                self.push(t, x as u32, y as u32, p, Origin::HotPixel, rng);
            }
        }
    }
}

impl Scene {
    /// All events with `t ∈ [t0_us, t1_us)`, in time order, generated from t = 0 (so they are
    /// exactly the events a full run writes in that range). For tests and small scenes.
    pub fn events(&self, t0_us: i64, t1_us: i64) -> EventBatch {
        self.labelled_events(t0_us, t1_us).0
    }

    /// Like [`Scene::events`], with what produced each event.
    pub fn labelled_events(&self, t0_us: i64, t1_us: i64) -> (EventBatch, Vec<Origin>) {
        let mut gen = Generator::new(self);
        let mut all = EventBatch::default();
        let mut orig = Vec::new();
        let mut chunk = EventBatch::default();
        let mut corig = Vec::new();
        while gen.step(&mut chunk, Some(&mut corig)) {
            for (e, &o) in chunk.iter().zip(&corig) {
                if e.t >= t0_us && e.t < t1_us {
                    all.push(e);
                    orig.push(o);
                }
            }
            let done = chunk.t.last().is_some_and(|&t| t >= t1_us);
            chunk.clear();
            corig.clear();
            if done {
                break;
            }
        }
        (all, orig)
    }

    /// Stream the whole scene into `sink` in batches of about `batch` events, calling
    /// `progress(simulated µs)` after each batch. Memory stays bounded by the batch and a slice.
    pub fn write_events(
        &self,
        sink: &mut dyn EventSink,
        batch: usize,
        progress: &mut dyn FnMut(i64),
    ) -> Result<GenStats> {
        let mut gen = Generator::new(self);
        let mut buf = EventBatch::with_capacity(batch + 8192);
        let mut reported = 0;
        while gen.step(&mut buf, None) {
            if buf.len() >= batch {
                sink.write_batch(&buf)?;
                buf.clear();
            }
            let now = gen.time_us();
            if now - reported >= 100_000 {
                progress(now - reported);
                reported = now;
            }
        }
        if !buf.is_empty() {
            sink.write_batch(&buf)?;
        }
        progress(gen.time_us() - reported);
        Ok(gen.stats())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Geometry;
    use crate::synth::scene::SceneConfig;

    fn run(scene: &Scene, cache: bool) -> (EventBatch, Vec<Origin>) {
        let mut g = Generator::new(scene);
        g.use_sdf_cache = cache;
        let (mut b, mut o) = (EventBatch::default(), Vec::new());
        while g.step(&mut b, Some(&mut o)) {}
        (b, o)
    }

    #[test]
    #[cfg_attr(
        miri,
        ignore = "pure arithmetic over millions of samples, hours under Miri; touches no unsafe code"
    )]
    fn fast_atan2_and_floor_match_std() {
        for i in 0..20_000 {
            let a = i as f64 * 0.000314159 * 2.0 - 3.1;
            for r in [0.3, 7.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                assert!((atan2(y, x) - y.atan2(x)).abs() < 1.2e-5, "{a}");
            }
            let v = (i as f64 - 10_000.0) * 0.37;
            assert_eq!(floor(v), v.floor());
        }
    }

    #[test]
    #[cfg_attr(
        miri,
        ignore = "pure arithmetic over millions of samples, hours under Miri; touches no unsafe code"
    )]
    fn body_distance_cache_changes_no_event() {
        let cfg = SceneConfig {
            geometry: Geometry { width: 320, height: 240 },
            duration_s: 1.5,
            drones: 2,
            ..SceneConfig::default()
        };
        let scene = Scene::new(cfg, 11);
        let (a, oa) = run(&scene, true);
        let (b, ob) = run(&scene, false);
        let body = oa.iter().filter(|o| matches!(o, Origin::Body(_))).count();
        assert!(body > 1000, "the scene must have body events to compare: {body}");
        assert_eq!(a, b);
        assert_eq!(oa, ob);
    }

    #[test]
    #[cfg_attr(
        miri,
        ignore = "pure arithmetic over millions of samples, hours under Miri; touches no unsafe code"
    )]
    fn events_are_time_sorted_and_inside_the_sensor() {
        let cfg = SceneConfig {
            geometry: Geometry { width: 200, height: 150 },
            duration_s: 0.5,
            ..SceneConfig::default()
        };
        let (b, _) = run(&Scene::new(cfg, 5), true);
        assert!(b.len() > 10_000);
        assert!(b.t.windows(2).all(|w| w[0] <= w[1]));
        assert!(b.x.iter().all(|&x| x < 200) && b.y.iter().all(|&y| y < 150));
        assert!(*b.t.first().unwrap() >= 0 && *b.t.last().unwrap() < 500_000);
    }
}
