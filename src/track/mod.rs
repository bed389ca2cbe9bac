//! Trajectory forecasting (docs/method.md §3): the constant-velocity Kalman filter, the paper's
//! baselines and RPM modulation, and further methods (IMM, NIS-adaptive Q, per-rotor RPM,
//! oracle RPM). Each method turns one track segment's box centres (plus, for some, RPM) into a
//! [`Motion`] per frame, from which the scorer rolls the forecast out.

pub mod config;
pub mod kalman;
pub mod methods;
pub mod motion;
pub mod rpm_norm;

pub use config::TrackConfig;
pub use methods::{forecast_track, Method, RpmInputs, Unavailable};
pub use motion::Motion;

/// Frame period Δt in seconds (docs/method.md §3: 33.333 ms).
pub const DT_S: f64 = 0.033333;
/// Forecast horizons in frames: 12 (0.4 s) and 24 (0.8 s).
pub const HORIZONS: [usize; 2] = [12, 24];
/// Frames of history a window needs (k−4 … k), docs/method.md §4.
pub const HISTORY: usize = 5;
