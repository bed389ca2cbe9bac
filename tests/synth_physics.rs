//! The generator checked against its own physics: blade passage rates, events per edge, event
//! rates, boxes that contain the drone, RPM that leads the manoeuvre.

use rotorcast::events::{EventBatch, Geometry};
use rotorcast::fred::annotations::FRAME_PERIOD_US;
use rotorcast::synth::{DroneClass, MotionKind, Origin, Scene, SceneConfig, SensorConfig};

fn steady(class: DroneClass, blades: Option<u32>, sensor: SensorConfig, seed: u64) -> Scene {
    let cfg = SceneConfig {
        geometry: Geometry { width: 200, height: 150 },
        duration_s: 0.6,
        drones: 1,
        classes: vec![class],
        blades,
        motion: MotionKind::Steady,
        sensor,
        ..SceneConfig::default()
    };
    Scene::new(cfg, seed)
}

/// Pixels well inside each rotor disc (normalised radius 0.45–0.9), clear of body and arms:
/// (rotor index, x, y).
fn disc_pixels(scene: &Scene) -> Vec<(usize, u16, u16)> {
    let d = &scene.drones[0];
    let pose = d.pose(0.0);
    let mut out = Vec::new();
    for ri in 0..d.rotors.len() {
        let (cx, cy) = d.rotor_center(&pose, ri);
        let rx = d.rotor_radius * pose.s;
        let ry = rx * pose.f;
        for k in 0..6 {
            let a = k as f64 * 1.047 + 0.3;
            let r = if k % 2 == 0 { 0.55 } else { 0.8 };
            let (x, y) = ((cx + r * rx * a.cos()).floor(), (cy + r * ry * a.sin()).floor());
            let (dx, dy) = ((x + 0.5 - cx) / rx, (y + 0.5 - cy) / ry);
            let rho = (dx * dx + dy * dy).sqrt();
            if (0.45..0.9).contains(&rho) && !d.occludes_rotor(&pose, ri, x + 0.5, y + 0.5) {
                out.push((ri, x as u16, y as u16));
            }
        }
    }
    out
}

/// Events at one pixel, in time order: (t, p).
fn at_pixel(b: &EventBatch, x: u16, y: u16) -> Vec<(i64, u8)> {
    b.iter().filter(|e| e.x == x && e.y == y).map(|e| (e.t, e.p)).collect()
}

/// Blade passages: start times of OFF runs (a leading edge), and the OFF count of each run.
fn passages(ev: &[(i64, u8)]) -> Vec<(i64, usize)> {
    let mut out: Vec<(i64, usize)> = Vec::new();
    let mut prev = 1u8;
    for &(t, p) in ev {
        if p == 0 {
            if prev == 1 {
                out.push((t, 0));
            }
            if let Some(last) = out.last_mut() {
                last.1 += 1;
            }
        }
        prev = p;
    }
    out
}

#[test]
fn blade_passage_rate_at_a_disc_pixel_is_blades_times_rev_per_s() {
    for (class, blades, seed) in [
        (DroneClass::DjiMini2, None, 1),
        (DroneClass::DarwinFpvCineape20, None, 2),
        (DroneClass::BetafpvAir75, Some(3), 3),
    ] {
        let scene = steady(class, blades, SensorConfig::clean(), seed);
        let d = &scene.drones[0];
        let nb = d.blades as f64;
        let hover: f64 = d.rpm.rotors.iter().map(|r| r.hover).sum::<f64>() / d.rotors.len() as f64;
        assert!((scene.window_mean_rpm(0, 0.1, 0.2) - hover).abs() < 1e-9);
        assert!((scene.truth_at(3)[0].mean_rpm() - hover).abs() < 1e-9);
        let ev = scene.events(0, scene.duration_us());
        let pixels = disc_pixels(&scene);
        assert!(pixels.len() >= 12, "{class:?}: too few disc pixels {}", pixels.len());
        for &(ri, x, y) in &pixels {
            let rev_s = d.rotor_rpm(ri, 0.0) / 60.0;
            let pass = passages(&at_pixel(&ev, x, y));
            // Skip the first 50 ms, count over the rest: the rate from first to last passage.
            let pass: Vec<_> = pass.into_iter().filter(|p| p.0 >= 50_000).collect();
            assert!(pass.len() > 30, "{class:?} ({x},{y}): {} passages", pass.len());
            let span_s = (pass.last().unwrap().0 - pass[0].0) as f64 * 1e-6;
            let rate = (pass.len() - 1) as f64 / span_s;
            let want = nb * rev_s;
            assert!((rate / want - 1.0).abs() < 0.01, "{class:?} ({x},{y}): {rate:.1}/s, want {want:.1}/s");
            // 1–3 events per edge (no drops in the clean sensor).
            assert!(pass.iter().all(|p| (1..=3).contains(&p.1)), "{class:?} ({x},{y}): {:?}", pass);
        }
    }
}

#[test]
fn trailing_edge_interval_is_the_blade_period_with_noise_jitter_and_drops() {
    let scene = steady(DroneClass::DjiMini3, None, SensorConfig::default(), 9);
    let d = &scene.drones[0];
    let ev = scene.events(0, scene.duration_us());
    let mut checked = 0;
    for &(ri, x, y) in &disc_pixels(&scene) {
        // Intervals between trailing edges: ON events that follow an OFF (the first ON of
        // each burst). (docs/method.md §2's estimator measures from the previous burst's *last* ON,
        // which is shorter by the burst's spread; that is the estimator's bias, not the scene's.)
        let mut prev = (0u8, None::<i64>);
        let mut deltas = Vec::new();
        for (t, p) in at_pixel(&ev, x, y) {
            if p == 1 && prev.0 == 0 {
                if let Some(t_prev) = prev.1 {
                    deltas.push(t - t_prev);
                }
                prev.1 = Some(t);
            }
            prev.0 = p;
        }
        deltas.sort_unstable();
        let median = deltas[deltas.len() / 2] as f64;
        let period_us = 1e6 / (d.blades as f64 * d.rotor_rpm(ri, 0.0) / 60.0);
        assert!((median / period_us - 1.0).abs() < 0.01, "({x},{y}): median {median} µs, period {period_us:.1}");
        checked += 1;
    }
    assert!(checked >= 12);
}

fn only_sensor(noise: f64, hot: usize, drop: f64) -> SceneConfig {
    SceneConfig {
        geometry: Geometry { width: 320, height: 240 },
        duration_s: 0.5,
        drones: 0,
        sensor: SensorConfig {
            noise_rate: noise,
            hot_pixels: hot,
            hot_rate: (400.0, 400.0),
            drop_prob: drop,
            ..SensorConfig::default()
        },
        ..SceneConfig::default()
    }
}

#[test]
fn noise_hot_pixel_and_drop_rates_are_as_configured() {
    // Poisson counts: allow 4 σ.
    let check = |got: usize, want: f64, what: &str| {
        assert!((got as f64 - want).abs() < 4.0 * want.sqrt(), "{what}: {got} events, want {want:.0}");
    };
    let scene = Scene::new(only_sensor(200_000.0, 0, 0.0), 1);
    let ev = scene.events(0, scene.duration_us());
    check(ev.len(), 100_000.0, "noise");
    let on = ev.p.iter().filter(|&&p| p == 1).count();
    check(on, 50_000.0, "noise ON");
    let scene = Scene::new(only_sensor(200_000.0, 0, 0.3), 1);
    check(scene.events(0, scene.duration_us()).len(), 70_000.0, "noise with 30 % drops");
    let scene = Scene::new(only_sensor(0.0, 10, 0.0), 1);
    let ev = scene.events(0, scene.duration_us());
    check(ev.len(), 10.0 * 400.0 * 0.5, "hot pixels");
    let hot: Vec<(u16, u16)> = scene.hot_pixels.iter().map(|h| (h.0, h.1)).collect();
    assert!(ev.iter().all(|e| hot.contains(&(e.x, e.y))));
}

#[test]
fn rate_cap_limits_the_event_rate() {
    let mut cfg = only_sensor(2_000_000.0, 0, 0.0);
    cfg.duration_s = 0.2;
    cfg.sensor.max_rate = Some(500_000.0);
    let scene = Scene::new(cfg, 4);
    let n = scene.events(0, scene.duration_us()).len() as f64;
    assert!((n / 100_000.0 - 1.0).abs() < 0.02, "{n} events, want 100 000 (cap 500 k/s × 0.2 s)");
}

#[test]
fn default_scenes_have_fred_like_event_rates() {
    for seed in 0..6 {
        let cfg = SceneConfig { duration_s: 0.25, drones: 1 + seed as usize % 2, ..SceneConfig::default() };
        let scene = Scene::new(cfg, seed);
        let rate = scene.events(0, scene.duration_us()).len() as f64 / 0.25;
        assert!((1e5..4e6).contains(&rate), "seed {seed}: {rate:.0} events/s");
    }
}

#[test]
fn every_drone_event_near_frame_k_lies_in_its_annotated_box() {
    let cfg = SceneConfig {
        geometry: Geometry { width: 640, height: 360 },
        duration_s: 2.5,
        drones: 2,
        ..SceneConfig::default()
    };
    let scene = Scene::new(cfg, 21);
    let (ev, origin) = scene.labelled_events(0, scene.duration_us());
    let mut frames_checked = 0;
    for k in 1..scene.frames() - 1 {
        let tk = k * FRAME_PERIOD_US;
        let lo = ev.t.partition_point(|&t| t < tk - 500);
        let hi = ev.t.partition_point(|&t| t <= tk + 500);
        // Drones are drawn apart (occlusion is not modelled): their boxes never meet.
        let boxes: Vec<_> = scene.truth_at(k).iter().map(|t| t.bbox.unwrap()).collect();
        let (a, b) = (boxes[0], boxes[1]);
        assert!(a.x2 <= b.x1 || b.x2 <= a.x1 || a.y2 <= b.y1 || b.y2 <= a.y1, "frame {k}: {a:?} meets {b:?}");
        for (i, truth) in scene.truth_at(k).iter().enumerate() {
            let b = truth.bbox.expect("drones stay in view");
            let (mut x1, mut x2) = (f64::MAX, f64::MIN);
            let mut n = 0;
            for (j, o) in origin.iter().enumerate().take(hi).skip(lo) {
                if o.drone() != Some(i) {
                    continue;
                }
                let (x, y) = (ev.x[j] as f64, ev.y[j] as f64);
                assert!(
                    x >= b.x1 - 1.0 && x + 1.0 <= b.x2 + 1.0 && y >= b.y1 - 1.0 && y + 1.0 <= b.y2 + 1.0,
                    "frame {k} drone {i}: event ({x},{y}) outside box {b:?}"
                );
                x1 = x1.min(x);
                x2 = x2.max(x + 1.0);
                n += 1;
            }
            if n > 200 {
                // The box is also tight: the events span most of it.
                assert!(x2 - x1 > 0.7 * (b.x2 - b.x1), "frame {k} drone {i}: events span {x1}..{x2} of {b:?}");
                frames_checked += 1;
            }
        }
    }
    assert!(frames_checked > 100, "{frames_checked}");
    // Both sources of drone events occur.
    assert!(origin.iter().any(|o| matches!(o, Origin::Body(_))) && origin.iter().any(|o| matches!(o, Origin::Rotor(_))));
}

#[test]
fn rpm_rises_before_the_acceleration_it_produces() {
    let cfg = SceneConfig { duration_s: 40.0, drones: 1, classes: vec![DroneClass::DjiMini2], ..SceneConfig::default() };
    for seed in 0..3 {
        let scene = Scene::new(cfg.clone(), seed);
        let d = &scene.drones[0];
        let step = 0.01;
        let n = (cfg.duration_s / step) as usize;
        let rpm: Vec<f64> = (0..n)
            .map(|i| (0..4).map(|r| d.rotor_rpm(r, i as f64 * step)).sum::<f64>() / 4.0)
            .collect();
        let acc = |t: f64| {
            let s = d.path.state(t);
            (s.ax * s.ax + s.ay * s.ay).sqrt()
        };
        let corr = |lag: f64| {
            let a: Vec<f64> = (0..n).map(|i| acc(i as f64 * step + lag)).collect();
            let (ma, mr) = (a.iter().sum::<f64>() / n as f64, rpm.iter().sum::<f64>() / n as f64);
            let cov: f64 = a.iter().zip(&rpm).map(|(x, y)| (x - ma) * (y - mr)).sum();
            let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
            let vr: f64 = rpm.iter().map(|y| (y - mr).powi(2)).sum();
            cov / (va * vr).sqrt()
        };
        let lags: Vec<f64> = (-50..=50).map(|i| i as f64 * 0.01).collect();
        let best = lags.iter().copied().max_by(|a, b| corr(*a).total_cmp(&corr(*b))).unwrap();
        assert!(corr(best) > 0.6, "seed {seed}: correlation {}", corr(best));
        assert!((best - d.rpm.lead_s).abs() <= 0.03, "seed {seed}: RPM leads by {best} s, model {}", d.rpm.lead_s);
        let (lo, hi) = rpm.iter().fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(lo >= 4000.0 && hi <= 12000.0 && hi - lo > 1000.0, "seed {seed}: RPM {lo}..{hi}");
    }
}
