//! Linear Kalman filter on nalgebra static matrices, with the constant-velocity model of
//! docs/method.md §3 as its main use.
//!
//! The state has `N` components; every measurement is 4-dimensional (`cx, cy, vx, vy`), as
//! docs/method.md's full-state measurement prescribes. The update is in Joseph form
//! `P = (I − KH) P (I − KH)ᵀ + K R Kᵀ`, which stays positive semi-definite under round-off,
//! and `P` is re-symmetrised after every predict and update so it never drifts.

use nalgebra::{Matrix4, SMatrix, SVector, Vector4};

/// Measurement dimension: position and finite-difference velocity.
pub const M: usize = 4;

/// A Gaussian state estimate `N(x, P)` with `N` components.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearKalman<const N: usize> {
    pub x: SVector<f64, N>,
    pub p: SMatrix<f64, N, N>,
}

/// What an update learnt: the innovation `ν = z − Hx`, its covariance `S = HPHᵀ + R`, the
/// normalised innovation squared `νᵀS⁻¹ν` (NIS; χ² with 4 degrees of freedom when the model is
/// right) and the Gaussian log-likelihood of `ν` (used to weigh IMM models).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Innovation {
    pub nu: Vector4<f64>,
    pub s: Matrix4<f64>,
    pub nis: f64,
    pub log_likelihood: f64,
}

impl<const N: usize> LinearKalman<N> {
    pub fn new(x: SVector<f64, N>, p: SMatrix<f64, N, N>) -> Self {
        Self { x, p }
    }

    /// `x ← F x`, `P ← F P Fᵀ + Q`.
    pub fn predict(&mut self, f: &SMatrix<f64, N, N>, q: &SMatrix<f64, N, N>) {
        self.x = f * self.x;
        self.p = symmetrise(f * self.p * f.transpose() + q);
    }

    /// Joseph-form update with measurement `z = H x + v`, `v ~ N(0, R)`.
    ///
    /// If `S` is singular (only possible with a zero `R` and a degenerate `P`), the state is
    /// left unchanged and `None` is returned: no information can be fused safely.
    pub fn update(
        &mut self,
        z: &Vector4<f64>,
        h: &SMatrix<f64, M, N>,
        r: &Matrix4<f64>,
    ) -> Option<Innovation> {
        let nu = z - h * self.x;
        let s = symmetrise(h * self.p * h.transpose() + r);
        let chol = s.cholesky()?;
        let s_inv = chol.inverse();
        let k = self.p * h.transpose() * s_inv;
        self.x += k * nu;
        let i_kh = SMatrix::<f64, N, N>::identity() - k * h;
        self.p = symmetrise(i_kh * self.p * i_kh.transpose() + k * r * k.transpose());
        let nis = (nu.transpose() * s_inv * nu)[(0, 0)];
        let log_det: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
        let log_likelihood = -0.5 * (nis + log_det + M as f64 * (2.0 * std::f64::consts::PI).ln());
        Some(Innovation { nu, s, nis, log_likelihood })
    }
}

/// `(A + Aᵀ)/2`: removes the asymmetry that round-off adds.
pub fn symmetrise<const N: usize>(a: SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (a + a.transpose()) * 0.5
}

/// Constant-velocity transition for `(cx, cy, vx, vy)` over `dt` seconds.
pub fn cv_transition(dt: f64) -> Matrix4<f64> {
    let mut f = Matrix4::identity();
    f[(0, 2)] = dt;
    f[(1, 3)] = dt;
    f
}

/// Noise variances of docs/method.md §3: `Q = diag(q_p, q_p, α_v q_v, α_v q_v)`,
/// `R = diag(r_p, r_p, r_v, r_v)`; positions in px², velocities in (px/s)².
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Noise {
    pub q_p: f64,
    pub q_v: f64,
    pub r_p: f64,
    pub r_v: f64,
}

impl Default for Noise {
    /// The shipped defaults: what `rotorcast tune` (its default search) writes on FRED's
    /// canonical-train annotations of sequences 0 and 132 (`scripts/retune-defaults.sh`; a test
    /// checks that tune changes nothing from here). With the paper's one-frame velocity
    /// measurement the search drives q_p toward 0 and r_v up until the measured velocity, noisy
    /// on hand-drawn whole-pixel boxes, barely counts: the filter then smooths positions with
    /// q_v / r_p setting how fast it follows a change of velocity.
    fn default() -> Self {
        Self { q_p: 2.44140625e-8, q_v: 400.0, r_p: 1.0, r_v: 4.096e10 }
    }
}

impl Noise {
    pub fn q(&self, alpha_v: f64) -> Matrix4<f64> {
        Matrix4::from_diagonal(&Vector4::new(
            self.q_p,
            self.q_p,
            alpha_v * self.q_v,
            alpha_v * self.q_v,
        ))
    }

    pub fn r(&self) -> Matrix4<f64> {
        Matrix4::from_diagonal(&Vector4::new(self.r_p, self.r_p, self.r_v, self.r_v))
    }

    /// All four variances finite and positive.
    pub fn is_valid(&self) -> bool {
        [self.q_p, self.q_v, self.r_p, self.r_v].iter().all(|v| v.is_finite() && *v > 0.0)
    }
}

/// The constant-velocity filter of docs/method.md §3: 4 states, identity measurement matrix,
/// `Q` scaled on its velocity block by `α_v` at every step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CvKalman {
    pub filter: LinearKalman<4>,
    f: Matrix4<f64>,
    r: Matrix4<f64>,
    noise: Noise,
}

impl CvKalman {
    /// Start at the second frame of a segment: `x = z`, `P = R`.
    pub fn start(z: Vector4<f64>, noise: Noise, dt: f64) -> Self {
        let r = noise.r();
        Self { filter: LinearKalman::new(z, r), f: cv_transition(dt), r, noise }
    }

    /// Predict one frame ahead with velocity-noise scale `alpha_v`, then fuse `z`.
    pub fn step(&mut self, z: &Vector4<f64>, alpha_v: f64) -> Option<Innovation> {
        self.filter.predict(&self.f, &self.noise.q(alpha_v));
        self.filter.update(z, &Matrix4::identity(), &self.r)
    }

    pub fn state(&self) -> Vector4<f64> {
        self.filter.x
    }

    /// Roll the state `steps` frames forward with the transition model and no updates
    /// (the forecast of docs/method.md §3).
    pub fn rollout(&self, steps: usize) -> Vector4<f64> {
        let mut x = self.filter.x;
        for _ in 0..steps {
            x = self.f * x;
        }
        x
    }
}
