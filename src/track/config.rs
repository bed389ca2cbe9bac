//! Every tunable number of the forecasting methods, in one JSON-serialisable struct that
//! `rotorcast tune` writes and `rotorcast eval --config` reads. Missing fields take the
//! shipped defaults; unknown fields are an error (a typo must not be silently ignored).

use crate::error::{Error, Result};
use crate::track::kalman::Noise;
use crate::track::rpm_norm::RpmNorm;
use std::path::Path;

#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackConfig {
    /// Q and R of the constant-velocity filter (shared by kalman, kalman-rpm, adaptive, …).
    pub noise: Noise,
    pub rpm_norm: RpmNorm,
    pub imm: ImmConfig,
    pub adaptive: AdaptiveConfig,
    pub rotor: RotorConfig,
    pub measure: MeasureConfig,
    pub damped: DampedConfig,
    pub imm_ct: ImmCtConfig,
    pub imm_rpm: ImmRpmConfig,
}

/// How the filters' measurement is built from box centres (shared by every filter).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasureConfig {
    /// Frames over which the velocity measurement of the paper's filters (`kalman`,
    /// `kalman-rpm` and its variants `kalman-rpm-rotor`, `oracle-rpm`) differences the centres,
    /// `≥ 1`; 1 is the paper's one-frame difference (docs/method.md §3).
    pub velocity_baseline: u32,
    /// The same for rotorcast's further filters (`kalman-damped`, `imm`, `imm-ct`, `imm-rpm`,
    /// `adaptive`), whose shipped parameters were tuned with it.
    pub extended_velocity_baseline: u32,
}

/// `kalman-damped`: the `kalman` filter, forecast with velocity decaying at `decay_per_s`
/// (`p(t) = p + v (1 − e^{−λt})/λ`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DampedConfig {
    /// λ in 1/s, ≥ 0.
    pub decay_per_s: f64,
}

/// `imm-ct`: quiet CV, constant acceleration and two coordinated turns at `±turn_rate`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImmCtConfig {
    /// q_v multiplier of the CV model (and of the CA model's velocity).
    pub quiet_scale: f64,
    /// Acceleration process noise of the CA model, (px/s²)² per step.
    pub q_a: f64,
    /// Prior acceleration variance when the CA model starts, (px/s²)².
    pub a_var0: f64,
    /// Turn rate ω of the coordinated-turn models, rad/s.
    pub turn_rate: f64,
    /// q_v multiplier of the coordinated-turn models.
    pub ct_scale: f64,
    /// Probability of staying in the same model from one frame to the next.
    pub p_stay: f64,
    /// Scale of the CA model's acceleration in the forecast.
    pub ca_forecast_gain: f64,
    /// Forecast damping λ in 1/s (0 = none).
    pub decay_per_s: f64,
    /// Own Q and R (`null`: the shared `noise`), as for `imm`.
    pub noise: Option<Noise>,
}

/// `imm-rpm`: `imm-ct` with the manoeuvring models' prior probability multiplied by
/// `exp(r_gain·r + rdot_gain·max(0, ṙ))` (r, ṙ from `rpm_norm`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImmRpmConfig {
    pub r_gain: f64,
    pub rdot_gain: f64,
}

/// Interacting multiple models: a quiet CV model, a manoeuvring CV model and a CA model.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImmConfig {
    /// q_v multiplier of the quiet constant-velocity model.
    pub quiet_scale: f64,
    /// q_v multiplier of the manoeuvring constant-velocity model.
    pub manoeuvre_scale: f64,
    /// Acceleration process noise of the constant-acceleration model, (px/s²)² per step.
    pub q_a: f64,
    /// Prior acceleration variance when the CA model starts, (px/s²)².
    pub a_var0: f64,
    /// Probability of staying in the same model from one frame to the next.
    pub p_stay: f64,
    /// Scale of the CA model's acceleration in the forecast (1 = full; damps its extrapolation).
    pub ca_forecast_gain: f64,
    /// The IMM's own Q and R; `null`: the shared `noise`. `tune` pins it so that tuning the
    /// shared noise on `kalman` cannot move (and worsen) the IMM's objective.
    pub noise: Option<Noise>,
}

/// NIS-adaptive process noise: `α_v = clamp(EMA_ema(NIS) / EMA_baseline_ema(NIS), min, max)`,
/// the recent NIS relative to the filter's own long-run NIS.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptiveConfig {
    /// Factor of the fast NIS average.
    pub ema: f64,
    /// Factor of the slow (baseline) NIS average, `≤ ema`.
    pub baseline_ema: f64,
    pub min: f64,
    pub max: f64,
}

/// Per-rotor RPM: `α_v = max(0.5, 1 + 2r + max(0, ṙ) + gain · spread)`, with
/// `spread = clamp((max − min)/mean, 0, 1)` over the rotors of the frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RotorConfig {
    pub spread_gain: f64,
}

/// The tuned defaults of `kalman`, `imm`, `imm-ct`, `adaptive` and `kalman-damped` are what
/// `rotorcast tune` writes on FRED canonical-train sequences 0 and 132 (the real training
/// annotations at hand; `scripts/retune-defaults.sh`), a fixed point of its search.
const IMM_NOISE: Noise = Noise { q_p: 0.113137, q_v: 565.685, r_p: 2.0, r_v: 4000.0 };
const IMM_CT_NOISE: Noise =
    Noise { q_p: 0.22627416997969524, q_v: 565.685424949238, r_p: 2.0, r_v: 5656.85 };

impl Default for ImmConfig {
    fn default() -> Self {
        Self {
            quiet_scale: 0.016,
            manoeuvre_scale: 32.0,
            q_a: 5000.0,
            a_var0: 1.0e5,
            p_stay: 0.9525,
            ca_forecast_gain: 0.75,
            noise: Some(IMM_NOISE),
        }
    }
}

/// Adaptive defaults, tuned with the others (tune on FRED canonical train 0 + 132): the
/// search keeps `α_v ≤ 1`, i.e. on hand-drawn boxes adaptation helps by *lowering* Q on quiet
/// stretches (recent NIS below the track's usual), not by raising it after manoeuvres.
impl Default for AdaptiveConfig {
    fn default() -> Self {
        Self { ema: 0.212132, baseline_ema: 0.01, min: 0.02209708691207961, max: 1.0 }
    }
}

/// The paper's filters measure velocity as the paper does (one frame); the further filters over
/// 4 frames, the baseline `linear` uses (BENCHMARKS.md: chosen on FRED canonical train
/// sequences 0 and 132, with which their parameters were tuned).
impl Default for MeasureConfig {
    fn default() -> Self {
        Self { velocity_baseline: 1, extended_velocity_baseline: 4 }
    }
}

impl Default for DampedConfig {
    fn default() -> Self {
        Self { decay_per_s: 0.625 }
    }
}

impl Default for ImmCtConfig {
    fn default() -> Self {
        Self {
            quiet_scale: 0.008,
            q_a: 2500.0,
            a_var0: 1.0e5,
            turn_rate: 0.25,
            ct_scale: 0.008839,
            p_stay: 0.995,
            ca_forecast_gain: 0.8125,
            decay_per_s: 0.75,
            noise: Some(IMM_CT_NOISE),
        }
    }
}

/// `imm-rpm` gains: unit tilt per unit of r and of rising ṙ (untuned; the synthetic runs in
/// BENCHMARKS.md tune them per fold).
impl Default for ImmRpmConfig {
    fn default() -> Self {
        Self { r_gain: 1.0, rdot_gain: 1.0 }
    }
}

/// Rotor-spread gain: tuned on the synthetic training set (it reached the search bound 8).
impl Default for RotorConfig {
    fn default() -> Self {
        Self { spread_gain: 8.0 }
    }
}

impl TrackConfig {
    /// Read a config file written by `rotorcast tune` (or by hand).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
        let cfg: TrackConfig =
            serde_json::from_str(&text).map_err(|e| Error::parse(path, e.line(), e.to_string()))?;
        cfg.validate().map_err(|msg| Error::parse(path, 1, msg))?;
        Ok(cfg)
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        // Serialising plain numbers and enums cannot fail.
        let text = serde_json::to_string_pretty(self).unwrap_or_default();
        std::fs::write(path, text + "\n").map_err(|e| Error::write(path, e))
    }

    /// Check every parameter; the message names the bad one.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !self.noise.is_valid() {
            return Err(format!("noise variances must be finite and > 0, got {:?}", self.noise));
        }
        self.rpm_norm.validate()?;
        let i = &self.imm;
        let pos = |v: f64| v.is_finite() && v > 0.0;
        // A switching probability in the open interval (0, 1), a gain in [0, 1].
        let prob = |v: f64| v > 0.0 && v < 1.0;
        let gain = |v: f64| (0.0..=1.0).contains(&v);
        if !(pos(i.quiet_scale) && pos(i.manoeuvre_scale) && pos(i.q_a) && pos(i.a_var0)) {
            return Err(format!("imm scales and variances must be finite and > 0, got {i:?}"));
        }
        if !(prob(i.p_stay) && gain(i.ca_forecast_gain)) {
            return Err(format!(
                "imm.p_stay must be in (0,1) and ca_forecast_gain in [0,1], got {i:?}"
            ));
        }
        for n in [self.imm.noise, self.imm_ct.noise].into_iter().flatten() {
            if !n.is_valid() {
                return Err(format!("imm noise variances must be finite and > 0, got {n:?}"));
            }
        }
        let a = &self.adaptive;
        if !(a.ema > 0.0
            && a.ema <= 1.0
            && a.baseline_ema > 0.0
            && a.baseline_ema <= a.ema
            && pos(a.min)
            && a.min <= a.max
            && a.max.is_finite())
        {
            return Err(format!(
                "adaptive needs 0 < baseline_ema ≤ ema ≤ 1 and 0 < min ≤ max, got {a:?}"
            ));
        }
        for (name, b) in [
            ("velocity_baseline", self.measure.velocity_baseline),
            ("extended_velocity_baseline", self.measure.extended_velocity_baseline),
        ] {
            if !(1..=30).contains(&b) {
                return Err(format!("measure.{name} must be 1…30 frames, got {b}"));
            }
        }
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !nonneg(self.damped.decay_per_s) {
            return Err(format!("damped.decay_per_s must be ≥ 0, got {}", self.damped.decay_per_s));
        }
        let t = &self.imm_ct;
        if !(pos(t.quiet_scale)
            && pos(t.q_a)
            && pos(t.a_var0)
            && pos(t.ct_scale)
            && nonneg(t.turn_rate)
            && nonneg(t.decay_per_s))
        {
            return Err(format!("imm_ct scales and variances must be finite and > 0 (turn_rate, decay_per_s ≥ 0), got {t:?}"));
        }
        if !(prob(t.p_stay) && gain(t.ca_forecast_gain)) {
            return Err(format!(
                "imm_ct.p_stay must be in (0,1) and ca_forecast_gain in [0,1], got {t:?}"
            ));
        }
        let g = &self.imm_rpm;
        if !(g.r_gain.is_finite()
            && g.rdot_gain.is_finite()
            && g.r_gain.abs() <= 20.0
            && g.rdot_gain.abs() <= 20.0)
        {
            return Err(format!("imm_rpm gains must be finite, |gain| ≤ 20, got {g:?}"));
        }
        if !(self.rotor.spread_gain.is_finite() && self.rotor.spread_gain >= 0.0) {
            return Err(format!("rotor.spread_gain must be ≥ 0, got {}", self.rotor.spread_gain));
        }
        Ok(())
    }
}
