//! What a damage check found in a stream of events: the counts of each sign, where the first
//! one is, and whether the file ends inside a word (the checks themselves are
//! `formats::validate`, which wraps a decoder; every source can report what it saw).

use std::path::Path;

/// Longest step back that is not damage: two TIME_HIGH periods (2 × 4 096 µs) plus margin,
/// well above Gen4.1's few-µs TIME_LOW steps.
pub const BACK_TOLERANCE_US: i64 = 10_000;
/// Undefined words tolerated per decoded event (1 per 100; every clean fixture has none).
pub const INVALID_PER_EVENT: f64 = 0.01;
/// Undefined words tolerated regardless of the event count (e.g. a short padding run).
pub const INVALID_SLACK: u64 = 64;
/// Where a file ends inside a word, record or chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Truncation {
    /// Byte offset of the first byte of the incomplete word, record or chunk.
    pub offset: u64,
    /// What is incomplete (`a 2-byte word`, `an 8-byte record`, `an ECF chunk`).
    pub unit: &'static str,
    /// Bytes of it present in the file.
    pub stray_bytes: u64,
}

/// `1 stray byte`, `2 stray bytes`.
pub fn plural(n: u64, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// What a damage check (`formats::validate::Validated`) saw in the events it handed out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DamageReport {
    /// Events handed out.
    pub events: u64,
    pub time_jumps: u64,
    pub time_reversals: u64,
    pub out_of_sensor: u64,
    /// Words of types the format does not define (`DecodeStats::invalid_words`).
    pub invalid_words: u64,
    /// Byte range of the first damaged block, `[start, end)` (not for HDF5, which has no word
    /// stream: see `first_event`).
    pub first_bytes: Option<(u64, u64)>,
    /// Index of the first event of the first damaged block, or of the first event out of
    /// time order when a time sign came first.
    pub first_event: Option<u64>,
    /// For a time sign in a word stream: its byte offset estimated from the event's position
    /// in the block (bytes per event are nearly constant within a block).
    pub first_byte_near: Option<u64>,
    /// The file ends inside a word, record or chunk (`None` when it ends cleanly).
    pub truncated: Option<Truncation>,
}

impl DamageReport {
    /// Undefined words beyond what clean recordings show.
    fn invalid_excess(&self) -> bool {
        self.invalid_words > INVALID_SLACK + (self.events as f64 * INVALID_PER_EVENT) as u64
    }

    /// Signs in the decoded data itself (not the file's end).
    fn has_signs(&self) -> bool {
        self.time_jumps > 0
            || self.time_reversals > 0
            || self.out_of_sensor > 0
            || self.invalid_excess()
    }

    /// True when the data shows a sign of damage or the file is truncated (module docs).
    pub fn is_damaged(&self) -> bool {
        self.has_signs() || self.truncated.is_some()
    }

    /// Byte offset of the first damage: the first damaged block, else the cut.
    pub fn first_offset(&self) -> Option<u64> {
        match (self.has_signs(), self.first_bytes, self.truncated) {
            (true, Some((a, _)), _) => Some(a),
            (_, _, Some(t)) => Some(t.offset),
            _ => None,
        }
    }

    /// `first sign in bytes A..B; J time jumps, …` and/or `file ends inside a 2-byte word at
    /// byte N (1 stray byte; truncated file?)`.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if self.has_signs() {
            parts.push(self.describe_signs());
        }
        if let Some(t) = self.truncated {
            let cut = match t.stray_bytes {
                // An HDF5 chunk may lie wholly past the end.
                0 => format!("file ends before {} at byte {} (truncated file?)", t.unit, t.offset),
                n => format!(
                    "file ends inside {} at byte {} ({}; truncated file?)",
                    t.unit,
                    t.offset,
                    plural(n, "stray byte", "stray bytes")
                ),
            };
            parts.push(format!("{cut}, after {}", plural(self.events, "event", "events")));
        }
        parts.join("; ")
    }

    fn describe_signs(&self) -> String {
        let at = match (self.first_bytes, self.first_event) {
            (Some((a, b)), Some(e)) if self.first_byte_near.is_some() => format!(
                "first sign in bytes {a}..{b} (near byte {}, event {e})",
                self.first_byte_near.unwrap_or(a)
            ),
            (Some((a, b)), _) => format!("first sign in bytes {a}..{b}"),
            (None, Some(e)) => format!("first sign at event {e}"),
            (None, None) => "first sign at the end of the stream".into(),
        };
        format!(
            "{at}; {}, {} > {} µs, {} outside the sensor, {}, in {}",
            plural(self.time_jumps, "time jump", "time jumps"),
            plural(self.time_reversals, "step back", "steps back"),
            BACK_TOLERANCE_US,
            plural(self.out_of_sensor, "event", "events"),
            plural(self.invalid_words, "undefined word", "undefined words"),
            plural(self.events, "event", "events")
        )
    }

    /// The text of the one warning a command prints for a damaged file (the printer adds the
    /// `rotorcast: warning: ` prefix, once).
    pub fn warning(&self, path: &Path) -> String {
        format!(
            "{}: data looks damaged ({}); results from it may be wrong (--strict makes this an error)",
            path.display(),
            self.describe()
        )
    }
}
