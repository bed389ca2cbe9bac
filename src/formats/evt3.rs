//! Prophesee EVT 3.0: 16-bit little-endian words, stateful (FORMATS.md).
//!
//! Decoder behaviour, as OpenEB's HAL decoder: everything before the first TIME_HIGH is
//! skipped; every TIME_HIGH sets the time to `high << 12` (low part 0) until the next TIME_LOW;
//! the 24-bit time base wraps when TIME_HIGH goes back by at least 2048; a TIME_LOW decrease is
//! never a wrap (Gen4.1 streams step back a few µs and the times are kept as encoded). Events
//! with ADDR_Y ≥ height or x ≥ width are dropped and counted (`out_of_sensor`). OTHERS,
//! CONTINUED and unknown word types (Lucid's 0x9999 padding) are ignored and counted
//! (`unknown_words`). The default time shift subtracts `(first_TIME_HIGH − 1) << 12`, or
//! nothing when the first TIME_HIGH is 0.

use super::stream::{Columns, WordDecoder};
use super::timebase::TimeEncoder;
use super::TimeShift;
use crate::error::{Error, Result};
use crate::events::{DecodeStats, EventBatch, EventSink, Geometry, Trigger};
use std::io::Write;
use std::path::{Path, PathBuf};

const ADDR_Y: u16 = 0x0;
const ADDR_X: u16 = 0x2;
const VECT_BASE_X: u16 = 0x3;
const VECT_12: u16 = 0x4;
const VECT_8: u16 = 0x5;
const TIME_LOW: u16 = 0x6;
const CONTINUED_4: u16 = 0x7;
const TIME_HIGH: u16 = 0x8;
const EXT_TRIGGER: u16 = 0xA;
const OTHERS: u16 = 0xE;
const CONTINUED_12: u16 = 0xF;

/// A TIME_HIGH that goes back by at least this much (in 4096 µs steps) is a wrap.
const WRAP_THRESHOLD: u32 = 2048;

/// EVT 3.0 decoder state (clonable: a clone at a word boundary is a seek checkpoint).
#[derive(Clone, Debug)]
pub struct Evt3Decoder {
    width: u32,
    height: u32,
    shift_mode: TimeShift,
    started: bool,
    shift: i64,
    high: u32,
    loops: i64,
    /// Time of the current TIME_HIGH with low part 0, shifted.
    base: i64,
    /// Current event time, shifted.
    t: i64,
    y: u16,
    y_valid: bool,
    vbase: u32,
    vp: u8,
}

impl Evt3Decoder {
    pub fn new(geometry: Geometry, shift: TimeShift) -> Self {
        Evt3Decoder {
            width: geometry.width,
            height: geometry.height,
            shift_mode: shift,
            started: false,
            shift: 0,
            high: 0,
            loops: 0,
            base: 0,
            t: 0,
            y: 0,
            y_valid: false,
            vbase: 0,
            vp: 0,
        }
    }

    #[inline(always)]
    fn time_high(&mut self, high: u32, stats: &mut DecodeStats) {
        if !self.started {
            self.started = true;
            self.shift = match self.shift_mode {
                TimeShift::None => 0,
                TimeShift::Default => {
                    if high == 0 {
                        0
                    } else {
                        ((high as i64) - 1) << 12
                    }
                }
                TimeShift::Fixed(s) => s,
            };
        } else if high < self.high && self.high - high >= WRAP_THRESHOLD {
            self.loops += 1 << 24;
            stats.time_wraps += 1;
        }
        self.high = high;
        self.base = self.loops + ((high as i64) << 12) - self.shift;
        self.t = self.base;
    }

    /// Emit events for the set bits of a vector mask at `vbase`, then advance it.
    #[inline(always)]
    fn vector(&mut self, mask: u32, bits: u32, out: &mut Columns, stats: &mut DecodeStats) {
        let base = self.vbase;
        self.vbase = base + bits;
        if mask == 0 {
            return;
        }
        if self.y_valid && base + bits <= self.width {
            let mut m = mask;
            while m != 0 {
                let i = m.trailing_zeros();
                out.push(self.t, (base + i) as u16, self.y, self.vp);
                m &= m - 1;
            }
        } else {
            let mut m = mask;
            while m != 0 {
                let i = m.trailing_zeros();
                let x = base + i;
                if self.y_valid && x < self.width {
                    out.push(self.t, x as u16, self.y, self.vp);
                } else {
                    stats.out_of_sensor += 1;
                }
                m &= m - 1;
            }
        }
    }
}

impl WordDecoder for Evt3Decoder {
    const WORD: usize = 2;
    const MAX_PER_WORD: usize = 12;

    fn decode(
        &mut self,
        data: &[u8],
        out: &mut EventBatch,
        limit: usize,
        triggers: &mut Vec<Trigger>,
        stats: &mut DecodeStats,
    ) -> usize {
        let mut words = data.chunks_exact(2);
        let mut used = 0usize;
        if !self.started {
            for w in words.by_ref() {
                used += 2;
                let w = u16::from_le_bytes([w[0], w[1]]);
                if w >> 12 == TIME_HIGH {
                    self.time_high((w & 0xFFF) as u32, stats);
                    break;
                }
            }
            if !self.started {
                return used;
            }
        }
        let mut cols = Columns::new(out, limit);
        for w in words {
            if !cols.room(Self::MAX_PER_WORD) {
                break;
            }
            used += 2;
            let w = u16::from_le_bytes([w[0], w[1]]);
            match w >> 12 {
                ADDR_Y => {
                    self.y = w & 0x7FF;
                    self.y_valid = (self.y as u32) < self.height;
                }
                ADDR_X => {
                    let x = w & 0x7FF;
                    if self.y_valid && (x as u32) < self.width {
                        cols.push(self.t, x, self.y, ((w >> 11) & 1) as u8);
                    } else {
                        stats.out_of_sensor += 1;
                    }
                }
                VECT_BASE_X => {
                    self.vbase = (w & 0x7FF) as u32;
                    self.vp = ((w >> 11) & 1) as u8;
                }
                VECT_12 => self.vector((w & 0xFFF) as u32, 12, &mut cols, stats),
                VECT_8 => self.vector((w & 0xFF) as u32, 8, &mut cols, stats),
                TIME_LOW => self.t = self.base + (w & 0xFFF) as i64,
                TIME_HIGH => self.time_high((w & 0xFFF) as u32, stats),
                EXT_TRIGGER => triggers.push(Trigger {
                    t: self.t,
                    id: ((w >> 8) & 0xF) as u8,
                    value: (w & 1) as u8,
                }),
                OTHERS | CONTINUED_4 | CONTINUED_12 => stats.unknown_words += 1,
                _ => stats.unknown_words += 1,
            }
        }
        used
    }
}

/// Writes EVT 3.0: a header (`% format EVT3;height=H;width=W`, `% geometry`, `% end`) and
/// words. Events sharing time, row and polarity with increasing x are written as vectors
/// (VECT_BASE_X, VECT_12, VECT_8) the way cameras do; others as ADDR_X.
///
/// Times must be ≥ 0. They may step back by less than 2048·4096 µs (≈ 8.4 s) as long as the
/// step does not cross a 16.777216 s wrap (the decoder cannot tell a backward wrap); forward
/// jumps of any size are written with intermediate TIME_HIGH words. A first time below 2²⁴ µs
/// starts at its own TIME_HIGH (as a camera would; the default decode shift then subtracts
/// `(high − 1)·4096`); a later first time starts from TIME_HIGH 0. Triggers given to
/// `write_triggers` are written before the first event at or after their time.
pub struct Evt3Writer<W: Write> {
    w: W,
    path: PathBuf,
    geometry: Geometry,
    buf: Vec<u8>,
    time: TimeEncoder,
    highs: Vec<u64>,
    /// Low part as the decoder currently has it.
    low: i64,
    y: Option<u16>,
    /// Vector base x and polarity as the decoder will see them.
    vbase: Option<(u32, u8)>,
    pending: Vec<Trigger>,
}

impl<W: Write> Evt3Writer<W> {
    /// Writes the header immediately. Geometry must fit EVT3's 11-bit addresses (≤ 2048).
    pub fn new(w: W, geometry: Geometry) -> Result<Self> {
        Self::with_path(w, geometry, Path::new("<memory>"))
    }

    /// As `new`, naming `path` in errors.
    pub fn with_path(w: W, geometry: Geometry, path: &Path) -> Result<Self> {
        super::evt2::check_geometry(geometry, path, "EVT3")?;
        let mut me = Evt3Writer {
            w,
            path: path.to_path_buf(),
            geometry,
            buf: Vec::with_capacity(1 << 16),
            time: TimeEncoder::new(12, 12, "EVT3"),
            highs: Vec::new(),
            low: 0,
            y: None,
            vbase: None,
            pending: Vec::new(),
        };
        let header = format!(
            "% evt 3.0\n% format EVT3;height={h};width={w}\n% geometry {w}x{h}\n% end\n",
            w = geometry.width,
            h = geometry.height
        );
        me.buf.extend_from_slice(header.as_bytes());
        Ok(me)
    }

    #[inline]
    fn word(&mut self, ty: u16, payload: u16) {
        self.buf
            .extend_from_slice(&((ty << 12) | (payload & 0xFFF)).to_le_bytes());
    }

    fn flush_buf(&mut self) -> Result<()> {
        self.w
            .write_all(&self.buf)
            .map_err(|e| Error::write(&self.path, e))?;
        self.buf.clear();
        Ok(())
    }

    fn set_time(&mut self, t: i64) -> Result<()> {
        let mut highs = std::mem::take(&mut self.highs);
        highs.clear();
        let low = self.time.set(t, &mut highs, &self.path)?;
        if !highs.is_empty() {
            // The decoder restarts the low part at 0 on every TIME_HIGH.
            self.low = 0;
        }
        for &h in &highs {
            self.word(TIME_HIGH, h as u16);
        }
        self.highs = highs;
        if low != self.low {
            self.word(TIME_LOW, low as u16);
            self.low = low;
        }
        Ok(())
    }

    fn flush_triggers_until(&mut self, t: i64) -> Result<()> {
        let n = self.pending.partition_point(|tr| tr.t <= t);
        let due: Vec<Trigger> = self.pending.drain(..n).collect();
        for tr in due {
            self.set_time(tr.t)?;
            self.word(EXT_TRIGGER, (((tr.id & 0xF) as u16) << 8) | (tr.value & 1) as u16);
        }
        Ok(())
    }

    fn check_pixel(&self, x: u16, y: u16) -> Result<()> {
        super::evt2::check_pixel(self.geometry, x, y, &self.path)
    }

    /// Encode a batch of events.
    pub fn write(&mut self, b: &EventBatch) -> Result<()> {
        let n = b.len();
        let mut i = 0;
        while i < n {
            let (t, y, p) = (b.t[i], b.y[i], b.p[i] & 1);
            if !self.pending.is_empty() {
                self.flush_triggers_until(t)?;
            }
            self.set_time(t)?;
            self.check_pixel(b.x[i], y)?;
            if self.y != Some(y) {
                self.word(ADDR_Y, y);
                self.y = Some(y);
            }
            // The run of events with this time, row and polarity and strictly increasing x.
            let mut j = i + 1;
            while j < n && b.t[j] == t && b.y[j] == y && (b.p[j] & 1) == p && b.x[j] > b.x[j - 1] {
                self.check_pixel(b.x[j], y)?;
                j += 1;
            }
            while i < j {
                let x = b.x[i] as u32;
                // Events of the run in the 12-pixel window starting at x (or at the vector base).
                let base = match self.vbase {
                    Some((vb, vp)) if vp == p && x >= vb && x < vb + 12 => vb,
                    _ => x,
                };
                let mut mask = 0u32;
                let mut k = i;
                while k < j && (b.x[k] as u32) < base + 12 {
                    mask |= 1 << (b.x[k] as u32 - base);
                    k += 1;
                }
                let have_base = self.vbase == Some((base, p));
                if k - i >= 2 || (have_base && k - i >= 1) {
                    if !have_base {
                        self.word(VECT_BASE_X, ((p as u16) << 11) | base as u16);
                    }
                    if mask < 1 << 8 {
                        self.word(VECT_8, mask as u16);
                        self.vbase = Some((base + 8, p));
                    } else {
                        self.word(VECT_12, mask as u16);
                        self.vbase = Some((base + 12, p));
                    }
                    i = k;
                } else {
                    self.word(ADDR_X, ((p as u16) << 11) | x as u16);
                    i += 1;
                }
            }
            if self.buf.len() >= 1 << 16 {
                self.flush_buf()?;
            }
        }
        Ok(())
    }

    /// Flush everything (pending triggers included) and return the inner writer.
    pub fn finish_into(mut self) -> Result<W> {
        self.flush_triggers_until(i64::MAX)?;
        self.flush_buf()?;
        self.w.flush().map_err(|e| Error::write(&self.path, e))?;
        Ok(self.w)
    }
}

impl<W: Write> EventSink for Evt3Writer<W> {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        self.write(batch)
    }

    fn write_triggers(&mut self, triggers: &[Trigger]) -> Result<()> {
        self.pending.extend_from_slice(triggers);
        self.pending.sort_by_key(|t| t.t);
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        self.finish_into().map(|_| ())
    }
}
