//! The WGSL sources, compiled into the binary so it runs from any folder. Each stage's source is
//! `shaders/common.wgsl` (batch constants, job table, job lookups) followed by the stage file.

/// Shared declarations, prepended to every stage.
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

/// One compute stage: its file name and its source (without [`COMMON`]).
#[derive(Clone, Copy, Debug)]
pub struct Stage {
    pub file: &'static str,
    pub source: &'static str,
    /// Entry points defined in the file.
    pub entry_points: &'static [&'static str],
}

macro_rules! stage {
    ($file:literal, [$($entry:literal),+]) => {
        Stage { file: $file, source: include_str!(concat!("../../shaders/", $file)), entry_points: &[$($entry),+] }
    };
}

pub const FREQ_MAP: Stage = stage!("freq_map.wgsl", ["freq_map"]);
pub const PIXEL_SORT: Stage = stage!("pixel_sort.wgsl", ["pixel_offsets", "pixel_scatter"]);
pub const THRESHOLD: Stage = stage!("threshold.wgsl", ["threshold"]);
pub const PERIOD_HIST: Stage = stage!("period_hist.wgsl", ["period_hist", "rotor_hist"]);
pub const BURST_INTERVALS: Stage = stage!("burst_intervals.wgsl", ["burst_intervals"]);

/// Every stage, in dispatch order.
pub const STAGES: [Stage; 5] = [
    FREQ_MAP,
    PIXEL_SORT,
    THRESHOLD,
    PERIOD_HIST,
    BURST_INTERVALS,
];

impl Stage {
    /// The full source handed to the shader compiler.
    pub fn full_source(&self) -> String {
        format!("{COMMON}\n{}", self.source)
    }
}
