//! Forecasting model details: relative NIS adaptation, causal RPM normalisation by
//! default, one quantile rule, forecast damping, longer-baseline velocity, the coordinated-turn
//! and RPM-informed IMMs.

use rotorcast::fred::annotations::{parse, ParseOptions, Track};
use rotorcast::track::methods::{forecast_track, measurement, RpmSeries};
use rotorcast::track::rpm_norm::{percentile, RangeMode, RpmNorm};
use rotorcast::track::{Method, Motion, RpmInputs, TrackConfig, DT_S};
use std::path::Path;

fn track_of(points: impl Iterator<Item = (f64, f64)>) -> Track {
    let text: String = points
        .enumerate()
        .map(|(k, (x, y))| {
            format!(
                "{:.6}: {}, {}, {}, {}\n",
                k as f64 * DT_S,
                x - 10.0,
                y - 8.0,
                x + 10.0,
                y + 8.0
            )
        })
        .collect();
    parse(&text, Path::new("t.txt"), ParseOptions::default()).unwrap().tracks.remove(0)
}

/// Straight at 270 px/s, then an abrupt reversal (a manoeuvre), then straight again.
fn reversal() -> Track {
    track_of((0..120).map(|k| {
        (if k < 60 { 200.0 + 9.0 * k as f64 } else { 740.0 - 9.0 * (k - 60) as f64 }, 300.0)
    }))
}

/// Mean ADE at 0.8 s of `m` over the track's windows.
fn ade(m: Method, cfg: &TrackConfig, t: &Track, inputs: &RpmInputs) -> f64 {
    let f = forecast_track(m, cfg, t, inputs).unwrap().remove(0);
    let c: Vec<[f64; 2]> = t
        .frames
        .iter()
        .map(|f| {
            let (x, y) = f.bbox.center();
            [x, y]
        })
        .collect();
    let mut sum = 0.0;
    let mut n = 0;
    for i in 4..c.len() - 24 {
        let mo = f[i].unwrap();
        sum += (1..=24)
            .map(|h| {
                let p = mo.at(h as f64 * DT_S);
                ((p[0] - c[i + h][0]).powi(2) + (p[1] - c[i + h][1]).powi(2)).sqrt()
            })
            .sum::<f64>()
            / 24.0;
        n += 1;
    }
    sum / n as f64
}

#[test]
fn adaptive_differs_from_kalman_with_the_shipped_config_on_a_manoeuvring_track() {
    // Fails with the absolute rule EMA(NIS/4): the shipped R makes NIS ≪ 4, α_v stays 1 and
    // every forecast equals kalman's.
    let mut cfg = TrackConfig::default();
    // Both measure velocity over the further filters' 4 frames (kalman's default is the paper's 1).
    cfg.measure.velocity_baseline = cfg.measure.extended_velocity_baseline;
    let t = reversal();
    let k = forecast_track(Method::Kalman, &cfg, &t, &RpmInputs::default()).unwrap();
    let a = forecast_track(Method::Adaptive, &cfg, &t, &RpmInputs::default()).unwrap();
    let changed = k[0].iter().zip(&a[0]).filter(|(x, y)| x != y).count();
    // (the old rule changed none; the relative one changes those after the reversal, 34 of 120)
    assert!(changed >= 20, "only {changed} of {} forecasts differ", k[0].len());
    // Allowed to raise Q, the reversal's large innovations let adaptive follow faster than kalman
    // (with a velocity measurement that counts: r_v = 32 000 (px/s)², not the shipped ≈ ∞).
    let mut up = cfg;
    up.noise.q_p = 1e-4;
    up.noise.r_v = 32000.0;
    up.adaptive.max = 8.0;
    up.adaptive.ema = 0.3;
    assert!(
        ade(Method::Adaptive, &up, &t, &RpmInputs::default())
            < ade(Method::Kalman, &up, &t, &RpmInputs::default())
    );
    // Frozen at α_v = 1 it is kalman exactly.
    let mut frozen = cfg;
    frozen.adaptive.min = 1.0;
    frozen.adaptive.max = 1.0;
    assert_eq!(k, forecast_track(Method::Adaptive, &frozen, &t, &RpmInputs::default()).unwrap());
}

#[test]
fn default_rpm_normalisation_is_causal_so_future_rpm_cannot_change_a_forecast() {
    // Fails with the old default RangeMode::Track (whole-track percentiles).
    assert_eq!(TrackConfig::default().rpm_norm.range, RangeMode::Causal);
    // Whole-pixel jitter so that the velocity noise (and with it RPM's α_v) matters throughout.
    let t = track_of((0..120).map(|k| {
        (200.0 + 4.0 * k as f64 + ((k * 37) % 7) as f64 - 3.0, 300.0 + ((k * 13) % 5) as f64)
    }));
    let mut rpm = RpmSeries::new();
    for f in &t.frames {
        rpm.insert((t.id, f.k), 8000.0 + 3000.0 * (0.3 * f.k as f64).sin());
    }
    let mut future = rpm.clone();
    for f in t.frames.iter().filter(|f| f.k > 80) {
        future.insert((t.id, f.k), 20000.0);
    }
    for m in [Method::KalmanRpm, Method::ImmRpm] {
        let cfg = TrackConfig::default();
        let a = forecast_track(m, &cfg, &t, &RpmInputs { rpm: Some(&rpm), ..Default::default() })
            .unwrap();
        let b =
            forecast_track(m, &cfg, &t, &RpmInputs { rpm: Some(&future), ..Default::default() })
                .unwrap();
        assert!(a[0][..=80] == b[0][..=80], "{}: a forecast at k ≤ 80 saw RPM after 80", m.name());
        assert!(a[0][81..] != b[0][81..], "{}: RPM must still matter", m.name());
        // The offline option looks ahead (that is why it is not the default).
        let mut off = cfg;
        off.rpm_norm =
            RpmNorm { range: RangeMode::Track { lo_pct: 10.0, hi_pct: 90.0 }, ..cfg.rpm_norm };
        let a = forecast_track(m, &off, &t, &RpmInputs { rpm: Some(&rpm), ..Default::default() })
            .unwrap();
        let b =
            forecast_track(m, &off, &t, &RpmInputs { rpm: Some(&future), ..Default::default() })
                .unwrap();
        assert!(a[0][..=80] != b[0][..=80], "{}: track range looks ahead", m.name());
    }
}

#[test]
fn one_quantile_rule_for_rpm_accuracy_and_rpm_normalisation() {
    // Nearest rank (the old accuracy rule) gives 2 and 4 here; interpolation 2.5 and 3.7.
    let v = [1.0, 2.0, 3.0, 4.0];
    assert_eq!(rotorcast::bench::accuracy::quantile(&v, 0.5), 2.5);
    assert!((rotorcast::bench::accuracy::quantile(&v, 0.9) - 3.7).abs() < 1e-12);
    for q in [0.0, 0.1, 0.25, 0.5, 0.77, 1.0] {
        assert_eq!(rotorcast::bench::accuracy::quantile(&v, q), percentile(&v, 100.0 * q).unwrap());
    }
    assert!(rotorcast::bench::accuracy::quantile(&[], 0.5).is_nan());
}

#[test]
fn damped_motion_matches_its_closed_form_and_tends_to_the_polynomial() {
    let m = Motion { p: [1.0, 2.0], v: [30.0, -60.0], a: [4.0, 8.0], decay: 0.0 };
    let t = 0.8;
    assert_eq!(m.at(t), [1.0 + 30.0 * t + 2.0 * t * t, 2.0 - 60.0 * t + 4.0 * t * t]);
    let l = 1.5;
    let d = m.damped(l).at(t);
    let g = (1.0 - (-l * t).exp()) / l;
    assert!((d[0] - (1.0 + 30.0 * g + 4.0 * (t - g) / l)).abs() < 1e-12);
    // Continuity at λ → 0 (the series branch and the closed form agree).
    let a = m.damped(1e-7).at(t);
    let b = m.damped(2e-4).at(t);
    assert!((a[0] - m.at(t)[0]).abs() < 1e-5 && (b[0] - m.at(t)[0]).abs() < 0.02, "{a:?} {b:?}");
    // Damping shortens the forecast: velocity · g(t) < velocity · t.
    assert!(d[0] < m.at(t)[0]);
}

#[test]
fn velocity_measurement_uses_the_configured_baseline() {
    let c: Vec<[f64; 2]> = (0..10).map(|k| [k as f64 * k as f64, 0.0]).collect();
    // One-frame difference (docs/method.md §3) and the 4-frame one; clamped near the segment start.
    assert!((measurement(&c, 5, 1)[2] - (25.0 - 16.0) / DT_S).abs() < 1e-9);
    assert!((measurement(&c, 5, 4)[2] - (25.0 - 1.0) / (4.0 * DT_S)).abs() < 1e-9);
    assert!((measurement(&c, 2, 4)[2] - 4.0 / (2.0 * DT_S)).abs() < 1e-9);
}

#[test]
fn coordinated_turn_imm_follows_a_circle_better_than_the_cv_models() {
    // Circle of radius 150 px at 1.5 rad/s (225 px/s).
    let t = track_of((0..150).map(|k| {
        let a = 1.5 * k as f64 * DT_S;
        (600.0 + 150.0 * a.cos(), 400.0 + 150.0 * a.sin())
    }));
    let mut cfg = TrackConfig::default();
    cfg.imm_ct.turn_rate = 1.5;
    cfg.imm_ct.decay_per_s = 0.0;
    let ct = ade(Method::ImmCt, &cfg, &t, &RpmInputs::default());
    let k = ade(Method::Kalman, &cfg, &t, &RpmInputs::default());
    assert!(ct < 0.5 * k, "imm-ct {ct} vs kalman {k}");
}

#[test]
fn imm_rpm_is_imm_ct_without_gain_and_shifts_modes_with_rpm() {
    let t = reversal();
    let mut rpm = RpmSeries::new();
    for f in &t.frames {
        rpm.insert((t.id, f.k), if (55..70).contains(&f.k) { 12000.0 } else { 6000.0 });
    }
    let inputs = RpmInputs { rpm: Some(&rpm), ..Default::default() };
    let mut cfg = TrackConfig::default();
    let ct = forecast_track(Method::ImmCt, &cfg, &t, &inputs).unwrap();
    assert_ne!(
        ct,
        forecast_track(Method::ImmRpm, &cfg, &t, &inputs).unwrap(),
        "default gains tilt the modes"
    );
    cfg.imm_rpm.r_gain = 0.0;
    cfg.imm_rpm.rdot_gain = 0.0;
    assert_eq!(ct, forecast_track(Method::ImmRpm, &cfg, &t, &inputs).unwrap());
    assert!(
        forecast_track(Method::ImmRpm, &cfg, &t, &RpmInputs::default()).is_err(),
        "no RPM: unavailable"
    );
    assert_eq!(Method::ImmRpm.rpm_free_counterpart(), Some(Method::ImmCt));
}
