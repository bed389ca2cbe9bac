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
    for (i, j, v) in [(0, 0, 8.0), (0, 2, 1.0), (2, 0, 1.0), (2, 2, 7.0), (1, 1, 8.0), (1, 3, 1.0), (3, 3, 7.0), (0, 1, 0.0), (0, 3, 0.0)] {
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
        let z = Vector4::new(100.0 + i as f64 + 5.0 * rnd(), 50.0 + 3.0 * rnd(), 30.0 + 80.0 * rnd(), -20.0 + 80.0 * rnd());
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
