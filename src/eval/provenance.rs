//! What every JSON output says about how it was made: tool and version, the command line, the
//! data root, the configuration, and each sequence's input files (sizes) and events read.

use crate::eval::results_dir::Record;
use crate::track::{Method, TrackConfig};
use serde_json::{json, Value};
use std::path::Path;

/// The command line as given (lossy for non-UTF-8 arguments).
pub fn command_line() -> Vec<String> {
    std::env::args_os().map(|a| a.to_string_lossy().into_owned()).collect()
}

pub fn build(
    data_root: Option<&Path>,
    config: &TrackConfig,
    methods: &[Method],
    records: &[&Record],
) -> Value {
    let sequences: Vec<Value> = records
        .iter()
        .map(|r| {
            json!({
                "id": r.id,
                "files": r.input.files.iter().map(|f| json!({"path": f.path, "bytes": f.bytes})).collect::<Vec<_>>(),
                "events": r.input.events,
                "events_per_s": r.input.events_per_s,
                "rpm_source": r.input.rpm_source,
            })
        })
        .collect();
    json!({
        "tool": env!("CARGO_PKG_NAME"),
        "version": env!("CARGO_PKG_VERSION"),
        "command_line": command_line(),
        "data_root": data_root,
        "methods": methods.iter().map(|m| m.name()).collect::<Vec<_>>(),
        "config": config,
        "sequences": sequences,
    })
}

/// Provenance of a single-input command (`rpm`, `tune`): tool, command line, inputs, config.
pub fn simple(inputs: &[&Path], config: Value) -> Value {
    let files: Vec<Value> = inputs
        .iter()
        .map(|p| json!({"path": p, "bytes": std::fs::metadata(p).ok().map(|m| m.len())}))
        .collect();
    json!({
        "tool": env!("CARGO_PKG_NAME"),
        "version": env!("CARGO_PKG_VERSION"),
        "command_line": command_line(),
        "inputs": files,
        "config": config,
    })
}
