//! A forecast as a closed-form function of time: what every method hands to the scorer.

/// Image-space motion at the forecast origin: position (px), velocity (px/s), acceleration
/// (px/s²) and a velocity decay rate λ (1/s).
///
/// The forecast obeys `dv/dt = a − λ v` with `a` constant, so
/// `p(t) = p + v·g(t) + a·(t − g(t))/λ` with `g(t) = (1 − e^{−λt})/λ`. With `λ = 0` this is
/// exactly the polynomial `p + v t + a t²/2`, i.e. the constant-velocity rollout `F^h x` of
/// docs/method.md §3 when `a = 0`. `λ > 0` is forecast damping: velocity is trusted less the further
/// ahead (drones do not fly straight for long). A mixture of models (IMM) with one λ is the
/// probability-weighted sum of their parameters, which is again one.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    pub p: [f64; 2],
    pub v: [f64; 2],
    pub a: [f64; 2],
    /// Velocity decay rate λ ≥ 0 in 1/s (0: no damping).
    pub decay: f64,
}

impl Motion {
    /// Predicted centre `t` seconds after the origin.
    pub fn at(&self, t: f64) -> [f64; 2] {
        let lt = self.decay * t;
        // For tiny λt the closed form cancels catastrophically; use its Taylor series there.
        let (g, h) = if lt < 1e-4 {
            (t * (1.0 - lt / 2.0 + lt * lt / 6.0), t * t * (0.5 - lt / 6.0 + lt * lt / 24.0))
        } else {
            let g = -(-lt).exp_m1() / self.decay;
            (g, (t - g) / self.decay)
        };
        [self.p[0] + self.v[0] * g + self.a[0] * h, self.p[1] + self.v[1] * g + self.a[1] * h]
    }

    /// `Σ wᵢ mᵢ` (weights are expected to sum to one; the parts share one decay rate, which the
    /// weighted sum keeps).
    pub fn weighted_sum(parts: impl IntoIterator<Item = (f64, Motion)>) -> Motion {
        let mut out = Motion::default();
        for (w, m) in parts {
            for d in 0..2 {
                out.p[d] += w * m.p[d];
                out.v[d] += w * m.v[d];
                out.a[d] += w * m.a[d];
            }
            out.decay += w * m.decay;
        }
        out
    }

    /// The same motion with decay rate `decay`.
    pub fn damped(self, decay: f64) -> Motion {
        Motion { decay, ..self }
    }
}
