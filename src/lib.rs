//! rotorcast: propeller RPM from event-camera recordings of drones, and trajectory
//! forecasting with an RPM-modulated Kalman filter, on the FRED dataset.
//!
//! Data flow (docs/method.md): [`formats`] decode files into [`events`] batches; [`fred`] parses
//! annotations and finds sequence files; [`rpm`] builds jobs (track, frame, box, window) and
//! estimates RPM on the CPU, or with [`gpu`]'s WGSL kernels; [`track`] runs the Kalman filters and forecasts; [`eval`] scores forecasts;
//! [`synth`] makes scenes with ground truth; [`cli`] is the command-line front end.

pub mod bench;
pub mod cancel;
pub mod cli;
pub mod csvio;
pub mod detect;
pub mod error;
pub mod eval;
pub mod events;
pub mod formats;
pub mod fred;
pub mod gpu;
pub mod rpm;
pub mod synth;
pub mod track;

pub use error::{Error, Result};

// docs/library.md's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../docs/library.md")]
pub struct LibraryGuide;
