//! The constant-velocity Kalman filter against steps computed by hand.
//!
//! With dt = 1, q_p = q_v = r_p = r_v = 1, start z = (0, 0, 10, 0) so x = z, P = R = I.
//! Predict: x = (10, 0, 10, 0); per axis P = F P Fᵀ + Q = [[2,1],[1,1]] + I = [[3,1],[1,2]].
//! Update with z = (12, 0, 11, 0): ν_x = (2, 1), S = P + R = [[4,1],[1,3]] (det 11),
//! K = P S⁻¹ = [[8,1],[1,7]]/11, x_x = (10 + 17/11, 10 + 9/11), P⁺ = (I−K)P(I−K)ᵀ + KRKᵀ
//! = [[8,1],[1,7]]/11, NIS = νᵀS⁻¹ν = 12/11, log L = −½(12/11 + ln 121 + 4 ln 2π).

use nalgebra::{Matrix4, Vector4};
use rotorcast::track::kalman::{cv_transition, CvKalman, LinearKalman, Noise};

const UNIT: Noise = Noise { q_p: 1.0, q_v: 1.0, r_p: 1.0, r_v: 1.0 };

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn one_predict_update_step_matches_the_hand_computation() {
    let mut kf = CvKalman::start(Vector4::new(0.0, 0.0, 10.0, 0.0), UNIT, 1.0);
    assert_eq!(kf.filter.p, Matrix4::identity(), "P starts at R");
    let inn = kf.step(&Vector4::new(12.0, 0.0, 11.0, 0.0), 1.0).unwrap();
    assert_eq!(inn.nu, Vector4::new(2.0, 0.0, 1.0, 0.0));
    assert!(close(inn.s[(0, 0)], 4.0) && close(inn.s[(0, 2)], 1.0) && close(inn.s[(2, 2)], 3.0));
    let x = kf.state();
    assert!(close(x[0], 10.0 + 17.0 / 11.0), "{x}");
    assert!(close(x[2], 10.0 + 9.0 / 11.0), "{x}");
    assert!(close(x[1], 0.0) && close(x[3], 0.0));
    let p = kf.filter.p;
    for (i, j, v) in [
        (0, 0, 8.0),
        (0, 2, 1.0),
        (2, 0, 1.0),
        (2, 2, 7.0),
        (1, 1, 8.0),
        (1, 3, 1.0),
        (3, 3, 7.0),
        (0, 1, 0.0),
        (0, 3, 0.0),
    ] {
        assert!(close(p[(i, j)], v / 11.0), "P[{i},{j}] = {} want {v}/11", p[(i, j)]);
    }
    assert!(close(inn.nis, 12.0 / 11.0), "NIS {}", inn.nis);
    let want_ll = -0.5 * (12.0 / 11.0 + 121f64.ln() + 4.0 * (2.0 * std::f64::consts::PI).ln());
    assert!(close(inn.log_likelihood, want_ll), "{} vs {want_ll}", inn.log_likelihood);
}

#[test]
fn alpha_scales_only_the_velocity_block_of_q() {
    let q = UNIT.q(3.0);
    assert_eq!(q, Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 3.0, 3.0)));
    // Predict with α = 3 from P = I: per axis [[2,1],[1,1]] + diag(1, 3) = [[3,1],[1,4]].
    let mut f = LinearKalman::new(Vector4::zeros(), Matrix4::identity());
    f.predict(&cv_transition(1.0), &q);
    assert_eq!((f.p[(0, 0)], f.p[(0, 2)], f.p[(2, 2)]), (3.0, 1.0, 4.0));
}

#[test]
fn covariance_stays_exactly_symmetric_and_positive_over_many_noisy_steps() {
    let noise = Noise { q_p: 0.3, q_v: 250.0, r_p: 2.0, r_v: 900.0 };
    let mut kf = CvKalman::start(Vector4::new(100.0, 50.0, 30.0, -20.0), noise, 0.033333);
    let mut s: u64 = 7;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    for i in 0..5000 {
        let z = Vector4::new(
            100.0 + i as f64 + 5.0 * rnd(),
            50.0 + 3.0 * rnd(),
            30.0 + 80.0 * rnd(),
            -20.0 + 80.0 * rnd(),
        );
        kf.step(&z, 1.0 + (i % 7) as f64).unwrap();
        let p = kf.filter.p;
        assert_eq!(p, p.transpose(), "step {i}");
        assert!(p.cholesky().is_some(), "step {i}: P not positive definite");
    }
}

#[test]
fn rollout_applies_the_transition_without_updates() {
    let kf = CvKalman::start(Vector4::new(1.0, 2.0, 30.0, -60.0), UNIT, 0.033333);
    let x = kf.rollout(24);
    let t = 24.0 * 0.033333;
    assert!((x[0] - (1.0 + 30.0 * t)).abs() < 1e-9 && (x[1] - (2.0 - 60.0 * t)).abs() < 1e-9);
    assert_eq!((x[2], x[3]), (30.0, -60.0));
    // The scorer's polynomial forecast is the same rollout.
    let m = rotorcast::track::Motion { p: [1.0, 2.0], v: [30.0, -60.0], a: [0.0; 2], decay: 0.0 };
    let p = m.at(t);
    assert!((p[0] - x[0]).abs() < 1e-9 && (p[1] - x[1]).abs() < 1e-9);
}

/// The paper's Kalman filter (docs/method.md §3), written here apart from the library, per axis:
/// state (p, v), one-frame velocity measurement `z = (c_k, (c_k − c_{k−1})/Δt)`, start at a
/// segment's second frame with x = z, P = R, constant-velocity prediction with
/// `Q = diag(q_p, q_v)`, Joseph-form update. Returns the window-mean ADE and FDE at `horizon`
/// over windows `k` with frames `k−4 … k+horizon` in the segment.
fn papers_kalman_scores(centres: &[Vec<[f64; 2]>], n: &Noise, horizon: usize) -> (f64, f64, usize) {
    let dt = rotorcast::track::DT_S;
    let (mut ade, mut fde, mut windows) = (0.0, 0.0, 0usize);
    for c in centres {
        if c.len() < 2 {
            continue;
        }
        // Per axis: x = [p, v], P = [[a, b], [b, d]].
        let z = |i: usize, ax: usize| [c[i][ax], (c[i][ax] - c[i - 1][ax]) / dt];
        let mut x = [z(1, 0), z(1, 1)];
        let mut p = [[n.r_p, 0.0, n.r_v]; 2];
        let mut state_at = vec![None; c.len()];
        state_at[1] = Some(x);
        for (i, state) in state_at.iter_mut().enumerate().skip(2) {
            for ax in 0..2 {
                let [a, b, d] = p[ax];
                // Predict: F = [[1, dt], [0, 1]].
                let xp = [x[ax][0] + dt * x[ax][1], x[ax][1]];
                let (a, b, d) = (a + 2.0 * dt * b + dt * dt * d + n.q_p, b + dt * d, d + n.q_v);
                // Update with H = I, R = diag(r_p, r_v): K = P (P + R)⁻¹.
                let (sa, sb, sd) = (a + n.r_p, b, d + n.r_v);
                let det = sa * sd - sb * sb;
                let (ia, ib, id) = (sd / det, -sb / det, sa / det);
                let k = [[a * ia + b * ib, a * ib + b * id], [b * ia + d * ib, b * ib + d * id]];
                let zz = z(i, ax);
                let nu = [zz[0] - xp[0], zz[1] - xp[1]];
                x[ax] = [
                    xp[0] + k[0][0] * nu[0] + k[0][1] * nu[1],
                    xp[1] + k[1][0] * nu[0] + k[1][1] * nu[1],
                ];
                // Joseph form: (I − K) P (I − K)ᵀ + K R Kᵀ.
                let m = [[1.0 - k[0][0], -k[0][1]], [-k[1][0], 1.0 - k[1][1]]];
                let pm = [[a, b], [b, d]];
                let mut out = [[0.0; 2]; 2];
                for r in 0..2 {
                    for s in 0..2 {
                        let mut v = 0.0;
                        for u in 0..2 {
                            for w in 0..2 {
                                v += m[r][u] * pm[u][w] * m[s][w];
                            }
                        }
                        v += k[r][0] * n.r_p * k[s][0] + k[r][1] * n.r_v * k[s][1];
                        out[r][s] = v;
                    }
                }
                let sym = 0.5 * (out[0][1] + out[1][0]);
                p[ax] = [out[0][0], sym, out[1][1]];
            }
            *state = Some(x);
        }
        for k in 4..c.len().saturating_sub(horizon) {
            let s = state_at[k].unwrap();
            let (mut sum, mut last) = (0.0, 0.0);
            for h in 1..=horizon {
                let t = h as f64 * dt;
                let e = ((s[0][0] + s[0][1] * t - c[k + h][0]).powi(2)
                    + (s[1][0] + s[1][1] * t - c[k + h][1]).powi(2))
                .sqrt();
                sum += e;
                last = e;
            }
            ade += sum / horizon as f64;
            fde += last;
            windows += 1;
        }
    }
    (ade / windows as f64, fde / windows as f64, windows)
}

#[test]
fn kalman_with_the_shipped_defaults_is_the_papers_filter_on_the_real_annotation_files() {
    use rotorcast::fred::annotations::{read, ParseOptions};
    let noise = rotorcast::track::TrackConfig::default().noise;
    let dir = tempfile::tempdir().unwrap();
    for seq in [0, 60, 132, 230] {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("tests/data/seq{seq}_coordinates.txt"));
        let ann = read(&file, ParseOptions::default()).unwrap();
        let centres: Vec<Vec<[f64; 2]>> = ann
            .tracks
            .iter()
            .flat_map(|t| t.segments())
            .map(|s| {
                s.iter()
                    .map(|f| [(f.bbox.x1 + f.bbox.x2) / 2.0, (f.bbox.y1 + f.bbox.y2) / 2.0])
                    .collect()
            })
            .collect();
        let d = dir.path().join(seq.to_string());
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy(&file, d.join("coordinates.txt")).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_rotorcast"))
            .args([
                "--quiet",
                "eval",
                "--methods",
                "kalman",
                "--bootstrap",
                "0",
                "--json",
                "-",
                "--sequence",
            ])
            .arg(&d)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        for (label, h) in [("0.4", 12), ("0.8", 24)] {
            let got = &v["sequences"][0]["methods"]["kalman"][label];
            let (ade, fde, windows) = papers_kalman_scores(&centres, &noise, h);
            assert_eq!(got["windows"].as_u64().unwrap() as usize, windows, "seq {seq} {label}");
            for (name, want) in [("ade", ade), ("fde", fde)] {
                let g = got[name].as_f64().unwrap();
                assert!(
                    (g - want).abs() <= 1e-9 * want,
                    "seq {seq} {label} {name}: rotorcast {g}, the paper's filter {want}"
                );
            }
        }
    }
}
