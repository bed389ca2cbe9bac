//! A forecast as a polynomial in time: what every method hands to the scorer.

/// Image-space motion at the forecast origin: position (px), velocity (px/s) and acceleration
/// (px/s²). Constant-velocity methods leave `a` at zero, so `at` is then exactly the
/// constant-velocity rollout `F^h x` of DESIGN.md §5; a mixture of models (IMM) is the
/// probability-weighted sum of their polynomials, which is again one.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    pub p: [f64; 2],
    pub v: [f64; 2],
    pub a: [f64; 2],
}

impl Motion {
    /// Predicted centre `t` seconds after the origin.
    pub fn at(&self, t: f64) -> [f64; 2] {
        let half_t2 = 0.5 * t * t;
        [
            self.p[0] + self.v[0] * t + self.a[0] * half_t2,
            self.p[1] + self.v[1] * t + self.a[1] * half_t2,
        ]
    }

    /// `Σ wᵢ mᵢ` (weights are expected to sum to one).
    pub fn weighted_sum(parts: impl IntoIterator<Item = (f64, Motion)>) -> Motion {
        let mut out = Motion::default();
        for (w, m) in parts {
            for d in 0..2 {
                out.p[d] += w * m.p[d];
                out.v[d] += w * m.v[d];
                out.a[d] += w * m.a[d];
            }
        }
        out
    }
}
