//! Window selection and ADE/FDE on crafted cases with counts and errors worked out by hand.

use rotorcast::eval::bootstrap::{paired, Paired};
use rotorcast::eval::metrics::{displacement_errors, Quartiles};
use rotorcast::eval::windows::{count, count_in_segment};
use rotorcast::eval::{score_sequence, SequenceInput};
use rotorcast::fred::annotations::{parse, ParseOptions};
use rotorcast::track::{Method, Motion, TrackConfig, DT_S};
use std::path::Path;

/// Track 1: frames 0..=30 (31 frames), gap, 40..=49 (10 frames), 60..=76 (17 frames, with a
/// repeated line for frame 61); track 2: frames 100..=115 (16 frames, exactly history + 12 − 1).
fn crafted() -> String {
    let mut s = String::new();
    let mut line = |k: i64, id: u32, x: f64| {
        s.push_str(&format!("{:.6}: {}, 10, {}, 20, {id}\n", k as f64 * 0.033333, x, x + 4.0))
    };
    for k in (0..=30).chain(40..=49).chain(60..=76) {
        line(k, 1, k as f64);
    }
    line(61, 1, 61.0);
    for k in 100..=115 {
        line(k, 2, 2.0 * k as f64);
    }
    s
}

#[test]
fn windows_need_five_frames_of_history_and_the_whole_future_within_a_segment() {
    let ann = parse(&crafted(), Path::new("crafted.txt"), ParseOptions::default()).unwrap();
    assert_eq!(ann.replaced, 1);
    // H = 12: segment lengths 31, 10, 17, 16 → 31−16=15, 0, 17−16=1, 0.
    assert_eq!(count(&ann, 12), 16);
    // H = 24: 31−28=3, 0, 0, 0.
    assert_eq!(count(&ann, 24), 3);
    assert_eq!(
        (count_in_segment(16, 12), count_in_segment(17, 12), count_in_segment(4, 0)),
        (0, 1, 0)
    );

    let input = SequenceInput { id: "c".into(), annotations: ann, ..Default::default() };
    let r =
        score_sequence(&input, &[Method::Linear, Method::Kalman], &TrackConfig::default()).unwrap();
    for m in [Method::Linear, Method::Kalman] {
        let ks: Vec<i64> = r.scores(m, 0).unwrap().windows.iter().map(|w| w.k).collect();
        let want: Vec<i64> = (4..=18).chain([64]).collect();
        assert_eq!(ks, want, "{} at 0.4 s", m.name());
        let ks: Vec<i64> = r.scores(m, 1).unwrap().windows.iter().map(|w| w.k).collect();
        assert_eq!(ks, vec![4, 5, 6], "{} at 0.8 s", m.name());
    }
}

#[test]
fn ade_and_fde_of_a_hand_made_forecast() {
    // Standing forecast at the origin; truth at h = 1, 2, 3 is 5, 10 and 1 px away.
    let m = Motion::default();
    let mut steps = [0.0; 3];
    let (ade, fde) = displacement_errors(&m, &[[3.0, 4.0], [6.0, 8.0], [0.0, 1.0]], &mut steps);
    assert_eq!(steps, [5.0, 10.0, 1.0]);
    assert_eq!((ade, fde), (16.0 / 3.0, 1.0));
    // Moving forecast: 1 px per frame along x, truth stays at x = 0 → error h at step h.
    let m = Motion { p: [0.0, 0.0], v: [1.0 / DT_S, 0.0], a: [0.0; 2], decay: 0.0 };
    let (ade, fde) = displacement_errors(&m, &[[0.0, 0.0]; 12], &mut [0.0; 12]);
    assert!((ade - 6.5).abs() < 1e-9 && (fde - 12.0).abs() < 1e-9, "{ade} {fde}");
}

#[test]
fn linear_on_a_drone_that_stops_has_the_hand_computed_errors() {
    // x = k for k = 0..=4, then the drone stops at x = 4 for frames 5..=16 (17 frames: one
    // window at k = 4). Linear: v = (4 − 0)/(4Δt) = 1 px/frame, so the error at step h is h:
    // ADE = mean(1..12) = 6.5, FDE = 12.
    let text: String = (0..=16)
        .map(|k| {
            let x = (k.min(4)) as f64;
            format!("{:.6}: {}, 0, {}, 2\n", k as f64 * 0.033333, x - 1.0, x + 1.0)
        })
        .collect();
    let ann = parse(&text, Path::new("stop.txt"), ParseOptions::default()).unwrap();
    let r = score_sequence(
        &SequenceInput { id: "s".into(), annotations: ann, ..Default::default() },
        &[Method::Linear],
        &TrackConfig::default(),
    )
    .unwrap();
    let w = &r.scores(Method::Linear, 0).unwrap().windows;
    assert_eq!(w.len(), 1);
    assert!((w[0].ade - 6.5).abs() < 1e-9 && (w[0].fde - 12.0).abs() < 1e-9, "{:?}", w[0]);
    assert!(r.scores(Method::Linear, 1).unwrap().windows.is_empty());
}

#[test]
fn paired_bootstrap_point_estimates_and_determinism() {
    // Sequence A: method 10 vs kalman 4 over 2 windows; B: 3 vs 3 over 1 window.
    // Window-weighted difference (6 + 0)/3 = 2; mean of per-sequence differences (3 + 0)/2 = 1.5.
    let items = [
        Paired { sum: 10.0, sum_ref: 4.0, windows: 2 },
        Paired { sum: 3.0, sum_ref: 3.0, windows: 1 },
    ];
    let d = paired(&items, 500, 1).unwrap();
    assert_eq!((d.sequences, d.windows), (2, 3));
    assert_eq!((d.window_mean.estimate, d.sequence_mean.estimate), (2.0, 1.5));
    // Resamples can only be {A,A}, {A,B}, {B,B}: per-sequence means 3, 1.5, 0.
    let (lo, hi) = (d.sequence_mean.lo.unwrap(), d.sequence_mean.hi.unwrap());
    assert!(lo >= 0.0 && hi <= 3.0 && lo < hi);
    assert_eq!(paired(&items, 500, 1), Some(d), "same seed, same interval");
    // All sequences with the same difference: a degenerate interval at it.
    let same = [Paired { sum: 5.0, sum_ref: 4.0, windows: 1 }; 5];
    let d = paired(&same, 200, 9).unwrap();
    assert_eq!((d.window_mean.lo, d.window_mean.hi), (Some(1.0), Some(1.0)));
    assert_eq!(paired(&[], 10, 1), None);
}

#[test]
fn one_sequence_or_no_resamples_give_no_interval() {
    // One sequence resampled is always itself, and 0 resamples measure nothing: the estimate
    // stands, the bounds are absent (`n/a`, JSON null) rather than a zero-width interval.
    let one = [Paired { sum: 10.0, sum_ref: 4.0, windows: 2 }];
    let d = paired(&one, 500, 1).unwrap();
    assert_eq!(d.window_mean.estimate, 3.0);
    assert_eq!(
        (d.window_mean.lo, d.window_mean.hi, d.sequence_mean.lo, d.sequence_mean.hi),
        (None, None, None, None)
    );
    assert_eq!(d.window_mean.bounds(|v| format!("{v:+.2}")), "[n/a]");
    let two = [
        Paired { sum: 10.0, sum_ref: 4.0, windows: 2 },
        Paired { sum: 3.0, sum_ref: 3.0, windows: 1 },
    ];
    let d = paired(&two, 0, 1).unwrap();
    assert_eq!((d.window_mean.estimate, d.window_mean.lo, d.window_mean.hi), (2.0, None, None));
    // Windows without any sequence weight do not count as units.
    let d = paired(&[one[0], Paired { sum: 0.0, sum_ref: 0.0, windows: 0 }], 100, 1).unwrap();
    assert_eq!(d.window_mean.lo, None);
}

#[test]
fn quartiles_interpolate_between_order_statistics() {
    let q = Quartiles::of(&[4.0, 1.0, 3.0, 2.0, 5.0]).unwrap();
    assert_eq!((q.min, q.q1, q.median, q.q3, q.max), (1.0, 2.0, 3.0, 4.0, 5.0));
    let q = Quartiles::of(&[1.0, 2.0]).unwrap();
    assert_eq!((q.q1, q.median, q.q3), (1.25, 1.5, 1.75));
    assert!(Quartiles::of(&[]).is_none());
}

/// Other boxes (e.g. detections) scored against the annotations: windows follow the boxes'
/// tracks, errors the annotated drone each box overlaps at the forecast's frame.
#[test]
fn forecasts_from_other_boxes_are_scored_against_the_matched_annotated_track() {
    use rotorcast::eval::score::truth_future;
    let truth = parse(&crafted(), Path::new("crafted.txt"), ParseOptions::default()).unwrap();
    let methods = [Method::Linear, Method::Kalman, Method::ImmCt];
    let cfg = TrackConfig::default();
    let plain = score_sequence(
        &SequenceInput { id: "c".into(), annotations: truth.clone(), ..Default::default() },
        &methods,
        &cfg,
    )
    .unwrap();
    // The same boxes under other ids: the same windows and errors, under the boxes' ids.
    let relabelled = crafted().replace(", 1\n", ", 7\n").replace(", 2\n", ", 9\n");
    let boxes = parse(&relabelled, Path::new("boxes.txt"), ParseOptions::default()).unwrap();
    let r = score_sequence(
        &SequenceInput {
            id: "c".into(),
            annotations: boxes,
            truth: Some(truth.clone()),
            ..Default::default()
        },
        &methods,
        &cfg,
    )
    .unwrap();
    for m in methods {
        for hi in 0..2 {
            let (a, b) = (plain.scores(m, hi).unwrap(), r.scores(m, hi).unwrap());
            assert_eq!(a.windows.len(), b.windows.len(), "{m:?}");
            for (x, y) in a.windows.iter().zip(&b.windows) {
                assert_eq!((x.k, x.ade, x.fde), (y.k, y.ade, y.fde));
                assert_eq!(y.track, if x.track == 1 { 7 } else { 9 });
            }
        }
    }
    // Boxes 6 px to the right of track 1's (4 px wide, 10 high: IoU 0) match nothing: no window.
    let far = crafted()
        .lines()
        .map(|l| {
            let (t, rest) = l.split_once(": ").unwrap();
            let v: Vec<f64> = rest.split(", ").take(4).map(|x| x.parse().unwrap()).collect();
            format!("{t}: {}, {}, {}, {}, 3\n", v[0] + 6.0, v[1], v[2] + 6.0, v[3])
        })
        .collect::<String>();
    let far = parse(&far, Path::new("far.txt"), ParseOptions::default()).unwrap();
    let r = score_sequence(
        &SequenceInput {
            id: "c".into(),
            annotations: far.clone(),
            truth: Some(truth.clone()),
            ..Default::default()
        },
        &[Method::Linear],
        &cfg,
    )
    .unwrap();
    assert_eq!(r.scores(Method::Linear, 0).unwrap().windows.len(), 0);
    // 1 px to the right (IoU 3/5 = 0.6 ≥ 0.5): matched, and the future is the annotated one.
    let b = far.tracks[0].frames[10].bbox;
    let near = rotorcast::fred::annotations::BBox { x1: b.x1 - 5.0, x2: b.x2 - 5.0, ..b };
    assert!((near.iou(&truth.tracks[0].frames[10].bbox) - 0.6).abs() < 1e-12);
    let f = truth_future(&truth, 10, &near, 3).unwrap();
    assert_eq!(f, vec![[13.0, 15.0], [14.0, 15.0], [15.0, 15.0]]);
    // A future frame the annotated track misses (the gap after frame 30): no window.
    let at28 = truth.tracks[0].frames[28].bbox;
    assert!(
        truth_future(&truth, 28, &at28, 2).is_some()
            && truth_future(&truth, 28, &at28, 3).is_none()
    );
}
