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
}

/// NIS-adaptive process noise: `α_v = clamp(EMA(NIS/4), min, max)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptiveConfig {
    pub ema: f64,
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

/// IMM defaults: tuned with the noise defaults on FRED canonical-train sequences 0 and 132.
impl Default for ImmConfig {
    fn default() -> Self {
        Self {
            quiet_scale: 0.002,
            manoeuvre_scale: 1.0,
            q_a: 2.0e4,
            a_var0: 1.0e5,
            p_stay: 0.99,
            ca_forecast_gain: 0.625,
        }
    }
}

/// Adaptive defaults: on FRED train annotations the search drove α_v to 1 (no adaptation
/// helps); these keep a slow EMA that may only inflate Q, up to 4×.
impl Default for AdaptiveConfig {
    fn default() -> Self {
        Self {
            ema: 0.025,
            min: 1.0,
            max: 4.0,
        }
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
        let cfg: TrackConfig = serde_json::from_str(&text)
            .map_err(|e| Error::parse(path, e.line(), e.to_string()))?;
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
        if !(pos(i.quiet_scale) && pos(i.manoeuvre_scale) && pos(i.q_a) && pos(i.a_var0)) {
            return Err(format!("imm scales and variances must be finite and > 0, got {i:?}"));
        }
        if !(i.p_stay > 0.0 && i.p_stay < 1.0) || !(0.0..=1.0).contains(&i.ca_forecast_gain) {
            return Err(format!("imm.p_stay must be in (0,1) and ca_forecast_gain in [0,1], got {i:?}"));
        }
        let a = &self.adaptive;
        if !(a.ema > 0.0 && a.ema <= 1.0 && pos(a.min) && a.min <= a.max && a.max.is_finite()) {
            return Err(format!("adaptive needs 0 < ema ≤ 1 and 0 < min ≤ max, got {a:?}"));
        }
        if !(self.rotor.spread_gain.is_finite() && self.rotor.spread_gain >= 0.0) {
            return Err(format!("rotor.spread_gain must be ≥ 0, got {}", self.rotor.spread_gain));
        }
        Ok(())
    }
}
