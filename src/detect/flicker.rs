//! Stage 3, flicker rejection by phase coherence.
//!
//! Mains lamps flicker at 100/120 Hz, where a 2-blade propeller at 3000/3600 RPM would be, and
//! their pixels' periods are as steady as a rotor's. What differs is the phase: a lamp's pixels
//! brighten together, while a rotor's blade reaches each pixel at a time set by the pixel's
//! angle around the hub. A pixel's blade phase at frame time `t_k` is `θ = 2π · a / T`, with `a`
//! its age (time since its last burst start that ended a period) and `T` the disc's mean period;
//! the coherence of a disc is the resultant length `R = |Σ exp(iθ)| / N` over its `N` candidate
//! pixels: ≈ 1 when they switch in phase, ≈ `1/√N` for phases spread around the circle (a full
//! rotor disc: the phase advances `N_b` turns per turn around the hub).
//!
//! Computed in `f64` on the CPU: it runs once per disc, not per event.

/// Running sums of `exp(iθ)` for one disc.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PhaseSum {
    pub cos: f64,
    pub sin: f64,
    pub n: u32,
}

impl PhaseSum {
    /// Add the phase `2π·age/period_us` (nothing for a non-positive period).
    pub fn add(&mut self, age: u32, period_us: f64) {
        if period_us > 0.0 {
            let th = std::f64::consts::TAU * age as f64 / period_us;
            self.cos += th.cos();
            self.sin += th.sin();
            self.n += 1;
        }
    }

    /// `|Σ exp(iθ)| / N`, 0 for none.
    pub fn resultant(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.cos * self.cos + self.sin * self.sin).sqrt() / self.n as f64
        }
    }
}

/// `R` of the phases `2π·a/T` for the ages `a` (µs) at period `period_us`; 0 for no ages or a
/// non-positive period.
pub fn coherence(ages: impl IntoIterator<Item = u32>, period_us: f64) -> f64 {
    let mut p = PhaseSum::default();
    for a in ages {
        p.add(a, period_us);
    }
    p.resultant()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::candidates::{self, CandidateParams};
    use crate::detect::config::DetectConfig;
    use crate::detect::freq_map::FrequencyMap;
    use crate::events::{EventBatch, Geometry};

    #[test]
    fn phases_in_step_give_one_and_spread_phases_give_zero() {
        assert!((coherence([0, 10_000, 20_000], 10_000.0) - 1.0).abs() < 1e-12);
        // Four phases a quarter period apart cancel exactly.
        assert!(coherence([0, 2500, 5000, 7500], 10_000.0) < 1e-12);
        assert_eq!(coherence([], 10_000.0), 0.0);
        assert_eq!(coherence([5], 0.0), 0.0);
    }

    /// Events of a 24×24 patch at (x0, y0) whose pixels switch with period `period` µs: ON at
    /// `offset(x, y) + m·period`, OFF half a period later, over 100 ms.
    fn patch(x0: u16, y0: u16, period: i64, offset: impl Fn(i64, i64) -> i64) -> EventBatch {
        let mut ev = Vec::new();
        for y in 0..24i64 {
            for x in 0..24i64 {
                let o = offset(x - 12, y - 12).rem_euclid(period);
                let mut t = o;
                while t < 100_000 {
                    ev.push((t, x0 + x as u16, y0 + y as u16, 1u8));
                    ev.push((t + period / 2, x0 + x as u16, y0 + y as u16, 0u8));
                    t += period;
                }
            }
        }
        ev.sort();
        ev.into_iter().map(|(t, x, y, p)| crate::events::Event { t, x, y, p }).collect()
    }

    /// The coherence of the candidates the detector's stages find in `events` at 100 ms.
    fn candidate_coherence(events: &EventBatch) -> (usize, f64) {
        let cfg = DetectConfig::default();
        let mut m = FrequencyMap::new(Geometry { width: 64, height: 64 }, &cfg);
        m.accumulate(&events.t, &events.x, &events.y, &events.p);
        let mut out = Vec::new();
        candidates::find(&m, 100_000, &CandidateParams::new(&cfg), &mut out);
        let n: u64 = out.iter().map(|c| c.stats.periods as u64).sum();
        let s: u64 = out.iter().map(|c| c.stats.sum as u64).sum();
        (out.len(), coherence(out.iter().map(|c| c.age), s as f64 / n as f64))
    }

    #[test]
    fn a_lamp_is_coherent_and_a_rotating_blade_is_not() {
        // A 100 Hz lamp: every pixel ON at the same times (a few µs of per-pixel skew).
        let lamp = patch(10, 10, 10_000, |x, y| 3 * (x + y));
        let (n, r) = candidate_coherence(&lamp);
        assert!(n > 400 && r > 0.99, "lamp: {n} candidates, R = {r}");
        // A 2-blade rotor at 3000 RPM (100 Hz blade pass): the blade reaches a pixel at angle φ
        // at time φ/ω, so the phase turns twice around the circle per turn around the hub.
        let rotor = patch(10, 10, 10_000, |x, y| {
            let phi = (y as f64 + 0.5).atan2(x as f64 + 0.5).rem_euclid(std::f64::consts::PI);
            (phi / std::f64::consts::PI * 10_000.0) as i64
        });
        let (n, r) = candidate_coherence(&rotor);
        assert!(n > 400 && r < 0.05, "rotor: {n} candidates, R = {r}");
    }
}
