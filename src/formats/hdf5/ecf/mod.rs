//! ECF, Prophesee's event codec (HDF5 filter 36559): one stored chunk is one ECF stream of at
//! most 65 535 CD events. Layout and semantics: Prophesee's
//! reference codec (https://github.com/prophesee-ai/hdf5_ecf), with which the vendored HDF5 test files were written.
//!
//! The decoder checks every read and every run length against `n` and the stream's length:
//! a malformed stream is an [`EcfError`] with the byte offset inside the stream, never a panic,
//! never silently short, and never an allocation larger than `n` (≤ 65 535) events.
//! The encoder reproduces the reference encoder's choice of coordinate encoding and its lossy
//! treatment of timestamps that go backwards (clamped to the running maximum).
//!
//! This file holds what both sides share (limits, the coordinate encodings, the header, the
//! error); [`decode`] and [`encode`] are the two directions.

use std::fmt;

mod decode;
mod encode;

pub use decode::{append_with, decode, decode_into, OutColumns};
pub use encode::{choose_coords, encode, EncodeError, EventSlice};

/// Most events one ECF stream can hold (the header's 30-bit `n` is capped by the codec).
pub const MAX_EVENTS: usize = 65_535;
/// Largest x or y the codec stores (11 bits).
pub const MAX_COORD: u16 = 2047;
/// Header (4) + t0 (8): the smallest valid stream, for `n = 0`.
pub const HEADER_BYTES: usize = 12;
/// An upper bound on the size of a valid stream of `MAX_EVENTS` events: per event at most
/// 17 timestamp bytes (a 16-nibble escape and a run byte), 4 coordinate-run bytes, 2 x-mask
/// bytes and 3 polarity-run bytes. Used to reject forged stored-chunk sizes before reading.
pub const MAX_STREAM_BYTES: usize = HEADER_BYTES + MAX_EVENTS * (17 + 4 + 2 + 3) + 12;

/// How a stream stores the coordinates (header bits F1, F0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Coords {
    /// F1: y, x and p packed into 24 bits per event (section P24). Best for scattered events.
    Packed24,
    /// F0: y runs, then x and p packed into 12 bits per event (sections Y, P12).
    RowsPacked12,
    /// Neither: y runs, x base+mask words, polarity runs (sections Y, X, R). Best for lines.
    RowsMasked,
}

impl Coords {
    pub const ALL: [Coords; 3] = [Coords::Packed24, Coords::RowsPacked12, Coords::RowsMasked];

    /// The manifest's name for this variant (`fixtures/hdf5/ecf_vectors/manifest.json`).
    pub fn name(self) -> &'static str {
        match self {
            Coords::Packed24 => "ys_xs_ps_packed",
            Coords::RowsPacked12 => "xs_ps_packed",
            Coords::RowsMasked => "masked_xs+rle_ps",
        }
    }

    fn header_bits(self) -> u32 {
        match self {
            Coords::Packed24 => 0b10,
            Coords::RowsPacked12 => 0b01,
            Coords::RowsMasked => 0b00,
        }
    }
}

/// A malformed ECF stream: what is wrong and where (byte offset from the stream's start).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EcfError {
    pub offset: usize,
    pub msg: String,
}

impl fmt::Display for EcfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at stream byte {}: {}", self.offset, self.msg)
    }
}

impl std::error::Error for EcfError {}

fn err<T>(offset: usize, msg: impl Into<String>) -> Result<T, EcfError> {
    Err(EcfError { offset, msg: msg.into() })
}

/// The header of a stream: event count and coordinate encoding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    pub n: usize,
    pub coords: Coords,
    pub t0: u64,
}

/// Parse the 12-byte header (count, encoding flags, first timestamp).
pub fn header(stream: &[u8]) -> Result<Header, EcfError> {
    if stream.len() < HEADER_BYTES {
        return err(
            0,
            format!("stream of {} bytes is shorter than the 12-byte header", stream.len()),
        );
    }
    let h = u32::from_le_bytes([stream[0], stream[1], stream[2], stream[3]]);
    let n = (h >> 2) as usize;
    if n > MAX_EVENTS {
        return err(0, format!("header claims {n} events, more than {MAX_EVENTS}"));
    }
    // F1 is tested first, as the reference decoder does.
    let coords = if h & 0b10 != 0 {
        Coords::Packed24
    } else if h & 0b01 != 0 {
        Coords::RowsPacked12
    } else {
        Coords::RowsMasked
    };
    let t0 = u64::from_le_bytes(stream[4..12].try_into().unwrap_or([0; 8]));
    Ok(Header { n, coords, t0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::EventBatch;

    fn batch(rows: &[(i64, u16, u16, u8)]) -> EventBatch {
        rows.iter().map(|&(t, x, y, p)| crate::events::Event { t, x, y, p }).collect()
    }

    #[test]
    fn each_encoding_round_trips_a_small_chunk() {
        let b =
            batch(&[(5, 1, 2, 1), (5, 2, 2, 0), (40, 3, 2, 1), (41, 2047, 2047, 0), (41, 0, 0, 1)]);
        for c in Coords::ALL {
            let mut s = vec![];
            encode(&EventSlice::of(&b, 0..b.len()), Some(c), &mut s).unwrap();
            assert_eq!(header(&s).unwrap().coords, c);
            let mut out = EventBatch::default();
            assert_eq!(decode(&s, &mut out).unwrap(), 5);
            assert_eq!(out, b, "{c:?}");
        }
    }

    #[test]
    fn truncated_and_overlong_streams_are_errors_with_offsets() {
        let b = batch(&[(5, 1, 2, 1), (9, 2, 2, 0)]);
        let mut s = vec![];
        encode(&EventSlice::of(&b, 0..2), Some(Coords::RowsMasked), &mut s).unwrap();
        for cut in 0..s.len() {
            let e = decode(&s[..cut], &mut EventBatch::default()).unwrap_err();
            assert!(e.offset <= cut, "{e} for cut {cut}");
        }
        s.push(0);
        let e = decode(&s, &mut EventBatch::default()).unwrap_err();
        assert_eq!(e.offset, s.len() - 1);
    }

    #[test]
    fn a_forged_count_above_the_codec_limit_is_rejected_before_allocating() {
        let mut s = ((MAX_EVENTS as u32 + 1) << 2).to_le_bytes().to_vec();
        s.extend_from_slice(&[0; 8]);
        let mut out = EventBatch::default();
        assert!(decode(&s, &mut out).is_err());
        assert_eq!(out.t.capacity(), 0);
    }
}
