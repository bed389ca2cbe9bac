//! The ECF encoder: the reference encoder's choice of coordinate encoding and its clamping of
//! timestamps that go backwards.

use super::{Coords, MAX_COORD, MAX_EVENTS};
use crate::events::EventBatch;

/// A view of consecutive events as columns (all four the same length).
#[derive(Clone, Copy, Debug)]
pub struct EventSlice<'a> {
    pub t: &'a [i64],
    pub x: &'a [u16],
    pub y: &'a [u16],
    pub p: &'a [u8],
}

impl<'a> EventSlice<'a> {
    /// Events `range` of `batch`.
    pub fn of(batch: &'a EventBatch, range: std::ops::Range<usize>) -> Self {
        EventSlice {
            t: &batch.t[range.clone()],
            x: &batch.x[range.clone()],
            y: &batch.y[range.clone()],
            p: &batch.p[range],
        }
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// Events the codec cannot store.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error("{0} events in one ECF chunk, at most {MAX_EVENTS} fit")]
    TooMany(usize),
    #[error("event {index}: {field} = {value} does not fit ECF (x, y ≤ 2047, p ∈ {{0, 1}})")]
    OutOfRange { index: usize, field: &'static str, value: i64 },
    #[error("event {index}: negative timestamp {t} (ECF stores unsigned times)")]
    NegativeTime { index: usize, t: i64 },
    #[error("column lengths differ")]
    Ragged,
}

/// The reference encoder's choice: inspect the first quarter of the events (all of them when
/// fewer than 16). Packed24 unless more than 20 % of them repeat the previous y; else
/// RowsPacked12 unless more than 8 % of them extend an x run (x above the previous x and within
/// 5 of the run's base); else RowsMasked.
pub fn choose_coords(ev: &EventSlice<'_>) -> Coords {
    let n = ev.len();
    let sample = if n < 16 { n } else { (0.25 * n as f64 + 0.5) as usize };
    let rows = {
        let threshold = (sample as f64 * 0.20 + 0.5) as usize;
        let mut same = 0;
        let mut too_many = false;
        for i in 1..sample {
            if ev.y[i] == ev.y[i - 1] {
                same += 1;
                if same > threshold {
                    too_many = true;
                    break;
                }
            }
        }
        too_many
    };
    if !rows {
        return Coords::Packed24;
    }
    let threshold = (sample as f64 * 0.08 + 0.5) as usize;
    let mut extends = 0;
    let (mut base, mut prev) = (ev.x[0], ev.x[0]);
    for i in 1..sample {
        let xi = ev.x[i];
        if xi > prev && xi as u32 <= base as u32 + 5 {
            extends += 1;
            if extends > threshold {
                return Coords::RowsMasked;
            }
        } else {
            base = xi;
        }
        prev = xi;
    }
    Coords::RowsPacked12
}

/// Encode `ev` (at most [`MAX_EVENTS`]) as one ECF stream appended to `out`, with `coords` or
/// the reference's choice when `None`. Timestamps that go backwards are stored as the running
/// maximum (lossy, like the reference). Padding slots of packed groups are zero. Returns the
/// encoding used.
pub fn encode(
    ev: &EventSlice<'_>,
    coords: Option<Coords>,
    out: &mut Vec<u8>,
) -> Result<Coords, EncodeError> {
    let n = ev.len();
    if ev.x.len() != n || ev.y.len() != n || ev.p.len() != n {
        return Err(EncodeError::Ragged);
    }
    if n > MAX_EVENTS {
        return Err(EncodeError::TooMany(n));
    }
    for i in 0..n {
        let bad = |field, value: i64| EncodeError::OutOfRange { index: i, field, value };
        if ev.x[i] > MAX_COORD {
            return Err(bad("x", ev.x[i] as i64));
        }
        if ev.y[i] > MAX_COORD {
            return Err(bad("y", ev.y[i] as i64));
        }
        if ev.p[i] > 1 {
            return Err(bad("p", ev.p[i] as i64));
        }
        if ev.t[i] < 0 {
            return Err(EncodeError::NegativeTime { index: i, t: ev.t[i] });
        }
    }
    let coords =
        coords.unwrap_or_else(|| if n == 0 { Coords::Packed24 } else { choose_coords(ev) });
    out.extend_from_slice(&((n as u32) << 2 | coords.header_bits()).to_le_bytes());
    encode_times(ev.t, out);
    match coords {
        Coords::Packed24 => encode_p24(ev, out),
        Coords::RowsPacked12 => {
            encode_y_runs(ev.y, out);
            encode_p12(ev, out);
        }
        Coords::RowsMasked => {
            encode_y_runs(ev.y, out);
            encode_x_masks(ev.x, out);
            encode_p_runs(ev.p, out);
        }
    }
    Ok(coords)
}

/// Length of the run of values equal to `v` starting at `i`.
fn run_len<T: PartialEq + Copy>(s: &[T], i: usize, v: T) -> usize {
    s[i..].iter().take_while(|&&e| e == v).count()
}

fn encode_times(t: &[i64], out: &mut Vec<u8>) {
    let t0 = t.first().map_or(0, |&v| v as u64);
    out.extend_from_slice(&t0.to_le_bytes());
    let mut cur = t0;
    let mut i = 0;
    while i < t.len() {
        let ti = t[i] as u64;
        let mut step = 0u8;
        if ti >= cur {
            let dt = ti - cur;
            if dt >= 15 {
                let mut d = dt;
                while d > 0 {
                    out.push(0xF0 | (d & 15) as u8);
                    d >>= 4;
                }
            } else {
                step = dt as u8;
            }
            cur = ti;
        }
        // Event i takes `cur` (clamped when it went backwards); later events equal to `cur`
        // join its run.
        let count = 1 + run_len(&t[i + 1..], 0, cur as i64);
        if count >= 15 {
            out.push(step << 4 | 15);
            out.extend_from_slice(&(count as u16).to_le_bytes());
        } else {
            out.push(step << 4 | count as u8);
        }
        i += count;
    }
}

fn encode_y_runs(y: &[u16], out: &mut Vec<u8>) {
    let mut i = 0;
    while i < y.len() {
        let c = run_len(y, i, y[i]);
        if c >= 31 {
            out.extend_from_slice(&(y[i] << 5 | 31).to_le_bytes());
            out.extend_from_slice(&(c as u16).to_le_bytes());
        } else {
            out.extend_from_slice(&(y[i] << 5 | c as u16).to_le_bytes());
        }
        i += c;
    }
}

fn encode_p_runs(p: &[u8], out: &mut Vec<u8>) {
    let mut i = 0;
    while i < p.len() {
        let c = run_len(p, i, p[i]);
        if c >= 127 {
            out.push(p[i] << 7 | 127);
            out.extend_from_slice(&(c as u16).to_le_bytes());
        } else {
            out.push(p[i] << 7 | c as u8);
        }
        i += c;
    }
}

fn encode_x_masks(x: &[u16], out: &mut Vec<u8>) {
    let mut i = 0;
    while i < x.len() {
        let base = x[i];
        i += 1;
        let mut w = base << 5;
        for j in 0..5u16 {
            if i < x.len() && x[i] == base + j + 1 {
                w |= 0x10 >> j;
                i += 1;
            }
        }
        out.extend_from_slice(&w.to_le_bytes());
    }
}

fn encode_p12(ev: &EventSlice<'_>, out: &mut Vec<u8>) {
    for g in (0..ev.len()).step_by(4) {
        let v = |j: usize| -> u16 {
            let i = g + j;
            if i < ev.len() {
                ev.x[i] << 1 | ev.p[i] as u16
            } else {
                0
            }
        };
        let (v0, v1, v2, v3) = (v(0), v(1), v(2), v(3));
        out.extend_from_slice(&(v0 << 4 | (v1 & 0xF)).to_le_bytes());
        out.extend_from_slice(&((v1 >> 4) << 8 | (v2 & 0xFF)).to_le_bytes());
        out.extend_from_slice(&((v2 >> 8) << 12 | (v3 & 0xFFF)).to_le_bytes());
    }
}

fn encode_p24(ev: &EventSlice<'_>, out: &mut Vec<u8>) {
    for g in (0..ev.len()).step_by(4) {
        let v = |j: usize| -> u32 {
            let i = g + j;
            if i < ev.len() {
                (ev.y[i] as u32) << 12 | (ev.x[i] as u32) << 1 | ev.p[i] as u32
            } else {
                0
            }
        };
        let (v0, v1, v2, v3) = (v(0), v(1), v(2), v(3));
        out.extend_from_slice(&(v0 << 8 | (v1 & 0xFF)).to_le_bytes());
        out.extend_from_slice(&((v1 >> 8) << 16 | (v2 & 0xFFFF)).to_le_bytes());
        out.extend_from_slice(&((v2 >> 16) << 24 | (v3 & 0xFF_FFFF)).to_le_bytes());
    }
}
