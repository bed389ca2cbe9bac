//! Prophesee EVT 3.0: 16-bit little-endian words, stateful (Prophesee's specification: https://docs.prophesee.ai/stable/data/encoding_formats/evt3.html).
//!
//! Decoder behaviour, as OpenEB's HAL decoder: everything before the first TIME_HIGH is
//! skipped; every TIME_HIGH sets the time to `high << 12` (low part 0) until the next TIME_LOW;
//! the 24-bit time base wraps when TIME_HIGH goes back by at least 2048; a TIME_LOW decrease is
//! never a wrap (Gen4.1 streams step back a few µs and the times are kept as encoded). Events
//! with ADDR_Y ≥ height or x ≥ width, and events before any ADDR_Y, are dropped and counted
//! (`out_of_sensor`). OTHERS,
//! CONTINUED and unknown word types (Lucid's 0x9999 padding) are ignored and counted
//! (`unknown_words`). The default time shift subtracts `(first_TIME_HIGH − 1) << 12`, or
//! nothing when the first TIME_HIGH is 0.

use super::stream::{Out, WordDecoder};
use super::timebase::TimeEncoder;
use super::TimeShift;
use crate::error::{Error, Result};
use crate::events::{DecodeStats, EventBatch, Geometry, Trigger};
use std::io::Write;
use std::path::{Path, PathBuf};

const ADDR_Y: u16 = 0x0;
const ADDR_X: u16 = 0x2;
const VECT_BASE_X: u16 = 0x3;
const VECT_12: u16 = 0x4;
const VECT_8: u16 = 0x5;
const TIME_LOW: u16 = 0x6;
const TIME_HIGH: u16 = 0x8;
const EXT_TRIGGER: u16 = 0xA;
const CONTINUED_4: u16 = 0x7;
const OTHERS: u16 = 0xE;
const CONTINUED_12: u16 = 0xF;

/// A TIME_HIGH that goes back by at least this much (in 4096 µs steps) is a wrap.
const WRAP_THRESHOLD: u32 = 2048;

/// The whole 2-byte words of `data` (a trailing odd byte left out), so that reading a word is
/// one bounds check and one 16-bit load, not two byte loads and two checks. (`[u8; 2]` has
/// alignment 1 and the length is even, so the cast cannot fail.)
fn whole_words(data: &[u8]) -> &[[u8; 2]] {
    bytemuck::try_cast_slice(&data[..data.len() & !1]).unwrap_or(&[])
}

/// EVT 3.0 decoder state (clonable: a clone at a word boundary is a seek checkpoint).
#[derive(Clone, Debug, PartialEq, Eq)]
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
}

impl WordDecoder for Evt3Decoder {
    const WORD: usize = 2;
    const UNIT: &'static str = "a 2-byte word";
    const MAX_PER_WORD: usize = 12;

    fn decode_words(&mut self, data: &[u8], out: Out<'_>) -> usize {
        let Out { events: mut cols, triggers, stats } = out;
        // Words before the first TIME_HIGH are skipped, up to and with it.
        let used = if self.started {
            0
        } else {
            let words = whole_words(data);
            let Some(i) = words.iter().position(|w| u16::from_le_bytes(*w) >> 12 == TIME_HIGH)
            else {
                return 2 * words.len();
            };
            self.time_high((u16::from_le_bytes(words[i]) & 0xFFF) as u32, stats);
            2 * (i + 1)
        };
        let data = &data[used..];
        // The hot loop keeps all state in locals (stores through the column pointers would
        // otherwise force the compiler to reload `self` after every event) and checks room
        // once per word: a word emits at most MAX_PER_WORD events.
        if !cols.room(Self::MAX_PER_WORD) {
            return used;
        }
        let (width, height) = (self.width, self.height);
        let mut t = self.t;
        let (mut base, mut high, mut loops, shift) = (self.base, self.high, self.loops, self.shift);
        let mut wraps = 0u64;
        let mut y = self.y;
        let mut y_valid = self.y_valid;
        let mut vbase = self.vbase;
        let mut vp = self.vp;
        let mut unknown = 0u64;
        let mut invalid = 0u64;
        let mut dropped = 0u64;
        let mut k = 0usize;
        let words = data.len() / 2;
        macro_rules! emit {
            ($x:expr, $p:expr) => {{
                // SAFETY: the loop checked room(MAX_PER_WORD) before this step (one word, or an
                // ADDR_Y, its ADDR_X and a TIME_LOW), which emits at most that many events (a
                // VECT_12 12, an ADDR_X one): len < limit here, as push_unchecked requires.
                unsafe { cols.push_unchecked(t, $x, y, $p) }
            }};
        }
        let pairs = whole_words(data);
        let word = |k: usize| u16::from_le_bytes(pairs[k]);
        // One ADDR_X event, then the TIME_LOW that may follow it, taken by a select: after an
        // event the next word is a TIME_LOW or the next event's ADDR_Y about as often, a
        // branch no predictor learns.
        macro_rules! addr_x {
            ($w:expr) => {{
                let x = $w & 0x7FF;
                if y_valid && (x as u32) < width {
                    emit!(x, (($w >> 11) & 1) as u8);
                } else {
                    dropped += 1;
                }
                // Only with room for another word: the sequential loop would stop here, and the
                // bytes used must be the same.
                if k < words && cols.room(Self::MAX_PER_WORD) {
                    let w3 = word(k);
                    let is_low = w3 >> 12 == TIME_LOW;
                    t = if is_low { base + (w3 & 0xFFF) as i64 } else { t };
                    k += is_low as usize;
                }
            }};
        }
        while k < words && cols.room(Self::MAX_PER_WORD) {
            let w = word(k);
            k += 1;
            let ty = w >> 12;
            // Tested in order of frequency in real recordings (ADDR_Y, ADDR_X, TIME_LOW,
            // TIME_HIGH, then the rest); conditional branches predict better than a jump table.
            if ty == ADDR_Y {
                y = w & 0x7FF;
                y_valid = (y as u32) < height;
                // An ADDR_Y is nearly always followed by its event's ADDR_X: take the pair in
                // one step (a well-predicted test instead of a trip round the dispatch).
                if k < words {
                    let w2 = word(k);
                    if w2 >> 12 == ADDR_X {
                        k += 1;
                        addr_x!(w2);
                    }
                }
            } else if ty == ADDR_X {
                addr_x!(w);
            } else if ty == TIME_LOW {
                t = base + (w & 0xFFF) as i64;
            } else if ty == TIME_HIGH {
                let h = (w & 0xFFF) as u32;
                if h < high && high - h >= WRAP_THRESHOLD {
                    loops += 1 << 24;
                    wraps += 1;
                }
                high = h;
                base = loops + ((h as i64) << 12) - shift;
                t = base;
            } else if ty == VECT_12 || ty == VECT_8 {
                let bits = if ty == VECT_12 { 12 } else { 8 };
                let mut m = (w as u32) & ((1 << bits) - 1);
                let b0 = vbase;
                vbase = vbase.wrapping_add(bits);
                if y_valid && width >= bits && b0 <= width - bits {
                    while m != 0 {
                        let i = m.trailing_zeros();
                        emit!((b0 + i) as u16, vp);
                        m &= m - 1;
                    }
                } else {
                    while m != 0 {
                        let x = b0.wrapping_add(m.trailing_zeros());
                        if y_valid && x < width {
                            emit!(x as u16, vp);
                        } else {
                            dropped += 1;
                        }
                        m &= m - 1;
                    }
                }
            } else if ty == VECT_BASE_X {
                vbase = (w & 0x7FF) as u32;
                vp = ((w >> 11) & 1) as u8;
            } else if ty == EXT_TRIGGER {
                triggers.push(Trigger { t, id: ((w >> 8) & 0xF) as u8, value: (w & 1) as u8 });
            } else {
                // OTHERS, CONTINUED_4, CONTINUED_12 and unknown types (e.g. 0x9999 padding);
                // only the latter are out of protocol.
                unknown += 1;
                invalid += (ty != OTHERS && ty != CONTINUED_4 && ty != CONTINUED_12) as u64;
            }
        }
        drop(cols);
        self.t = t;
        self.base = base;
        self.high = high;
        self.loops = loops;
        stats.time_wraps += wraps;
        self.y = y;
        self.y_valid = y_valid;
        self.vbase = vbase;
        self.vp = vp;
        stats.unknown_words += unknown;
        stats.invalid_words += invalid;
        stats.out_of_sensor += dropped;
        used + 2 * k
    }
}

/// What a run of EVT 3.0 words does to the decoder state (for [`super::parallel`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct Evt3Summary {
    /// First and last TIME_HIGH payloads, and the wraps between consecutive ones.
    first_high: Option<u32>,
    last_high: u32,
    wraps: i64,
    /// Last TIME_LOW after the last TIME_HIGH (or anywhere, without a TIME_HIGH).
    low: Option<u16>,
    /// Last ADDR_Y.
    y: Option<u16>,
    /// Last VECT_BASE_X (base, polarity), and the vector bits after it (after the start
    /// without one).
    vect_base: Option<(u32, u8)>,
    vect_bits: u32,
}

impl super::parallel::SplitDecoder for Evt3Decoder {
    type Summary = Evt3Summary;

    fn summarize(data: &[u8]) -> Evt3Summary {
        let mut s = Evt3Summary::default();
        let pairs = whole_words(data);
        let word = |i: usize| u16::from_le_bytes(pairs[i]);
        let n = pairs.len();
        // Forward, TIME_HIGH words only (the wraps need each of them). They are rare (one per
        // 4096 µs), so blocks of words are first tested for one in a vectorisable pass, and
        // only a block that has one is walked.
        let is_high = |w: &[u8; 2]| u16::from_le_bytes(*w) >> 12 == TIME_HIGH;
        let blocks = pairs.chunks(64).filter(|b| b.iter().fold(false, |any, w| any | is_high(w)));
        for w in blocks.flatten().filter(|w| is_high(w)) {
            let h = (u16::from_le_bytes(*w) & 0xFFF) as u32;
            match s.first_high {
                None => s.first_high = Some(h),
                Some(_) if h < s.last_high && s.last_high - h >= WRAP_THRESHOLD => s.wraps += 1,
                Some(_) => {}
            }
            s.last_high = h;
        }
        // Backward for the last-value fields, which are usually settled within a few words of
        // the end: the last TIME_LOW unless a TIME_HIGH comes after it, the last ADDR_Y, the
        // last VECT_BASE_X and the vector bits after it (from the start without one).
        let (mut low_known, mut i) = (false, n);
        while i > 0 && !(low_known && s.y.is_some() && s.vect_base.is_some()) {
            i -= 1;
            let w = word(i);
            match w >> 12 {
                TIME_LOW if !low_known => (s.low, low_known) = (Some(w & 0xFFF), true),
                TIME_HIGH => low_known = true,
                ADDR_Y if s.y.is_none() => s.y = Some(w & 0x7FF),
                VECT_12 if s.vect_base.is_none() => s.vect_bits = s.vect_bits.wrapping_add(12),
                VECT_8 if s.vect_base.is_none() => s.vect_bits = s.vect_bits.wrapping_add(8),
                VECT_BASE_X if s.vect_base.is_none() => {
                    s.vect_base = Some(((w & 0x7FF) as u32, ((w >> 11) & 1) as u8))
                }
                _ => {}
            }
        }
        s
    }

    fn can_advance(&self) -> bool {
        self.started
    }

    fn advance(&mut self, s: &Evt3Summary) {
        if let Some(first) = s.first_high {
            let mut loops = self.loops + (s.wraps << 24);
            if first < self.high && self.high - first >= WRAP_THRESHOLD {
                loops += 1 << 24;
            }
            self.loops = loops;
            self.high = s.last_high;
            self.base = self.loops + ((self.high as i64) << 12) - self.shift;
            self.t = self.base;
        }
        if let Some(low) = s.low {
            self.t = self.base + low as i64;
        }
        if let Some(y) = s.y {
            self.y = y;
            self.y_valid = (y as u32) < self.height;
        }
        if let Some((b, p)) = s.vect_base {
            self.vbase = b;
            self.vp = p;
        }
        self.vbase = self.vbase.wrapping_add(s.vect_bits);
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
        self.buf.extend_from_slice(&((ty << 12) | (payload & 0xFFF)).to_le_bytes());
    }

    fn flush_buf(&mut self) -> Result<()> {
        self.w.write_all(&self.buf).map_err(|e| Error::write(&self.path, e))?;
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
                    // Cameras write a VECT_BASE_X before every vector that follows an ADDR_X,
                    // and some decoders (faery) take an ADDR_X as the vectors' new base: so
                    // the next vector names its base again.
                    self.vbase = None;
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

super::raw_event_sink!(Evt3Writer, pending);
