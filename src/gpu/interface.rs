//! The contract between the host and the WGSL kernels, defined once: the shared constants, the
//! uniform blocks and the job row, and every binding (number, name, element type). The prelude
//! each stage's source starts with is generated from these definitions, and the bind group
//! layouts and bind groups are built from the same lists, so no binding number, field or
//! constant is written twice. `tests/it/gpu_shaders.rs` reflects the compiled modules with naga
//! and checks them against this file (numbers, types, struct offsets) and that no shader file
//! declares a binding or a shared constant of its own.

use crate::rpm::{JobDesc, JobEvent};
use bytemuck::{Pod, Zeroable};
use std::mem::{offset_of, size_of};

/// Invocations per workgroup in every kernel; also the radix of the sort and of the select
/// (one lane per digit).
pub const WG: u32 = 256;
/// Items one invocation takes in the tiled kernels (sort, scan, threshold).
pub const ITEMS: u32 = 16;
/// Items one workgroup takes in the tiled kernels: event slots of the sort, elements of the
/// scan, map cells of the threshold.
pub const TILE: u32 = WG * ITEMS;
/// The cell walks cut `sorted` every this many events: no invocation walks more forward, so a
/// long cell is walked by many invocations at once.
pub const WALK_SEGMENT: u32 = 4096;
/// Software adapters bound the loop iterations of one invocation (llvmpipe stops loops after
/// 65 535 iterations in all), so on them a walk back to rebuild a piece's start state stops at
/// this many events and flags the job, which the host then runs on the CPU (a cell with more
/// than this many OFF events in a row, or bursts as long). Hardware adapters walk back as far
/// as it takes (`Batch::walk_limit` is `u32::MAX` there).
pub const WALK_LIMIT: u32 = 32_768;
/// "No rotor" in the rotor labels (the host's [`crate::rpm::rotors::NONE`]).
pub const NO_ROTOR: u32 = crate::rpm::rotors::NONE as u32;
/// "No second output" in the scan's parameters.
pub const NO_OUTPUT: u32 = u32::MAX;
/// Per job, the select's state: `[|A|, ΣF, max F, 0]`, then `[prefix, rank, below, 0]` for the
/// paper's and for the refined percentile.
pub const SELECT_STATE_WORDS: u32 = 12;
/// Per job, the select's digit histograms: one per percentile.
pub const SELECT_HIST_WORDS: u32 = 2 * WG;
/// Radix rounds of the select (8 bits each, most significant first).
pub const SELECT_ROUNDS: u32 = 4;

/// The most storage buffers one kernel binds: the adapter must allow as many per stage.
pub const MAX_STORAGE_BINDINGS: u32 = 8;

/// A slot that holds no event (a ranged job's candidate its box or span test rejected), in
/// the pixel word: [`crate::rpm::jobs::ranges::GAP_PIXEL`].
pub const GAP_PIXEL: u32 = crate::rpm::jobs::ranges::GAP_PIXEL;
/// A job taken on the host, in its take row: [`crate::rpm::jobs::ranges::HOST_TAKEN`].
pub const HOST_TAKEN: u32 = crate::rpm::jobs::ranges::HOST_TAKEN;

/// The constants the prelude declares, in its order.
pub const CONSTANTS: [(&str, u32); 12] = [
    ("WG", WG),
    ("ITEMS", ITEMS),
    ("TILE", TILE),
    ("WALK_SEGMENT", WALK_SEGMENT),
    ("WALK_LIMIT", WALK_LIMIT),
    ("NO_ROTOR", NO_ROTOR),
    ("NO_OUTPUT", NO_OUTPUT),
    ("SELECT_STATE_WORDS", SELECT_STATE_WORDS),
    ("SELECT_HIST_WORDS", SELECT_HIST_WORDS),
    ("SELECT_ROUNDS", SELECT_ROUNDS),
    ("GAP_PIXEL", GAP_PIXEL),
    ("HOST_TAKEN", HOST_TAKEN),
];

/// A struct of `u32` fields the kernels read: the Rust struct and its field list (from which the
/// prelude writes the WGSL struct) from one definition.
macro_rules! gpu_struct {
    ($(#[$m:meta])* pub struct $name:ident { $($(#[$fm:meta])* pub $field:ident: u32,)* }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
        pub struct $name { $($(#[$fm])* pub $field: u32,)* }

        impl $name {
            /// Field names and byte offsets, in declaration order.
            pub const FIELDS: &'static [(&'static str, usize)] = &[$((stringify!($field), offset_of!($name, $field)),)*];
        }
    };
}

gpu_struct! {
    /// The stage parameters and this group's sizes (binding `batch`).
    pub struct Batch {
        pub window_start: u32,
        pub span: u32,
        pub bins: u32,
        pub bin_us: u32,
        /// The paper's percentile, and the refined method's (when `refined` is 1).
        pub percentile: u32,
        pub percentile_refined: u32,
        pub refined: u32,
        pub min_samples: u32,
        pub n_jobs: u32,
        /// Event slots uploaded (the gaps between jobs' events included).
        pub n_events: u32,
        /// Map cells of the group (Σ width·height).
        pub map_len: u32,
        /// Entries of `cell_tiles`.
        pub n_cell_tiles: u32,
        /// Entries of `sort_tiles`.
        pub n_sort_tiles: u32,
        /// Events a walk back may take before it flags its job ([`WALK_LIMIT`] on software
        /// adapters, `u32::MAX` on hardware).
        pub walk_limit: u32,
        pub _pad1: u32,
        pub _pad2: u32,
    }
}

gpu_struct! {
    /// What one dispatch of a multi-dispatch step needs (binding `pass`).
    pub struct Pass {
        /// Sort: the digit's shift, whether this is the first pass (it reads the events) and
        /// the last (it writes `sorted`), and the tiles.
        pub shift: u32,
        pub first: u32,
        pub last: u32,
        pub n_tiles: u32,
        /// Scan: elements, where they are read and written in `scan_data`, where `start +
        /// element` is also written ([`NO_OUTPUT`]: nowhere), and blocks.
        pub scan_len: u32,
        pub scan_src: u32,
        pub scan_dst: u32,
        pub scan_end: u32,
        pub scan_blocks: u32,
        /// Select: the radix round.
        pub round: u32,
        /// Cell walks: 0 walks each cell's first piece, 1 the pieces that start at a cut.
        pub walk_cuts: u32,
        pub _pad0: u32,
    }
}

gpu_struct! {
    /// One workgroup's share of the sort: TILE slots of one job (tiles never span jobs).
    pub struct SortTile {
        pub job: u32,
        /// The tile's first event, counted from the job's first.
        pub first: u32,
        /// The job's first tile and its number of tiles: the job's region of `tile_counts` is
        /// digit-major over its own tiles.
        pub job_first_tile: u32,
        pub job_tiles: u32,
    }
}

gpu_struct! {
    /// The event-only detector's frequency-map step (binding `detect`): the step's band and
    /// tolerance ([`crate::detect::freq_map::StepParams`]) and where this frame block's slot
    /// and tile flags start.
    pub struct DetectParams {
        pub min_period: u32,
        pub max_period: u32,
        pub tol_permille: u32,
        /// Map cells (whole tiles, tile-major as in [`crate::detect::freq_map::FrequencyMap::index`]).
        pub cells: u32,
        /// The current slot's first cell in `px_slots` (`slot · cells`) and first flag in
        /// `tile_flags` (`slot · tiles`).
        pub slot_base: u32,
        pub flag_base: u32,
        /// `2 · log2(tile_px)`: a cell's tile is `cell >> tile_cell_shift`.
        pub tile_cell_shift: u32,
        /// Events one invocation may walk ([`WALK_LIMIT`] on software adapters); past it the
        /// walk stops and flags `too_long`.
        pub walk_limit: u32,
    }
}

/// The detector's per-pixel state row: [`PixelState`](crate::detect::freq_map::PixelState),
/// field for field.
pub const PIXEL_STATE_FIELDS: [(&str, usize); 3] = [
    ("on", offset_of!(crate::detect::freq_map::PixelState, on)),
    ("hit", offset_of!(crate::detect::freq_map::PixelState, hit)),
    ("prev_flags", offset_of!(crate::detect::freq_map::PixelState, prev_flags)),
];

/// The job row the kernels read: [`JobDesc`], field for field.
pub const JOB_FIELDS: [(&str, usize); 8] = [
    ("x0", offset_of!(JobDesc, x0)),
    ("y0", offset_of!(JobDesc, y0)),
    ("width", offset_of!(JobDesc, width)),
    ("height", offset_of!(JobDesc, height)),
    ("event_offset", offset_of!(JobDesc, event_offset)),
    ("event_count", offset_of!(JobDesc, event_count)),
    ("map_offset", offset_of!(JobDesc, map_offset)),
    ("_pad", offset_of!(JobDesc, _pad)),
];

// Every struct the kernels read is a packed run of `u32`s, so the WGSL layout (4-byte fields,
// in order) is the Rust one; an event is `vec2<u32>(t, pixel)`.
const _: () = {
    assert!(size_of::<JobDesc>() == 4 * JOB_FIELDS.len());
    let mut i = 0;
    while i < JOB_FIELDS.len() {
        assert!(JOB_FIELDS[i].1 == 4 * i);
        i += 1;
    }
    assert!(size_of::<crate::detect::freq_map::PixelState>() == 4 * PIXEL_STATE_FIELDS.len());
    assert!(
        PIXEL_STATE_FIELDS[0].1 == 0
            && PIXEL_STATE_FIELDS[1].1 == 4
            && PIXEL_STATE_FIELDS[2].1 == 8
    );
    // A slot is `vec2(counts, sum)`.
    assert!(
        size_of::<crate::detect::freq_map::Slot>() == 8
            && offset_of!(crate::detect::freq_map::Slot, sum) == 4
    );
    assert!(size_of::<DetectParams>().is_multiple_of(16));
    // A kept event is `vec2<u32>(t, xy)`.
    assert!(
        size_of::<crate::rpm::KeptEvent>() == 8
            && offset_of!(crate::rpm::KeptEvent, t) == 0
            && offset_of!(crate::rpm::KeptEvent, xy) == 4
    );
    assert!(
        size_of::<JobEvent>() == 8
            && offset_of!(JobEvent, t) == 0
            && offset_of!(JobEvent, pixel) == 4
    );
    assert!(
        size_of::<Batch>().is_multiple_of(16)
            && size_of::<Pass>().is_multiple_of(16)
            && size_of::<SortTile>().is_multiple_of(16)
    );
    // One lane per digit in the sort and the select, 32 lanes per mask word.
    assert!(WG == 256 && WG.is_multiple_of(32));
    // `bindings::BindingTable` is indexed by binding number.
    let mut k = 0;
    while k < ALL_BINDINGS.len() {
        assert!((ALL_BINDINGS[k].number as usize) < ALL_BINDINGS.len());
        k += 1;
    }
};

/// How a kernel accesses a binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Uniform,
    Read,
    ReadWrite,
    /// Read-write, elements declared `atomic<…>`.
    Atomic,
}

/// One binding of group 0: its number, its WGSL name and its element type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Binding {
    pub number: u32,
    pub name: &'static str,
    /// The uniform's struct, or the storage array's element type.
    pub element: &'static str,
}

macro_rules! bindings {
    ($($(#[$m:meta])* $konst:ident = $n:literal $name:literal $el:literal;)*) => {
        $($(#[$m])* pub const $konst: Binding = Binding { number: $n, name: $name, element: $el };)*
        /// Every binding, by number.
        pub const ALL_BINDINGS: &[Binding] = &[$($konst),*];
    };
}

bindings! {
    BATCH = 0 "batch" "Batch";
    JOBS = 1 "jobs" "Job";
    /// The group's event slots, `vec2(t, local pixel << 1 | polarity)`; a gap's pixel word is
    /// [`GAP_PIXEL`].
    EVENTS = 2 "events" "vec2<u32>";
    /// `F` per map cell.
    FREQ = 3 "freq" "u32";
    PASS = 4 "pass_params" "Pass";
    /// `[start | end]` per map cell: `freq_map` counts into the second half, the scan turns
    /// the counts into starts and ends in `sorted`.
    OFFSETS = 5 "offsets" "u32";
    /// The events ordered by (job, cell, time): `vec2(t, index in job << 1 | polarity)`.
    SORTED = 6 "sorted" "vec2<u32>";
    /// Per job `[|A|, τ, |P|, ΣF]` of the percentile the stage uses.
    THR = 7 "thr" "vec4<u32>";
    HIST = 8 "hist" "u32";
    /// Rotor label per map cell ([`NO_ROTOR`] for none) and each job's first rotor histogram.
    LABELS = 9 "labels" "u32";
    ROTOR_BASE = 10 "rotor_base" "u32";
    /// Per job the refined intervals' count, then (after a scan) where the job's intervals
    /// start in `intervals_compact`.
    INTERVAL_COUNT = 11 "interval_count" "u32";
    /// The refined method's intervals, in the job's event region, `vec4(index of the closing
    /// OFF, c2, d2, local cell)`.
    INTERVALS = 12 "intervals" "vec4<u32>";
    /// Per job: 1 when a walk back went past `Batch::walk_limit` events.
    TOO_LONG = 13 "too_long" "u32";
    /// The sort's (local cell, slot) pairs: a pass reads one buffer and writes the other.
    PAIRS_IN = 14 "pairs_in" "vec2<u32>";
    PAIRS_OUT = 15 "pairs_out" "vec2<u32>";
    /// Per (job, digit, tile) counts of one sort pass, digit-major in each job; scanned in place.
    TILE_COUNTS = 16 "tile_counts" "u32";
    SORT_TILES = 23 "sort_tiles" "SortTile";
    /// The array a scan dispatch reads and writes, and its per-block sums.
    SCAN_DATA = 17 "scan_data" "u32";
    BLOCK_SUMS = 18 "block_sums" "u32";
    /// The threshold's work list: `vec2(job, first cell)` per workgroup, [`TILE`] cells each.
    CELL_TILES = 19 "cell_tiles" "vec2<u32>";
    SELECT_STATE = 20 "select_state" "u32";
    SELECT_HIST = 21 "select_hist" "u32";
    /// Per job `[|A|, τ, |P|, ΣF]` of the refined percentile, written by the select.
    THR_REFINED = 22 "thr_refined" "vec4<u32>";
    /// The refined intervals job after job, without the unused slots: what is read back.
    INTERVALS_COMPACT = 24 "intervals_compact" "vec4<u32>";
    /// The detector's frequency map: its step parameters, the per-pixel walk state, the ring
    /// of window slots `vec2(counts, sum)` (slot-major), per (slot, tile) a flag set by a
    /// recorded period, and the periods recorded as a 64-bit count `[low, high]`.
    DETECT = 25 "detect" "DetectParams";
    PX_STATE = 26 "px_state" "PixelState";
    PX_SLOTS = 27 "px_slots" "vec2<u32>";
    TILE_FLAGS = 28 "tile_flags" "u32";
    DETECT_PERIODS = 29 "detect_periods" "u32";
    /// The group's kept events for its ranged jobs, `vec2((t − base) << 1 | on, x | y << 16)`
    /// ([`crate::rpm::KeptEvent`]).
    KEPT = 30 "kept" "vec2<u32>";
    /// Per job, `vec2(first candidate in kept, t_lo − base)`, or `x` = [`HOST_TAKEN`].
    JOB_TAKES = 31 "job_takes" "vec2<u32>";
}

/// The bindings an entry point uses, and how.
pub type Uses = &'static [(Binding, Access)];

/// One entry point: its name and the bindings it uses (its bind group layout, in this order).
#[derive(Clone, Copy, Debug)]
pub struct EntryPoint {
    pub name: &'static str,
    pub uses: Uses,
}

/// The prelude of a stage whose entry points are `entries`: constants, structs, and the union
/// of the entries' bindings (an entry's layout holds only its own).
pub fn prelude(entries: &[EntryPoint]) -> String {
    // `common.wgsl`'s helpers read the batch and the job table, so every stage declares them.
    const COMMON_USES: EntryPoint =
        EntryPoint { name: "common.wgsl", uses: &[(BATCH, Access::Uniform), (JOBS, Access::Read)] };
    let entries: Vec<EntryPoint> = entries.iter().copied().chain([COMMON_USES]).collect();
    let mut s =
        String::from("// Generated from src/gpu/interface.rs: constants, structs and bindings.\n");
    for (name, value) in CONSTANTS {
        s.push_str(&format!("const {name}: u32 = {value}u;\n"));
    }
    let block = |name: &str, fields: &[(&str, usize)]| {
        let mut t = format!("struct {name} {{\n");
        for (f, _) in fields {
            t.push_str(&format!("    {f}: u32,\n"));
        }
        t.push_str("}\n");
        t
    };
    s.push_str(&block("Batch", Batch::FIELDS));
    s.push_str(&block("Pass", Pass::FIELDS));
    s.push_str(&block("Job", &JOB_FIELDS));
    s.push_str(&block("SortTile", SortTile::FIELDS));
    s.push_str(&block("DetectParams", DetectParams::FIELDS));
    s.push_str(&block("PixelState", &PIXEL_STATE_FIELDS));
    for (b, access) in union_of(&entries) {
        let decl = match access {
            Access::Uniform => format!("var<uniform> {}: {}", b.name, b.element),
            Access::Read => format!("var<storage, read> {}: array<{}>", b.name, b.element),
            Access::ReadWrite => {
                format!("var<storage, read_write> {}: array<{}>", b.name, b.element)
            }
            Access::Atomic => {
                format!("var<storage, read_write> {}: array<atomic<{}>>", b.name, b.element)
            }
        };
        s.push_str(&format!("@group(0) @binding({}) {decl};\n", b.number));
    }
    s
}

/// The bindings of `entries`, each once, by number. Two entries of one file must use a
/// binding the same way (the file declares it once).
pub fn union_of(entries: &[EntryPoint]) -> Vec<(Binding, Access)> {
    let mut all: Vec<(Binding, Access)> = Vec::new();
    for e in entries {
        for &(b, a) in e.uses {
            match all.iter().find(|(x, _)| x.number == b.number) {
                Some(&(_, seen)) => {
                    assert_eq!(seen, a, "{}: binding {} used two ways in one file", e.name, b.name)
                }
                None => all.push((b, a)),
            }
        }
    }
    all.sort_by_key(|(b, _)| b.number);
    all
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binding_numbers_and_names_are_unique() {
        for (i, a) in ALL_BINDINGS.iter().enumerate() {
            for b in &ALL_BINDINGS[i + 1..] {
                assert!(a.number != b.number && a.name != b.name, "{a:?} and {b:?}");
            }
        }
    }

    #[test]
    fn uniform_blocks_are_packed_u32_runs() {
        for fields in [Batch::FIELDS, Pass::FIELDS, SortTile::FIELDS, DetectParams::FIELDS] {
            for (i, (_, off)) in fields.iter().enumerate() {
                assert_eq!(*off, 4 * i);
            }
        }
        assert_eq!(size_of::<Batch>(), 4 * Batch::FIELDS.len());
        assert_eq!(size_of::<Pass>(), 4 * Pass::FIELDS.len());
    }
}
