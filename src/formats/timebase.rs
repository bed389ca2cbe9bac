//! The time-base encoding the EVT writers share: a `HIGH`-bit TIME_HIGH counter of
//! `2^LOW` µs units that decoders unwrap when it goes back by at least half its range.
//!
//! Consequences for writers, enforced here: a forward step of more than half the range is
//! written as several TIME_HIGH words (so each decoder step is unambiguous); a backward step
//! must be shorter than half the range and must not cross a wrap (decoders cannot see a
//! backward wrap); times must be ≥ 0.

use crate::error::{Error, Result};
use std::path::Path;

#[derive(Clone, Debug)]
pub(crate) struct TimeEncoder {
    high_bits: u32,
    low_bits: u32,
    format: &'static str,
    started: bool,
    /// Absolute `t >> low_bits` of the last TIME_HIGH written.
    high: i64,
    last_t: i64,
}

impl TimeEncoder {
    pub fn new(high_bits: u32, low_bits: u32, format: &'static str) -> Self {
        TimeEncoder { high_bits, low_bits, format, started: false, high: 0, last_t: 0 }
    }

    /// Append to `highs` the TIME_HIGH payloads needed before an event at `t`, and return the
    /// low part of `t`. A first time within the first loop starts at its own TIME_HIGH; a
    /// later one starts from 0 and steps forward.
    pub fn set(&mut self, t: i64, highs: &mut Vec<u64>, path: &Path) -> Result<i64> {
        if t < 0 {
            return Err(Error::Runtime(format!(
                "{}: {} cannot encode negative time {t} µs",
                path.display(),
                self.format
            )));
        }
        let range = 1i64 << self.high_bits;
        let half = range / 2;
        let mask = (range - 1) as u64;
        let high = t >> self.low_bits;
        if !self.started {
            self.started = true;
            self.high = if high < range { high } else { 0 };
            highs.push(self.high as u64 & mask);
        }
        if high != self.high {
            if high < self.high
                && (self.high - high >= half
                    || (high >> self.high_bits) != (self.high >> self.high_bits))
            {
                return Err(Error::Runtime(format!(
                    "{}: {} cannot encode a time step back from {} to {t} µs",
                    path.display(),
                    self.format,
                    self.last_t
                )));
            }
            while high - self.high > half {
                self.high += half;
                highs.push(self.high as u64 & mask);
            }
            self.high = high;
            highs.push(high as u64 & mask);
        }
        self.last_t = t;
        Ok(t & ((1 << self.low_bits) - 1))
    }
}
