//! Every method forecasts a constant-velocity track exactly; RPM modulation, the per-rotor term
//! and unavailability behave as documented; the RPM normalisation matches hand values.

use rotorcast::eval::{score_sequence, Outcome, SequenceInput};
use rotorcast::fred::annotations::{parse, ParseOptions};
use rotorcast::fred::annotations::{BBox, Frame, Track};
use rotorcast::track::methods::{forecast_track, rotor_alpha, RotorRpmSeries, RpmSeries};
use rotorcast::track::rpm_norm::{alpha_rpm, Missing, NormRpm, RangeMode, RpmNorm};
use rotorcast::track::{Method, RpmInputs, TrackConfig, Unavailable, DT_S};
use std::path::Path;

/// A track at constant velocity (vx, vy) px/s over the given frame indices.
fn cv_track(id: u32, ks: impl Iterator<Item = i64>, vx: f64, vy: f64) -> Track {
    let frames = ks
        .map(|k| {
            let (cx, cy) = (200.0 + vx * k as f64 * DT_S, 300.0 + vy * k as f64 * DT_S);
            Frame { k, bbox: BBox { x1: cx - 10.0, y1: cy - 5.0, x2: cx + 10.0, y2: cy + 5.0 } }
        })
        .collect();
    Track { id, class: None, frames }
}

fn with_rpm(ann: rotorcast::fred::annotations::Annotations) -> SequenceInput {
    // Strongly varying RPM so the RPM methods really modulate Q.
    let mut rpm = RpmSeries::new();
    let mut rotors = RotorRpmSeries::new();
    for t in &ann.tracks {
        for f in &t.frames {
            let v = 8000.0 + 4000.0 * ((f.k as f64) * 0.3).sin();
            rpm.insert((t.id, f.k), v);
            rotors.insert((t.id, f.k), vec![v, v * 1.2, v * 0.9, v]);
        }
    }
    SequenceInput {
        id: "cv".into(),
        annotations: ann,
        true_rpm: Some(rpm.clone()),
        rpm: Some(rpm),
        rotor_rpm: Some(rotors),
        truth: None,
    }
}

#[test]
fn a_constant_velocity_track_is_forecast_with_zero_error_by_every_method() {
    let mut ann = rotorcast::fred::annotations::Annotations::default();
    // Two segments (gap at 60..64) and a second drone moving diagonally.
    ann.tracks.push(cv_track(1, (0..60).chain(65..120), 240.0, -90.0));
    ann.tracks.push(cv_track(2, 10..80, -35.0, 410.0));
    let input = with_rpm(ann);
    // Forecast damping deliberately shortens every forecast; with λ = 0 each method is exact.
    let mut cfg = TrackConfig::default();
    cfg.damped.decay_per_s = 0.0;
    cfg.imm_ct.decay_per_s = 0.0;
    // The turn models keep the switching probability, so their ±ω×v arcs bend a straight forecast
    // slightly (0.8 px at 0.8 s); at ω = 0 they are CV models.
    cfg.imm_ct.turn_rate = 0.0;
    let r = score_sequence(&input, &Method::ALL, &cfg).unwrap();
    for (m, o) in &r.methods {
        let Outcome::Scored(hs) = o else { panic!("{} unavailable", m.name()) };
        // windows: (60−16)+(55−16)+(70−16) at H=12, (60−28)+(55−28)+(70−28) at H=24.
        assert_eq!(
            (hs[0].windows.len(), hs[1].windows.len()),
            (44 + 39 + 54, 32 + 27 + 42),
            "{}",
            m.name()
        );
        for h in hs {
            let worst = h.windows.iter().map(|w| w.ade.max(w.fde)).fold(0.0, f64::max);
            assert!(worst < 1e-6, "{}: worst error {worst} px", m.name());
        }
    }
}

#[test]
fn kalman_rpm_modulates_q_only_when_rpm_varies_and_is_unavailable_without_rpm() {
    // A manoeuvring track: kalman-rpm must differ from kalman with varying RPM, equal it with a
    // constant RPM (r = 0 → α_v = 1), and be unavailable (not zero) with no RPM at all.
    let text: String = (0..80)
        .map(|k| {
            let t = k as f64 * 0.033333;
            let x = 300.0 + 100.0 * (t * 2.0).sin() * 3.0;
            format!("{t}: {}, 100, {}, 120\n", x - 10.0, x + 10.0)
        })
        .collect();
    let ann = parse(&text, Path::new("m.txt"), ParseOptions::default()).unwrap();
    let cfg = TrackConfig::default();
    let track = &ann.tracks[0];
    let kalman = forecast_track(Method::Kalman, &cfg, track, &RpmInputs::default()).unwrap();
    let varying = with_rpm(ann.clone());
    let rpm = forecast_track(Method::KalmanRpm, &cfg, track, &varying.inputs()).unwrap();
    assert_ne!(kalman, rpm);
    let constant: RpmSeries = track.frames.iter().map(|f| ((0, f.k), 9000.0)).collect();
    let flat = forecast_track(
        Method::KalmanRpm,
        &cfg,
        track,
        &RpmInputs { rpm: Some(&constant), ..Default::default() },
    )
    .unwrap();
    assert_eq!(kalman, flat);
    assert_eq!(
        forecast_track(Method::KalmanRpm, &cfg, track, &RpmInputs::default()),
        Err(Unavailable::NoRpm)
    );
    assert_eq!(
        forecast_track(Method::OracleRpm, &cfg, track, &RpmInputs::default()),
        Err(Unavailable::NoTrueRpm)
    );
    let r = score_sequence(
        &SequenceInput { id: "m".into(), annotations: ann, ..Default::default() },
        &Method::PAPER,
        &cfg,
    )
    .unwrap();
    assert_eq!(r.outcome(Method::KalmanRpm), Some(&Outcome::Unavailable(Unavailable::NoRpm)));
    assert!(r.scores(Method::Kalman, 0).unwrap().windows.len() == 80 - 16);
}

#[test]
fn alpha_follows_the_paper_formula_and_the_rotor_spread_term() {
    assert_eq!(alpha_rpm(None), 1.0);
    assert_eq!(alpha_rpm(Some(NormRpm { r: 1.0, rdot: 0.5 })), 3.5);
    assert_eq!(alpha_rpm(Some(NormRpm { r: 0.25, rdot: -1.0 })), 1.5);
    // spread = (12000 − 8000)/10000 = 0.4; gain 2 → +0.8.
    let rotors = vec![8000.0, 10000.0, 12000.0, 10000.0];
    let a = rotor_alpha(Some(NormRpm { r: 0.5, rdot: 0.0 }), Some(&rotors), 2.0);
    assert!((a - 2.8).abs() < 1e-12, "{a}");
    assert_eq!(rotor_alpha(None, None, 2.0), 1.0);
}

fn frames(ks: &[i64]) -> Vec<Frame> {
    ks.iter().map(|&k| Frame { k, bbox: BBox { x1: 0.0, y1: 0.0, x2: 1.0, y2: 1.0 } }).collect()
}

#[test]
fn rpm_normalisation_matches_hand_values() {
    // Fixed range [1000, 3000], no smoothing, τ = 2Δt so ṙ = 2·Δr per frame.
    let cfg = RpmNorm {
        range: RangeMode::Fixed { lo: 1000.0, hi: 3000.0 },
        smoothing: 1.0,
        rdot_scale_s: 2.0 * DT_S,
        missing: Missing::Hold,
        hold_frames: 2,
        min_span_rpm: 0.0,
    };
    let rpm = |k: i64| match k {
        0 => Some(1000.0),
        1 => Some(1500.0),
        2 => Some(2000.0),
        3 | 4 => None,
        5 => None,
        6 => Some(4000.0),
        _ => None,
    };
    let out = cfg.normalise(&frames(&[0, 1, 2, 3, 4, 5, 6]), rpm);
    let r: Vec<Option<(f64, f64)>> = out.iter().map(|n| n.map(|n| (n.r, n.rdot))).collect();
    assert_eq!(
        r,
        vec![
            Some((0.0, 0.0)),
            Some((0.25, 0.5)),
            Some((0.5, 0.5)),
            Some((0.5, 0.0)), // held
            Some((0.5, 0.0)), // held (2 frames)
            None,             // hold expired → α_v = 1
            Some((1.0, 0.0)), // clamped to 1; previous estimate too old for a rate
        ]
    );
    let unit = RpmNorm { missing: Missing::Unit, ..cfg };
    assert_eq!(unit.normalise(&frames(&[3]), rpm), vec![None]);
    // EMA β = 0.5 with the track's own min/max (0 and 100 percentiles).
    let ema =
        RpmNorm { range: RangeMode::Track { lo_pct: 0.0, hi_pct: 100.0 }, smoothing: 0.5, ..cfg };
    let s = ema.normalise(&frames(&[0, 1, 2]), |k| Some([1000.0, 3000.0, 3000.0][k as usize]));
    // smoothed 1000, 2000, 2500 → range [1000, 2500] → r = 0, 2/3, 1.
    let got: Vec<f64> = s.iter().map(|n| n.unwrap().r).collect();
    assert!(
        (got[0] - 0.0).abs() < 1e-12
            && (got[1] - 2.0 / 3.0).abs() < 1e-12
            && (got[2] - 1.0).abs() < 1e-12,
        "{got:?}"
    );
}

#[test]
fn imm_follows_a_constant_acceleration_track_better_than_kalman() {
    // x = 300 + ½·a·t² with a = 400 px/s²: the CA model should take over and cut the error.
    let text: String = (0..120)
        .map(|k| {
            let t = k as f64 * DT_S;
            let x = 300.0 + 0.5 * 400.0 * t * t;
            format!("{t:.6}: {}, 100, {}, 120\n", x - 10.0, x + 10.0)
        })
        .collect();
    let ann = parse(&text, Path::new("ca.txt"), ParseOptions::default()).unwrap();
    let r = score_sequence(
        &SequenceInput { id: "ca".into(), annotations: ann, ..Default::default() },
        &[Method::Kalman, Method::Imm],
        &TrackConfig::default(),
    )
    .unwrap();
    let (k, _) = r.scores(Method::Kalman, 1).unwrap().mean().unwrap();
    let (i, _) = r.scores(Method::Imm, 1).unwrap().mean().unwrap();
    // Constant velocity under-predicts ½·a·(0.8 s)² = 128 px at the end of the horizon.
    assert!(k > 30.0, "kalman ADE 0.8 s {k}");
    assert!(i < 0.5 * k, "imm {i} vs kalman {k}");
}

#[test]
fn adaptive_raises_q_after_a_manoeuvre_and_equals_kalman_when_it_cannot_adapt() {
    // Straight flight, then an abrupt reversal at 270 px/s: NIS scales with ν² (4.4 for a 90 px/s
    // reversal with the default noise), so the first innovation has NIS ≈ 39,
    // EMA(NIS/4) jumps above 1 and the forecasts change.
    let text: String = (0..100)
        .map(|k| {
            let x = if k < 50 { 200.0 + 9.0 * k as f64 } else { 650.0 - 9.0 * (k - 50) as f64 };
            format!("{:.6}: {}, 100, {}, 120\n", k as f64 * 0.033333, x - 10.0, x + 10.0)
        })
        .collect();
    let ann = parse(&text, Path::new("turn.txt"), ParseOptions::default()).unwrap();
    let track = &ann.tracks[0];
    let mut cfg = TrackConfig::default();
    cfg.adaptive.ema = 0.5;
    // Both measure velocity alike (adaptive, a further filter, ships with a 4-frame baseline).
    cfg.measure.extended_velocity_baseline = cfg.measure.velocity_baseline;
    let kalman = forecast_track(Method::Kalman, &cfg, track, &RpmInputs::default()).unwrap();
    let adaptive = forecast_track(Method::Adaptive, &cfg, track, &RpmInputs::default()).unwrap();
    assert_eq!(
        kalman[0][..52],
        adaptive[0][..52],
        "NIS is small on the straight part: α_v stays at its floor 1"
    );
    assert_ne!(kalman, adaptive, "after the reversal α_v rises above 1");
    let mut frozen = cfg;
    frozen.adaptive.min = 1.0;
    frozen.adaptive.max = 1.0;
    assert_eq!(
        kalman,
        forecast_track(Method::Adaptive, &frozen, track, &RpmInputs::default()).unwrap()
    );
}
