//! Evaluation (DESIGN.md §6): windows, ADE/FDE, aggregation over a split, the paired
//! bootstrap against `kalman`, and the reports (table, JSON, CSV, SVG).

pub mod bootstrap;
pub mod crossval;
pub mod dataset;
pub mod metrics;
pub mod plots;
pub mod report;
pub mod rpm_csv;
pub mod score;
pub mod summary;
pub mod tune;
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

/// Score every sequence (in parallel) and summarise; results keep the input order.
pub fn evaluate(
    inputs: &[SequenceInput],
    methods: &[crate::track::Method],
    cfg: &crate::track::TrackConfig,
    boot: BootstrapOptions,
) -> crate::error::Result<(Vec<SequenceResult>, Vec<MethodSummary>)> {
    use rayon::prelude::*;
    let results = inputs
        .par_iter()
        .map(|s| score_sequence(s, methods, cfg))
        .collect::<crate::error::Result<Vec<_>>>()?;
    let summary = summarise(&results, methods, boot);
    Ok((results, summary))
}
