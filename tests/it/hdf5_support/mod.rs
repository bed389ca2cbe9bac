//! Helpers shared by the hdf5_* tests: ground-truth `events.bin` parsing and fixture lists.

use rotorcast::events::{Event, EventBatch};
use std::path::Path;

/// Parse a ground-truth file: N records of 14 bytes `x:u16, y:u16, p:i16, t:i64` (LE).
pub fn read_truth(path: &Path) -> EventBatch {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(bytes.len() % 14, 0, "{}: not a multiple of 14 bytes", path.display());
    bytes
        .chunks_exact(14)
        .map(|r| {
            let p = i16::from_le_bytes([r[4], r[5]]);
            assert!(p == 0 || p == 1, "truth polarity {p}");
            Event {
                x: u16::from_le_bytes([r[0], r[1]]),
                y: u16::from_le_bytes([r[2], r[3]]),
                p: p as u8,
                t: i64::from_le_bytes(r[6..14].try_into().unwrap()),
            }
        })
        .collect()
}

/// Index of the first differing event, for readable failures on million-event comparisons.
pub fn assert_same_events(got: &EventBatch, want: &EventBatch, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: event count");
    if let Some(i) = (0..got.len()).find(|&i| got.get(i) != want.get(i)) {
        panic!("{what}: event {i} differs: got {:?}, want {:?}", got.get(i), want.get(i));
    }
}

/// Names of the ECF vectors (file stems under `ecf_vectors/`).
pub const VECTORS: [&str; 12] = [
    "v00_zero_events",
    "v01_one_event",
    "v02_three_events",
    "v03_ys_xs_ps_packed_limits",
    "v04_xs_ps_packed_rows",
    "v05_masked_lines",
    "v06_max_65535_events",
    "v07_huge_deltas",
    "v08_large_t0",
    "v09_unsorted_ts_lossy",
    "v10_all_same_event",
    "v11_stale_mask_bits",
];
