//! Evaluation (DESIGN.md §6): windows, ADE/FDE, aggregation over a split, the paired
//! bootstrap against `kalman`, and the reports (table, JSON, CSV, SVG).

pub mod bootstrap;
pub mod metrics;
pub mod plots;
pub mod report;
pub mod score;
pub mod summary;
pub mod windows;

pub use score::{score_sequence, Outcome, SequenceInput, SequenceResult};
pub use summary::{summarise, BootstrapOptions, MethodSummary};

/// A finished evaluation: what the reports are made from.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// Split name as given (`canonical`, `challenging`, `all`, a file, or `sequence`).
    pub split: String,
    pub sequences: Vec<SequenceResult>,
    pub methods: Vec<MethodSummary>,
    /// Wall time per stage, in order.
    pub timings: Vec<(String, f64)>,
    pub config: crate::track::TrackConfig,
}
