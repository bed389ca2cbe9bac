//! Filter + forecast rollout for 200 000 frames (the size of FRED's test split), per method,
//! and the whole scoring of such a sequence set (windows, ADE/FDE at both horizons).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorcast::eval::{score_sequence, SequenceInput};
use rotorcast::fred::annotations::{Annotations, BBox, Frame, Track};
use rotorcast::track::methods::RpmSeries;
use rotorcast::track::{forecast_track, Method, RpmInputs, TrackConfig, DT_S, HORIZONS};
use std::hint::black_box;

const FRAMES: usize = 200_000;
const TRACK_LEN: usize = 2_000;

/// 100 tracks of 2 000 frames each: smooth curving flight plus annotation jitter, a gap every
/// 400 frames, and RPM following the speed.
fn dataset() -> (Annotations, RpmSeries) {
    let mut s: u64 = 1;
    let mut rnd = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut ann = Annotations::default();
    let mut rpm = RpmSeries::new();
    for id in 0..(FRAMES / TRACK_LEN) as u32 {
        let mut frames = Vec::with_capacity(TRACK_LEN);
        for i in 0..TRACK_LEN as i64 {
            let k = i + i / 400; // one missing frame every 400
            let t = k as f64 * DT_S;
            let (cx, cy) = (
                640.0 + 300.0 * (0.4 * t + id as f64).sin() + rnd(),
                360.0 + 150.0 * (0.7 * t).cos() + rnd(),
            );
            frames.push(Frame {
                k,
                bbox: BBox { x1: cx - 20.0, y1: cy - 12.0, x2: cx + 20.0, y2: cy + 12.0 },
            });
            rpm.insert((id, k), 9000.0 + 3000.0 * (0.4 * t).cos() + 50.0 * rnd());
        }
        ann.tracks.push(Track { id, class: None, frames });
    }
    (ann, rpm)
}

fn bench(c: &mut Criterion) {
    let (ann, rpm) = dataset();
    let cfg = TrackConfig::default();
    let inputs = RpmInputs { rpm: Some(&rpm), rotor_rpm: None, true_rpm: Some(&rpm) };
    let mut g = c.benchmark_group("track_200k_frames");
    g.sample_size(10);
    g.throughput(Throughput::Elements(FRAMES as u64));
    for m in [Method::Linear, Method::Kalman, Method::KalmanRpm, Method::Adaptive, Method::Imm] {
        g.bench_function(format!("{}_filter_and_rollout", m.name()), |b| {
            b.iter(|| {
                // Filter every frame, then roll each forecast out to 24 steps (both horizons).
                let mut acc = 0.0;
                for t in &ann.tracks {
                    for seg in forecast_track(m, &cfg, t, &inputs).unwrap_or_default() {
                        for mo in seg.into_iter().flatten() {
                            for h in 1..=HORIZONS[1] {
                                acc += mo.at(h as f64 * DT_S)[0];
                            }
                        }
                    }
                }
                black_box(acc)
            })
        });
    }
    let seq = SequenceInput {
        id: "bench".into(),
        annotations: ann.clone(),
        rpm: Some(rpm.clone()),
        ..Default::default()
    };
    g.bench_function("score_paper_methods", |b| {
        b.iter(|| black_box(score_sequence(&seq, &Method::PAPER, &cfg).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
