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
            assert!(
                (rate / want - 1.0).abs() < 0.01,
                "{class:?} ({x},{y}): {rate:.1}/s, want {want:.1}/s"
            );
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
        assert!(
            (median / period_us - 1.0).abs() < 0.01,
            "({x},{y}): median {median} µs, period {period_us:.1}"
        );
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
        assert!(
            (got as f64 - want).abs() < 4.0 * want.sqrt(),
            "{what}: {got} events, want {want:.0}"
        );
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
        let cfg = SceneConfig {
            duration_s: 0.25,
            drones: 1 + seed as usize % 2,
            ..SceneConfig::default()
        };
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
        assert!(
            a.x2 <= b.x1 || b.x2 <= a.x1 || a.y2 <= b.y1 || b.y2 <= a.y1,
            "frame {k}: {a:?} meets {b:?}"
        );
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
                    x >= b.x1 - 1.0
                        && x + 1.0 <= b.x2 + 1.0
                        && y >= b.y1 - 1.0
                        && y + 1.0 <= b.y2 + 1.0,
                    "frame {k} drone {i}: event ({x},{y}) outside box {b:?}"
                );
                x1 = x1.min(x);
                x2 = x2.max(x + 1.0);
                n += 1;
            }
            if n > 200 {
                // The box is also tight: the events span most of it.
                assert!(
                    x2 - x1 > 0.7 * (b.x2 - b.x1),
                    "frame {k} drone {i}: events span {x1}..{x2} of {b:?}"
                );
                frames_checked += 1;
            }
        }
    }
    assert!(frames_checked > 100, "{frames_checked}");
    // Both sources of drone events occur.
    assert!(
        origin.iter().any(|o| matches!(o, Origin::Body(_)))
            && origin.iter().any(|o| matches!(o, Origin::Rotor(_)))
    );
}

#[test]
fn rpm_rises_before_the_acceleration_it_produces() {
    let cfg = SceneConfig {
        duration_s: 40.0,
        drones: 1,
        classes: vec![DroneClass::DjiMini2],
        ..SceneConfig::default()
    };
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
        assert!(
            (best - d.rpm.lead_s).abs() <= 0.03,
            "seed {seed}: RPM leads by {best} s, model {}",
            d.rpm.lead_s
        );
        let (lo, hi) = rpm.iter().fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(lo >= 4000.0 && hi <= 12000.0 && hi - lo > 1000.0, "seed {seed}: RPM {lo}..{hi}");
    }
}

/// A scene of lamps only (no drone, no noise; the usual jitter, drops and refractory period).
fn lamps_only(duration_s: f64) -> Scene {
    let cfg = SceneConfig {
        geometry: Geometry { width: 200, height: 150 },
        duration_s,
        drones: 0,
        lamps: 2,
        sensor: SensorConfig { noise_rate: 0.0, hot_pixels: 0, ..SensorConfig::default() },
        ..SceneConfig::default()
    };
    let mut scene = Scene::new(cfg, 17);
    // Both mains frequencies, a large and a small disc.
    for (l, (cx, cy, r, mains)) in
        scene.lamps.iter_mut().zip([(60.0, 70.0, 22.0, 50.0), (155.0, 60.0, 9.0, 60.0)])
    {
        (l.cx, l.cy, l.radius, l.mains_hz) = (cx, cy, r, mains);
    }
    scene
}

/// Circular mean of `angles` (rad).
fn circular_mean(angles: impl Iterator<Item = f64>) -> f64 {
    let (s, c) = angles.fold((0.0, 0.0), |(s, c), a| (s + a.sin(), c + a.cos()));
    s.atan2(c)
}

#[test]
fn lamps_flicker_at_twice_the_mains_with_every_pixel_in_phase() {
    let scene = lamps_only(0.3);
    let (ev, origin) = scene.labelled_events(0, scene.duration_us());
    let g = scene.config.geometry;
    for (li, lamp) in scene.lamps.iter().enumerate() {
        let period_us = 1e6 / lamp.flicker_hz();
        let mine: Vec<usize> = (0..ev.len()).filter(|&j| origin[j] == Origin::Lamp(li)).collect();
        assert!(mine.len() > 5000, "lamp {li}: {} events", mine.len());
        let b = lamp.bbox(g).unwrap();
        for &j in &mine {
            let (x, y) = (ev.x[j] as f64, ev.y[j] as f64);
            assert!(
                x >= b.x1 && x < b.x2 && y >= b.y1 && y < b.y2,
                "lamp {li}: event at ({x},{y}) outside {b:?}"
            );
            assert!(lamp.coverage(ev.x[j] as u32, ev.y[j] as u32) > 0.0);
        }
        // The lamp's event count per 0.25 ms repeats with the flicker period: the best lag of
        // its autocorrelation over 2–30 ms.
        let bins = (scene.duration_us() / 250) as usize;
        let mut count = vec![0.0f64; bins];
        for &j in &mine {
            count[(ev.t[j] / 250) as usize] += 1.0;
        }
        let mean = count.iter().sum::<f64>() / bins as f64;
        let ac = |lag: usize| {
            (0..bins - lag).map(|i| (count[i] - mean) * (count[i + lag] - mean)).sum::<f64>()
        };
        let best = (8..120).max_by(|&a, &b| ac(a).total_cmp(&ac(b))).unwrap() as f64 * 250.0;
        assert!(
            (best / period_us - 1.0).abs() < 0.05,
            "lamp {li}: count period {best} µs, want {period_us:.0}"
        );
        // Per pixel, the intervals between the first ONs of successive rises (ON events that
        // follow an OFF) peak at the flicker period too, in 100 µs bins: a lamp looks like a
        // 100 or 120 Hz blade passage.
        let mut hist = vec![0u32; 300];
        // Per pixel: the last rise's first ON, and whether the last event was an OFF.
        let mut state: std::collections::HashMap<(u16, u16), (Option<i64>, bool)> =
            Default::default();
        for &j in &mine {
            let s = state.entry((ev.x[j], ev.y[j])).or_insert((None, false));
            if ev.p[j] == 0 {
                s.1 = true;
            } else if s.1 {
                if let Some(t) = s.0 {
                    let bin = ((ev.t[j] - t) / 100) as usize;
                    if bin < hist.len() {
                        hist[bin] += 1;
                    }
                }
                *s = (Some(ev.t[j]), false);
            }
        }
        let peak = (0..hist.len()).max_by_key(|&i| (hist[i], std::cmp::Reverse(i))).unwrap();
        let t_peak = (peak as f64 + 0.5) * 100.0;
        assert!(
            (t_peak / period_us - 1.0).abs() < 0.05,
            "lamp {li}: interval peak {t_peak} µs, want {period_us:.0}"
        );
        // ON while the brightness rises (θ mod π in [0, π/2)), OFF while it falls.
        let rising = |j: usize| {
            lamp.theta(ev.t[j] as f64 * 1e-6).rem_euclid(std::f64::consts::PI)
                < std::f64::consts::FRAC_PI_2
        };
        let (on, on_rising) = mine
            .iter()
            .filter(|&&j| ev.p[j] == 1)
            .fold((0, 0), |(n, r), &j| (n + 1, r + rising(j) as usize));
        let (off, off_rising) = mine
            .iter()
            .filter(|&&j| ev.p[j] == 0)
            .fold((0, 0), |(n, r), &j| (n + 1, r + rising(j) as usize));
        assert!(
            on_rising as f64 > 0.97 * on as f64 && (off_rising as f64) < 0.03 * off as f64,
            "lamp {li}: {on_rising}/{on} ON, {off_rising}/{off} OFF rising"
        );
        // In phase over the whole disc: the mean event time within the period (circular
        // mean) at the centre, at the last fully covered ring and at the anti-aliased rim.
        let dist =
            |j: usize| (ev.x[j] as f64 + 0.5 - lamp.cx).hypot(ev.y[j] as f64 + 0.5 - lamp.cy);
        let r = lamp.radius;
        let groups: [(&str, f64, f64); 3] =
            [("centre", 0.0, r / 3.0), ("edge", r - 2.5, r - 0.5), ("rim", r - 0.5, r + 0.5)];
        let mut means = Vec::new();
        for (name, lo, hi) in groups {
            let sel: Vec<usize> =
                mine.iter().copied().filter(|&j| (lo..hi).contains(&dist(j))).collect();
            assert!(sel.len() > 200, "lamp {li} {name}: {} events", sel.len());
            let m = circular_mean(sel.iter().map(|&j| 2.0 * lamp.theta(ev.t[j] as f64 * 1e-6)));
            means.push((name, m / std::f64::consts::TAU * period_us));
        }
        for &(name, m) in &means {
            // Just after the dimmest instant (θ ≡ 0 mod π): ON and OFF fire at mirrored levels
            // around it, except that a rise ends with an ON at the pixel's highest level and a
            // fall with an OFF at its lowest, which tips the mean to the rising side.
            assert!(
                m > 0.0 && m < period_us / 4.0,
                "lamp {li} {name}: mean {m:.0} µs from the trough"
            );
            assert!(
                (m - means[0].1).abs() < 500.0,
                "lamp {li}: {name} {m:.0} µs vs centre {:.0} µs",
                means[0].1
            );
        }
    }
}

#[test]
fn movers_fire_along_their_path_inside_their_truth_boxes_with_no_periodic_signal() {
    use rotorcast::synth::MoverMotion;
    let cfg = SceneConfig {
        geometry: Geometry { width: 320, height: 240 },
        duration_s: 1.0,
        drones: 0,
        movers: 2,
        sensor: SensorConfig { noise_rate: 0.0, hot_pixels: 0, ..SensorConfig::default() },
        ..SceneConfig::default()
    };
    let mut scene = Scene::new(cfg, 23);
    // A bird gliding right and a little down, and a branch swinging in from the left edge.
    scene.movers[0].motion = MoverMotion::Glide {
        mid: (160.0, 120.0),
        velocity: (150.0, 40.0),
        t_mid: 0.5,
        half_length: 8.0,
    };
    scene.movers[1].motion = MoverMotion::Swing {
        pivot: (-3.0, 200.0),
        length: 150.0,
        angle: -0.3,
        swing: 0.15,
        hz: 0.8,
        phase: 0.0,
    };
    for m in &mut scene.movers {
        m.radius = 3.0;
    }
    let g = scene.config.geometry;
    let (ev, origin) = scene.labelled_events(0, scene.duration_us());
    for (mi, m) in scene.movers.iter().enumerate() {
        let mine: Vec<usize> = (0..ev.len()).filter(|&j| origin[j] == Origin::Mover(mi)).collect();
        assert!(mine.len() > 1000, "mover {mi}: {} events", mine.len());
        // Events within 1 ms of a frame lie in that frame's box.
        let (mut near, mut inside) = (0, 0);
        for &j in &mine {
            let k = (ev.t[j] + FRAME_PERIOD_US / 2) / FRAME_PERIOD_US;
            if (ev.t[j] - k * FRAME_PERIOD_US).abs() > 1000 {
                continue;
            }
            near += 1;
            let b = m.bbox((k * FRAME_PERIOD_US) as f64 * 1e-6, g).expect("in view");
            let (x, y) = (ev.x[j] as f64, ev.y[j] as f64);
            inside += (x >= b.x1 && x < b.x2 && y >= b.y1 && y < b.y2) as usize;
        }
        assert!(
            near > 100 && inside as f64 >= 0.98 * near as f64,
            "mover {mi}: {inside} of {near} events in their box"
        );
        // Events follow the motion: the event centroid moves with the mover's.
        let centroid = |t0: i64, t1: i64| {
            let sel: Vec<usize> =
                mine.iter().copied().filter(|&j| ev.t[j] >= t0 && ev.t[j] < t1).collect();
            let n = sel.len() as f64;
            (
                sel.iter().map(|&j| ev.x[j] as f64).sum::<f64>() / n,
                sel.iter().map(|&j| ev.y[j] as f64).sum::<f64>() / n,
            )
        };
        let (a, b) = (centroid(100_000, 150_000), centroid(850_000, 900_000));
        let (sa, sb) = (m.segment(0.125), m.segment(0.875));
        let want = ((sb[0] + sb[2] - sa[0] - sa[2]) / 2.0, (sb[1] + sb[3] - sa[1] - sa[3]) / 2.0);
        if mi == 0 {
            assert!(
                ((b.0 - a.0) - want.0).abs() < 5.0 && ((b.1 - a.1) - want.1).abs() < 5.0,
                "bird moved {a:?} → {b:?}, want {want:?}"
            );
        }
        // No pixel fires like a rotor: a few events per edge passage, never hundreds.
        let mut per_pixel: std::collections::HashMap<(u16, u16), u32> = Default::default();
        for &j in &mine {
            *per_pixel.entry((ev.x[j], ev.y[j])).or_default() += 1;
        }
        let most = per_pixel.values().copied().max().unwrap();
        assert!(most <= 16, "mover {mi}: a pixel fired {most} times in 1 s");
        assert!(per_pixel.len() > 500, "mover {mi}: {} pixels fired", per_pixel.len());
    }
}

#[test]
fn hot_pixels_fire_at_the_configured_dense_rate() {
    let mut cfg = only_sensor(0.0, 10, 0.0);
    cfg.duration_s = 0.2;
    cfg.sensor.hot_rate = (20_000.0, 20_000.0);
    let scene = Scene::new(cfg, 2);
    assert!(scene.hot_pixels.iter().all(|h| h.2 == 20_000.0));
    let n = scene.events(0, scene.duration_us()).len() as f64;
    // 10 × 20 000 /s × 0.2 s, less what the 5 µs refractory period takes at 20 kHz: a dead
    // time τ keeps 1/(1 + λτ) of a Poisson stream.
    let want = 40_000.0 / (1.0 + 20_000.0 * 5e-6);
    assert!((n / want - 1.0).abs() < 0.03, "{n} hot-pixel events, want ≈ {want:.0}");
}
