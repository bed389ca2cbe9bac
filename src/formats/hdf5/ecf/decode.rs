//! The ECF decoder: every read and run length checked against `n` and the stream's length.

use super::{err, header, Coords, EcfError, Header, HEADER_BYTES};
use crate::events::EventBatch;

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
        return err(0, format!("stream holds {n} events, caller expected {}", out.t.len()));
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
        return err(pos, format!("{} trailing bytes after the last section", stream.len() - pos));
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
            format!("{what} section needs {len} bytes, only {} left", s.len().saturating_sub(pos)),
        ),
    }
}

/// Four 24-bit values from 3 little-endian u32 words (`g` holds at least 12 bytes).
#[inline(always)]
fn unpack24(g: &[u8]) -> [u32; 4] {
    let w0 = u32::from_le_bytes([g[0], g[1], g[2], g[3]]);
    let w1 = u32::from_le_bytes([g[4], g[5], g[6], g[7]]);
    let w2 = u32::from_le_bytes([g[8], g[9], g[10], g[11]]);
    [w0 >> 8, (w0 & 0xFF) | (w1 >> 16) << 8, (w1 & 0xFFFF) | (w2 >> 24) << 16, w2 & 0xFF_FFFF]
}

/// Four 12-bit values from 3 little-endian u16 words (`g` holds at least 6 bytes).
#[inline(always)]
fn unpack12(g: &[u8]) -> [u16; 4] {
    let w0 = u16::from_le_bytes([g[0], g[1]]);
    let w1 = u16::from_le_bytes([g[2], g[3]]);
    let w2 = u16::from_le_bytes([g[4], g[5]]);
    [w0 >> 4, (w0 & 0xF) | (w1 >> 8) << 4, (w1 & 0xFF) | (w2 >> 12) << 8, w2 & 0xFFF]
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
    for ((g, xg), pg) in sec.chunks_exact(6).zip(xs.chunks_exact_mut(4)).zip(ps.chunks_exact_mut(4))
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
fn decode_y_runs(s: &[u8], pos: usize, y: &mut [u16]) -> Result<usize, EcfError> {
    decode_runs::<u16, 2, 32>(s, pos, y, |w| w >> 5, ["y runs", "y run length", "y run"])
}

/// Section R: bytes `p << 7 | count`, count 127 meaning "next u16".
fn decode_p_runs(s: &[u8], pos: usize, p: &mut [u8]) -> Result<usize, EcfError> {
    decode_runs::<u8, 1, 128>(
        s,
        pos,
        p,
        |b| (b >> 7) as u8,
        ["polarity runs", "polarity run length", "polarity run"],
    )
}

/// A run-length section (Y, R): `W`-byte words `value << log2(FAST) | count`, count `FAST − 1`
/// meaning "next u16". `names`: the runs, a run length and a run, in errors.
#[inline(always)]
fn decode_runs<T: Copy, const W: usize, const FAST: usize>(
    s: &[u8],
    mut pos: usize,
    out: &mut [T],
    value: impl Fn(u16) -> T,
    names: [&str; 3],
) -> Result<usize, EcfError> {
    let n = out.len();
    let mut k = 0;
    // Fast path for runs < FAST − 1 away from the end: a fixed FAST-slot store, then advance
    // by count.
    while k + FAST <= n {
        let Some(w) = s.get(pos..pos + W) else { break };
        let w = if W == 2 { u16::from_le_bytes([w[0], w[1]]) } else { w[0] as u16 };
        let count = w as usize & (FAST - 1);
        if count == FAST - 1 {
            break;
        }
        out[k..k + FAST].copy_from_slice(&[value(w); FAST]);
        k += count;
        pos += W;
    }
    while k < n {
        let run_at = pos;
        let w = if W == 2 { u16_at(s, pos, names[0])? } else { byte_at(s, pos, names[0])? as u16 };
        pos += W;
        let count = match w as usize & (FAST - 1) {
            c if c == FAST - 1 => {
                let c = u16_at(s, pos, names[1])? as usize;
                pos += 2;
                c
            }
            c => c,
        };
        if count > n - k {
            return err(
                run_at,
                format!("{} of {count} passes the stream's {n} events (at event {k})", names[2]),
            );
        }
        out[k..k + count].fill(value(w));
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
