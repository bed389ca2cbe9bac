//! Evaluation (docs/method.md, "Evaluation"): windows, ADE/FDE, aggregation over a split, the
//! paired bootstrap against `kalman`, the per-sequence results folder (resume, shards, merge)
//! and the reports (table, JSON, CSV, figures).

pub mod assemble;
pub mod bootstrap;
pub mod crossval;
pub mod dataset;
pub mod load;
pub mod metrics;
pub mod output_path;
pub mod plots;
pub mod provenance;
pub mod report;
pub mod results_dir;
pub mod rpm_csv;
pub mod score;
pub mod sequence_run;
pub mod shard;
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
    /// Sequences that could not be scored, with why (file and offset or line).
    pub failed: Vec<results_dir::Failure>,
    /// Tool, command line, data root, configuration and inputs (JSON outputs carry it).
    pub provenance: serde_json::Value,
    /// Damaged event files by sequence id (scored sequences and failed ones).
    pub damage: std::collections::BTreeMap<String, results_dir::Damage>,
    /// RPM coverage of the sequences whose methods needed RPM.
    pub coverage: std::collections::BTreeMap<String, results_dir::Coverage>,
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
