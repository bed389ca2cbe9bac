//! Synthetic FRED-like scenes with ground truth.
//!
//! [`scene`] draws drones (class, body, rotors, flight path, RPM profiles) from a
//! [`SceneConfig`] and a seed; [`render`] turns a scene into time-ordered events, streaming, slice
//! by slice; [`distract`] adds optional non-drone sources (flickering lamps, movers);
//! [`dataset`] writes whole sequences in FRED's layout with ground-truth CSVs, which [`truth`]
//! reads back.
//! Everything is deterministic for a seed, independent of the thread count.

pub mod dataset;
pub mod distract;
pub mod flight;
pub mod limits;
pub mod render;
pub mod rng;
pub mod scene;
pub mod truth;

pub use dataset::{
    write_dataset, write_dataset_with_progress, DatasetConfig, DatasetSummary, SequenceSummary,
};
pub use distract::{Lamp, Mover, MoverMotion};
pub use render::{GenStats, Generator, Origin};
pub use scene::{DroneClass, DroneTruth, MotionKind, Scene, SceneConfig, SensorConfig};
