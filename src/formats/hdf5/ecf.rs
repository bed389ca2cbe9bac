//! ECF, Prophesee's event codec (HDF5 filter 36559): one stored chunk is one ECF stream of at
//! most 65 535 CD events. Layout and semantics: Prophesee's
//! reference codec (https://github.com/prophesee-ai/hdf5_ecf), with which the vendored HDF5 test files were written.
//!
//! The decoder checks every read and every run length against `n` and the stream's length:
//! a malformed stream is an [`EcfError`] with the byte offset inside the stream, never a panic,
//! never silently short, and never an allocation larger than `n` (≤ 65 535) events.
//! The encoder reproduces the reference encoder's choice of coordinate encoding and its lossy
//! treatment of timestamps that go backwards (clamped to the running maximum).

use crate::events::EventBatch;
use std::fmt;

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
    Err(EcfError {
        offset,
        msg: msg.into(),
    })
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
            format!(
                "stream of {} bytes is shorter than the 12-byte header",
                stream.len()
            ),
        );
    }
    let h = u32::from_le_bytes([stream[0], stream[1], stream[2], stream[3]]);
    let n = (h >> 2) as usize;
    if n > MAX_EVENTS {
        return err(
            0,
            format!("header claims {n} events, more than {MAX_EVENTS}"),
        );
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

/// Mutable output columns of exactly `n` events each.
pub struct OutColumns<'a> {
    pub t: &'a mut [i64],
    pub x: &'a mut [u16],
    pub y: &'a mut [u16],
    pub p: &'a mut [u8],
}

/// Grow `out` by `n` zeroed events and let `fill` write them; on error `out` is left as it was,
/// so a corrupt chunk never leaves half-decoded events behind.
pub fn append_with<T, E>(
    out: &mut EventBatch,
    n: usize,
    fill: impl FnOnce(OutColumns<'_>) -> Result<T, E>,
) -> Result<T, E> {
    let base = out.len();
    out.t.resize(base + n, 0);
    out.x.resize(base + n, 0);
    out.y.resize(base + n, 0);
    out.p.resize(base + n, 0);
    let res = fill(OutColumns {
        t: &mut out.t[base..],
        x: &mut out.x[base..],
        y: &mut out.y[base..],
        p: &mut out.p[base..],
    });
    if res.is_err() {
        out.truncate(base);
    }
    res
}

/// Decode a whole stream, appending its `n` events to `out`. Returns `n`.
pub fn decode(stream: &[u8], out: &mut EventBatch) -> Result<usize, EcfError> {
    let n = header(stream)?.n;
    append_with(out, n, |cols| decode_into(stream, cols))
}

/// Decode a stream into columns whose length must equal the header's `n` (see [`header`]);
/// a different length is an error. Returns `n`.
pub fn decode_into(stream: &[u8], out: OutColumns<'_>) -> Result<usize, EcfError> {
    let Header { n, coords, t0 } = header(stream)?;
    if out.t.len() != n || out.x.len() != n || out.y.len() != n || out.p.len() != n {
        return err(
            0,
            format!("stream holds {n} events, caller expected {}", out.t.len()),
        );
    }
    let mut pos = decode_times(stream, HEADER_BYTES, t0, out.t)?;
    match coords {
        Coords::Packed24 => pos = decode_p24(stream, pos, out.x, out.y, out.p)?,
        Coords::RowsPacked12 => {
            pos = decode_y_runs(stream, pos, out.y)?;
            pos = decode_p12(stream, pos, out.x, out.p)?;
        }
        Coords::RowsMasked => {
            pos = decode_y_runs(stream, pos, out.y)?;
            pos = decode_x_masks(stream, pos, out.x)?;
            pos = decode_p_runs(stream, pos, out.p)?;
        }
    }
    if pos != stream.len() {
        return err(
            pos,
            format!(
                "{} trailing bytes after the last section",
                stream.len() - pos
            ),
        );
    }
    Ok(n)
}

#[inline]
fn byte_at(s: &[u8], pos: usize, what: &str) -> Result<u8, EcfError> {
    match s.get(pos) {
        Some(&b) => Ok(b),
        None => err(pos, format!("stream ends inside the {what}")),
    }
}

#[inline]
fn u16_at(s: &[u8], pos: usize, what: &str) -> Result<u16, EcfError> {
    match s.get(pos..pos + 2) {
        Some(b) => Ok(u16::from_le_bytes([b[0], b[1]])),
        None => err(pos, format!("stream ends inside the {what}")),
    }
}

/// Section T. Returns the position after it.
fn decode_times(s: &[u8], mut pos: usize, t0: u64, t: &mut [i64]) -> Result<usize, EcfError> {
    let n = t.len();
    let mut cur = t0;
    let mut k = 0;
    // Fast path for short runs (count < 15) away from the end: store a fixed block of 16
    // (vector stores, no count-dependent loop); slots past the run are overwritten later.
    while k + 16 <= n {
        let Some(&b) = s.get(pos) else { break };
        let (hi, lo) = (b >> 4, b & 15);
        if hi == 15 || lo == 15 {
            time_step(s, &mut pos, &mut cur, t, &mut k)?;
            continue;
        }
        cur = cur.wrapping_add(hi as u64);
        t[k..k + 16].copy_from_slice(&[cur as i64; 16]);
        k += lo as usize;
        pos += 1;
    }
    while k < n {
        time_step(s, &mut pos, &mut cur, t, &mut k)?;
    }
    Ok(pos)
}

/// One element of section T, fully checked: a run byte (with its optional u16 count) or a
/// delta escape.
fn time_step(
    s: &[u8],
    pos: &mut usize,
    cur: &mut u64,
    t: &mut [i64],
    k: &mut usize,
) -> Result<(), EcfError> {
    let n = t.len();
    let b = byte_at(s, *pos, "timestamps")?;
    let (hi, lo) = (b >> 4, b & 15);
    if hi != 15 {
        let run_at = *pos;
        *pos += 1;
        *cur = cur.wrapping_add(hi as u64);
        let count = if lo == 15 {
            let c = u16_at(s, *pos, "timestamp run length")? as usize;
            *pos += 2;
            c
        } else {
            lo as usize
        };
        if count > n - *k {
            return err(
                run_at,
                format!(
                    "timestamp run of {count} passes the stream's {n} events (at event {})",
                    *k
                ),
            );
        }
        t[*k..*k + count].fill(*cur as i64);
        *k += count;
    } else {
        // Delta escape: nibbles least significant first, while the high nibble is 15; the byte
        // that ends it is the next run byte.
        let mut dt = lo as u64;
        let mut shift = 4u32;
        *pos += 1;
        loop {
            let b = byte_at(s, *pos, "timestamps")?;
            if b >> 4 != 15 {
                break;
            }
            if shift >= 64 {
                return err(*pos, "time delta escape longer than 16 nibbles");
            }
            dt |= ((b & 15) as u64) << shift;
            shift += 4;
            *pos += 1;
        }
        *cur = cur.wrapping_add(dt);
    }
    Ok(())
}

fn section<'a>(s: &'a [u8], pos: usize, len: usize, what: &str) -> Result<&'a [u8], EcfError> {
    match s.get(pos..pos.saturating_add(len)) {
        Some(sec) => Ok(sec),
        None => err(
            pos,
            format!(
                "{what} section needs {len} bytes, only {} left",
                s.len().saturating_sub(pos)
            ),
        ),
    }
}

/// Four 24-bit values from 3 little-endian u32 words (`g` holds at least 12 bytes).
#[inline(always)]
fn unpack24(g: &[u8]) -> [u32; 4] {
    let w0 = u32::from_le_bytes([g[0], g[1], g[2], g[3]]);
    let w1 = u32::from_le_bytes([g[4], g[5], g[6], g[7]]);
    let w2 = u32::from_le_bytes([g[8], g[9], g[10], g[11]]);
    [
        w0 >> 8,
        (w0 & 0xFF) | (w1 >> 16) << 8,
        (w1 & 0xFFFF) | (w2 >> 24) << 16,
        w2 & 0xFF_FFFF,
    ]
}

/// Four 12-bit values from 3 little-endian u16 words (`g` holds at least 6 bytes).
#[inline(always)]
fn unpack12(g: &[u8]) -> [u16; 4] {
    let w0 = u16::from_le_bytes([g[0], g[1]]);
    let w1 = u16::from_le_bytes([g[2], g[3]]);
    let w2 = u16::from_le_bytes([g[4], g[5]]);
    [
        w0 >> 4,
        (w0 & 0xF) | (w1 >> 8) << 4,
        (w1 & 0xFF) | (w2 >> 12) << 8,
        w2 & 0xFFF,
    ]
}

/// Section P24: y, x, p in 24 bits, 4 events per 3 little-endian u32 words.
fn decode_p24(
    s: &[u8],
    pos: usize,
    x: &mut [u16],
    y: &mut [u16],
    p: &mut [u8],
) -> Result<usize, EcfError> {
    let n = x.len();
    let groups = n.div_ceil(4);
    let sec = section(s, pos, groups * 12, "packed y/x/p")?;
    let full = n / 4;
    let (xs, ys, ps) = (&mut x[..full * 4], &mut y[..full * 4], &mut p[..full * 4]);
    for (((g, xg), yg), pg) in sec
        .chunks_exact(12)
        .zip(xs.chunks_exact_mut(4))
        .zip(ys.chunks_exact_mut(4))
        .zip(ps.chunks_exact_mut(4))
    {
        let v = unpack24(g);
        for j in 0..4 {
            yg[j] = ((v[j] >> 12) & 0x7FF) as u16;
            xg[j] = ((v[j] >> 1) & 0x7FF) as u16;
            pg[j] = (v[j] & 1) as u8;
        }
    }
    if full * 4 < n {
        let v = unpack24(&sec[full * 12..]);
        for j in 0..n - full * 4 {
            y[full * 4 + j] = ((v[j] >> 12) & 0x7FF) as u16;
            x[full * 4 + j] = ((v[j] >> 1) & 0x7FF) as u16;
            p[full * 4 + j] = (v[j] & 1) as u8;
        }
    }
    Ok(pos + groups * 12)
}

/// Section P12: x and p in 12 bits, 4 events per 3 little-endian u16 words.
fn decode_p12(s: &[u8], pos: usize, x: &mut [u16], p: &mut [u8]) -> Result<usize, EcfError> {
    let n = x.len();
    let groups = n.div_ceil(4);
    let sec = section(s, pos, groups * 6, "packed x/p")?;
    let full = n / 4;
    let (xs, ps) = (&mut x[..full * 4], &mut p[..full * 4]);
    for ((g, xg), pg) in sec
        .chunks_exact(6)
        .zip(xs.chunks_exact_mut(4))
        .zip(ps.chunks_exact_mut(4))
    {
        let v = unpack12(g);
        for j in 0..4 {
            xg[j] = v[j] >> 1;
            pg[j] = (v[j] & 1) as u8;
        }
    }
    if full * 4 < n {
        let v = unpack12(&sec[full * 6..]);
        for j in 0..n - full * 4 {
            x[full * 4 + j] = v[j] >> 1;
            p[full * 4 + j] = (v[j] & 1) as u8;
        }
    }
    Ok(pos + groups * 6)
}

/// Section Y: u16 words `y << 5 | count`, count 31 meaning "next u16".
fn decode_y_runs(s: &[u8], mut pos: usize, y: &mut [u16]) -> Result<usize, EcfError> {
    let n = y.len();
    let mut k = 0;
    // Fast path for runs < 31 away from the end: a fixed 32-slot store, then advance by count.
    while k + 32 <= n {
        let Some(w) = s.get(pos..pos + 2) else { break };
        let w = u16::from_le_bytes([w[0], w[1]]);
        let count = (w & 31) as usize;
        if count == 31 {
            break;
        }
        y[k..k + 32].copy_from_slice(&[w >> 5; 32]);
        k += count;
        pos += 2;
    }
    while k < n {
        let run_at = pos;
        let w = u16_at(s, pos, "y runs")?;
        pos += 2;
        let value = w >> 5;
        let count = match w & 31 {
            31 => {
                let c = u16_at(s, pos, "y run length")? as usize;
                pos += 2;
                c
            }
            c => c as usize,
        };
        if count > n - k {
            return err(
                run_at,
                format!("y run of {count} passes the stream's {n} events (at event {k})"),
            );
        }
        y[k..k + count].fill(value);
        k += count;
    }
    Ok(pos)
}

/// For each 5-bit x mask: the offsets of the values a word emits (0, then j + 1 for each set
/// bit 4 − j), padded with zeros to 8.
const MASK_OFFSETS: [[u16; 8]; 32] = {
    let mut table = [[0u16; 8]; 32];
    let mut m = 0;
    while m < 32 {
        let mut k = 1;
        let mut j = 0;
        while j < 5 {
            if m & (0x10 >> j) != 0 {
                table[m][k] = j as u16 + 1;
                k += 1;
            }
            j += 1;
        }
        m += 1;
    }
    table
};

/// Section X: u16 words `x << 5 | mask`; mask bit `4 − j` adds `x + j + 1`. The last word may
/// claim values past `n` (stale mask bits of the reference encoder): they are dropped.
fn decode_x_masks(s: &[u8], mut pos: usize, x: &mut [u16]) -> Result<usize, EcfError> {
    let n = x.len();
    let mut k = 0;
    // Away from the end: store base + the mask's 8 precomputed offsets, advance by the number
    // of values the word holds.
    while k + 8 <= n {
        let Some(w) = s.get(pos..pos + 2) else { break };
        let w = u16::from_le_bytes([w[0], w[1]]);
        pos += 2;
        let (base, m) = (w >> 5, (w & 31) as usize);
        let offs = &MASK_OFFSETS[m];
        let dst = &mut x[k..k + 8];
        for j in 0..8 {
            dst[j] = base + offs[j];
        }
        k += 1 + m.count_ones() as usize;
    }
    while k < n {
        let w = u16_at(s, pos, "x masks")?;
        pos += 2;
        let base = w >> 5;
        x[k] = base;
        k += 1;
        for j in 0..5u16 {
            if k < n && w & (0x10 >> j) != 0 {
                x[k] = base + j + 1;
                k += 1;
            }
        }
    }
    Ok(pos)
}

/// Section R: bytes `p << 7 | count`, count 127 meaning "next u16".
fn decode_p_runs(s: &[u8], mut pos: usize, p: &mut [u8]) -> Result<usize, EcfError> {
    let n = p.len();
    let mut k = 0;
    // Fast path for runs < 127 away from the end: a fixed 128-slot store.
    while k + 128 <= n {
        let Some(&b) = s.get(pos) else { break };
        let count = (b & 127) as usize;
        if count == 127 {
            break;
        }
        p[k..k + 128].copy_from_slice(&[b >> 7; 128]);
        k += count;
        pos += 1;
    }
    while k < n {
        let run_at = pos;
        let b = byte_at(s, pos, "polarity runs")?;
        pos += 1;
        let value = b >> 7;
        let count = match b & 127 {
            127 => {
                let c = u16_at(s, pos, "polarity run length")? as usize;
                pos += 2;
                c
            }
            c => c as usize,
        };
        if count > n - k {
            return err(
                run_at,
                format!("polarity run of {count} passes the stream's {n} events (at event {k})"),
            );
        }
        p[k..k + count].fill(value);
        k += count;
    }
    Ok(pos)
}

// ---------------------------------------------------------------------------------------------
// Encoder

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
    OutOfRange {
        index: usize,
        field: &'static str,
        value: i64,
    },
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
    let sample = if n < 16 {
        n
    } else {
        (0.25 * n as f64 + 0.5) as usize
    };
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
        let bad = |field, value: i64| EncodeError::OutOfRange {
            index: i,
            field,
            value,
        };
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
            return Err(EncodeError::NegativeTime {
                index: i,
                t: ev.t[i],
            });
        }
    }
    let coords = coords.unwrap_or_else(|| {
        if n == 0 {
            Coords::Packed24
        } else {
            choose_coords(ev)
        }
    });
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

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(rows: &[(i64, u16, u16, u8)]) -> EventBatch {
        rows.iter()
            .map(|&(t, x, y, p)| crate::events::Event { t, x, y, p })
            .collect()
    }

    #[test]
    fn each_encoding_round_trips_a_small_chunk() {
        let b = batch(&[
            (5, 1, 2, 1),
            (5, 2, 2, 0),
            (40, 3, 2, 1),
            (41, 2047, 2047, 0),
            (41, 0, 0, 1),
        ]);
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
