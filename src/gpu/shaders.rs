//! The WGSL sources, compiled into the binary so it runs from any folder. Each stage's source is
//! the prelude generated from [`super::interface`] (constants, structs, the stage's bindings),
//! then `shaders/common.wgsl` (shared helpers), then the stage file.

use super::interface::{self as i, Access::*, EntryPoint};

/// Shared helpers (invocation ids, job lookups, the workgroup scan), after the prelude.
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");
/// The cell walks' pieces and start states, after [`COMMON`] in the stages that walk cells.
pub const CELL_WALK: &str = include_str!("../../shaders/cell_walk.wgsl");

/// The shared files, by name.
pub const SHARED: [(&str, &str); 2] = [("common.wgsl", COMMON), ("cell_walk.wgsl", CELL_WALK)];

/// One compute stage: its file, its source (without prelude and [`COMMON`]) and its entry points.
#[derive(Clone, Copy, Debug)]
pub struct Stage {
    pub file: &'static str,
    pub source: &'static str,
    /// Shared files placed between [`COMMON`] and the stage.
    pub includes: &'static [&'static str],
    pub entry_points: &'static [EntryPoint],
}

macro_rules! stage {
    ($file:literal, [$($entry:expr),+ $(,)?]) => {
        stage!($file, includes [], [$($entry),+])
    };
    ($file:literal, includes [$($inc:expr),*], [$($entry:expr),+ $(,)?]) => {
        Stage { file: $file, source: include_str!(concat!("../../shaders/", $file)), includes: &[$($inc),*], entry_points: &[$($entry),+] }
    };
}

pub const FREQ_MAP: Stage = stage!(
    "freq_map.wgsl",
    [EntryPoint {
        name: "freq_map",
        uses: &[
            (i::BATCH, Uniform),
            (i::JOBS, Read),
            (i::EVENTS, Read),
            (i::FREQ, Atomic),
            (i::OFFSETS, Atomic)
        ],
    }]
);

/// Ranged jobs' slots from their candidates, before `freq_map`.
pub const JOB_TAKE: Stage = stage!(
    "job_take.wgsl",
    [EntryPoint {
        name: "job_take",
        uses: &[
            (i::BATCH, Uniform),
            (i::JOBS, Read),
            (i::EVENTS, ReadWrite),
            (i::KEPT, Read),
            (i::JOB_TAKES, Read)
        ],
    }]
);

const SCAN_USES: i::Uses =
    &[(i::PASS, Uniform), (i::SCAN_DATA, ReadWrite), (i::BLOCK_SUMS, ReadWrite)];
pub const SCAN: Stage = stage!(
    "scan.wgsl",
    [
        EntryPoint { name: "scan_reduce", uses: SCAN_USES },
        EntryPoint { name: "scan_top", uses: &[(i::PASS, Uniform), (i::BLOCK_SUMS, ReadWrite)] },
        EntryPoint { name: "scan_down", uses: SCAN_USES },
    ]
);

pub const PIXEL_SORT: Stage = stage!(
    "pixel_sort.wgsl",
    [
        EntryPoint {
            name: "sort_count",
            uses: &[
                (i::BATCH, Uniform),
                (i::JOBS, Read),
                (i::OFFSETS, Read),
                (i::PASS, Uniform),
                (i::EVENTS, Read),
                (i::PAIRS_IN, Read),
                (i::TILE_COUNTS, ReadWrite),
                (i::SORT_TILES, Read)
            ],
        },
        EntryPoint {
            name: "sort_scatter",
            uses: &[
                (i::BATCH, Uniform),
                (i::JOBS, Read),
                (i::OFFSETS, Read),
                (i::PASS, Uniform),
                (i::EVENTS, Read),
                (i::PAIRS_IN, Read),
                (i::PAIRS_OUT, ReadWrite),
                (i::TILE_COUNTS, ReadWrite),
                (i::SORTED, ReadWrite),
                (i::SORT_TILES, Read),
            ],
        },
    ]
);

pub const THRESHOLD: Stage = stage!(
    "threshold.wgsl",
    [
        EntryPoint {
            name: "threshold_stats",
            uses: &[
                (i::BATCH, Uniform),
                (i::JOBS, Read),
                (i::FREQ, Read),
                (i::CELL_TILES, Read),
                (i::SELECT_STATE, Atomic)
            ],
        },
        EntryPoint {
            name: "threshold_hist",
            uses: &[
                (i::BATCH, Uniform),
                (i::JOBS, Read),
                (i::PASS, Uniform),
                (i::FREQ, Read),
                (i::CELL_TILES, Read),
                (i::SELECT_STATE, Atomic),
                (i::SELECT_HIST, Atomic)
            ],
        },
        EntryPoint {
            name: "threshold_select",
            uses: &[
                (i::BATCH, Uniform),
                (i::PASS, Uniform),
                (i::SELECT_STATE, Atomic),
                (i::SELECT_HIST, Atomic),
                (i::THR, ReadWrite),
                (i::THR_REFINED, ReadWrite),
            ],
        },
    ]
);

pub const PERIOD_HIST: Stage = stage!(
    "period_hist.wgsl",
    includes[CELL_WALK],
    [
        EntryPoint {
            name: "period_hist",
            uses: &[
                (i::BATCH, Uniform),
                (i::JOBS, Read),
                (i::PASS, Uniform),
                (i::FREQ, Read),
                (i::OFFSETS, Read),
                (i::SORTED, Read),
                (i::THR, Read),
                (i::HIST, Atomic),
                (i::TOO_LONG, Atomic)
            ],
        },
        EntryPoint {
            name: "rotor_hist",
            uses: &[
                (i::BATCH, Uniform),
                (i::JOBS, Read),
                (i::PASS, Uniform),
                (i::OFFSETS, Read),
                (i::SORTED, Read),
                (i::HIST, Atomic),
                (i::LABELS, Read),
                (i::ROTOR_BASE, Read),
                (i::TOO_LONG, Atomic)
            ],
        },
    ]
);

pub const BURST_INTERVALS: Stage = stage!(
    "burst_intervals.wgsl",
    includes[CELL_WALK],
    [
        EntryPoint {
            name: "burst_intervals",
            uses: &[
                (i::BATCH, Uniform),
                (i::JOBS, Read),
                (i::PASS, Uniform),
                (i::FREQ, Read),
                (i::OFFSETS, Read),
                (i::SORTED, Read),
                (i::THR, Read),
                (i::INTERVAL_COUNT, Atomic),
                (i::INTERVALS, ReadWrite),
                (i::TOO_LONG, Atomic),
            ],
        },
        EntryPoint {
            name: "compact_intervals",
            uses: &[
                (i::BATCH, Uniform),
                (i::JOBS, Read),
                (i::INTERVAL_COUNT, Atomic),
                (i::INTERVALS, ReadWrite),
                (i::INTERVALS_COMPACT, ReadWrite),
                (i::SORT_TILES, Read)
            ],
        }
    ]
);

/// The event-only detector's frequency-map step, after `freq_map`, the scan and the sort have
/// grouped a frame block's events by cell.
pub const DETECT_FREQ_MAP: Stage = stage!(
    "detect_freq_map.wgsl",
    [EntryPoint {
        name: "detect_walk",
        uses: &[
            (i::OFFSETS, Read),
            (i::SORTED, Read),
            (i::TOO_LONG, Atomic),
            (i::DETECT, Uniform),
            (i::PX_STATE, ReadWrite),
            (i::PX_SLOTS, ReadWrite),
            (i::TILE_FLAGS, Atomic),
            (i::DETECT_PERIODS, Atomic),
        ],
    }]
);

/// Every stage, in dispatch order.
pub const STAGES: [Stage; 8] = [
    JOB_TAKE,
    FREQ_MAP,
    SCAN,
    PIXEL_SORT,
    THRESHOLD,
    PERIOD_HIST,
    BURST_INTERVALS,
    DETECT_FREQ_MAP,
];

impl Stage {
    /// The full source handed to the shader compiler.
    pub fn full_source(&self) -> String {
        let mut s = format!("{}\n{COMMON}\n", i::prelude(self.entry_points));
        for inc in self.includes {
            s.push_str(inc);
            s.push('\n');
        }
        s.push_str(self.source);
        s
    }

    /// The entry point called `name`.
    pub fn entry(&self, name: &str) -> Option<&'static EntryPoint> {
        self.entry_points.iter().find(|e| e.name == name)
    }
}
