//! Prophesee EVT 2.0: 32-bit little-endian words (Prophesee's specification: https://docs.prophesee.ai/stable/data/encoding_formats/evt2.html).
//!
//! `t = (time_high << 6) | t_low`, 34 bits; the time base wraps when TIME_HIGH goes back by at
//! least half its range. Words before the first TIME_HIGH are skipped. OTHERS, CONTINUED and
//! unknown types are ignored and counted; events outside the geometry are dropped and counted.
//! The default time shift subtracts `first_TIME_HIGH << 6`.

use super::stream::Out;
use super::timebase::TimeEncoder;
use super::TimeShift;
use crate::error::{Error, Result};
use crate::events::{DecodeStats, EventBatch, Geometry, Trigger};
use std::io::Write;
use std::path::{Path, PathBuf};

pub(crate) const CD_OFF: u32 = 0x0;
pub(crate) const CD_ON: u32 = 0x1;
pub(crate) const TIME_HIGH: u32 = 0x8;
pub(crate) const EXT_TRIGGER: u32 = 0xA;

/// TIME_HIGH has 28 bits; a step back by at least half the range is a wrap.
pub(crate) const HIGH_BITS: u32 = 28;

/// The TIME_HIGH bookkeeping EVT 2.0 and 2.1 share.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct TimeHigh {
    mode: TimeShift,
    pub started: bool,
    shift: i64,
    high: u32,
    loops: i64,
    /// `time_high << 6`, with loops, shifted.
    pub base: i64,
}

impl TimeHigh {
    pub fn new(mode: TimeShift) -> Self {
        TimeHigh { mode, started: false, shift: 0, high: 0, loops: 0, base: 0 }
    }

    /// The time of an info word: the base and its 6-bit `t_low`.
    #[inline(always)]
    pub fn at(&self, info: u32) -> i64 {
        self.base + ((info >> 22) & 0x3F) as i64
    }

    /// All an EVT 2.x info word does but its CD events: a word before the first TIME_HIGH is
    /// skipped, a TIME_HIGH or EXT_TRIGGER is taken, other types are ignored and counted.
    /// Returns the polarity of a CD word, whose events are the caller's to decode.
    #[inline(always)]
    pub fn cd_word(&mut self, info: u32, out: &mut Out<'_>) -> Option<u8> {
        let ty = info >> 28;
        if !self.started {
            if ty == TIME_HIGH {
                self.set(info & 0x0FFF_FFFF, out.stats);
            }
            return None;
        }
        match ty {
            CD_OFF | CD_ON => return Some(ty as u8),
            TIME_HIGH => self.set(info & 0x0FFF_FFFF, out.stats),
            EXT_TRIGGER => out.triggers.push(Trigger {
                t: self.at(info),
                id: ((info >> 8) & 0x1F) as u8,
                value: (info & 1) as u8,
            }),
            ty => {
                out.stats.unknown_words += 1;
                // OTHERS (0xE) and CONTINUED (0xF) are defined and written by cameras.
                out.stats.invalid_words += (ty != 0xE && ty != 0xF) as u64;
            }
        }
        None
    }

    #[inline]
    pub fn set(&mut self, high: u32, stats: &mut DecodeStats) {
        if !self.started {
            self.started = true;
            self.shift = match self.mode {
                TimeShift::None => 0,
                TimeShift::Default => (high as i64) << 6,
                TimeShift::Fixed(s) => s,
            };
        } else if high < self.high && self.high - high >= 1 << (HIGH_BITS - 1) {
            self.loops += 1 << (HIGH_BITS + 6);
            stats.time_wraps += 1;
        }
        self.high = high;
        self.base = self.loops + ((high as i64) << 6) - self.shift;
    }
}

/// What a run of TIME_HIGH words does to a `TimeHigh` (for [`super::parallel`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct TimeHighSummary {
    first: Option<u32>,
    last: u32,
    /// Wraps between consecutive TIME_HIGHs of the run.
    wraps: i64,
}

impl TimeHighSummary {
    #[inline]
    pub(crate) fn add(&mut self, high: u32) {
        if self.first.is_none() {
            self.first = Some(high);
        } else if high < self.last && self.last - high >= 1 << (HIGH_BITS - 1) {
            self.wraps += 1;
        }
        self.last = high;
    }
}

impl TimeHigh {
    /// The state after the summarised TIME_HIGHs (exact once started).
    pub(crate) fn advance(&mut self, s: &TimeHighSummary) {
        if let Some(first) = s.first {
            let mut loops = self.loops + (s.wraps << (HIGH_BITS + 6));
            if first < self.high && self.high - first >= 1 << (HIGH_BITS - 1) {
                loops += 1 << (HIGH_BITS + 6);
            }
            self.loops = loops;
            self.high = s.last;
            self.base = self.loops + ((self.high as i64) << 6) - self.shift;
        }
    }
}

impl super::parallel::SplitDecoder for Evt2Decoder {
    type Summary = TimeHighSummary;

    fn summarize(data: &[u8]) -> TimeHighSummary {
        let mut s = TimeHighSummary::default();
        for &w in data.as_chunks::<4>().0 {
            let w = u32::from_le_bytes(w);
            if w >> 28 == TIME_HIGH {
                s.add(w & 0x0FFF_FFFF);
            }
        }
        s
    }

    fn can_advance(&self) -> bool {
        self.time.started
    }

    fn advance(&mut self, s: &TimeHighSummary) {
        self.time.advance(s);
    }
}

/// EVT 2.0 decoder state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Evt2Decoder {
    width: u32,
    height: u32,
    time: TimeHigh,
}

impl Evt2Decoder {
    pub fn new(geometry: Geometry, shift: TimeShift) -> Self {
        Evt2Decoder { width: geometry.width, height: geometry.height, time: TimeHigh::new(shift) }
    }

    /// One word: a CD event, or whatever else [`TimeHigh::cd_word`] makes of it.
    #[inline(always)]
    fn word(&mut self, w: [u8; 4], out: &mut Out<'_>) {
        let w = u32::from_le_bytes(w);
        if let Some(p) = self.time.cd_word(w, out) {
            let y = w & 0x7FF;
            let x = (w >> 11) & 0x7FF;
            if x < self.width && y < self.height {
                out.events.push(self.time.at(w), x as u16, y as u16, p);
            } else {
                out.stats.out_of_sensor += 1;
            }
        }
    }
}

super::stream::word_at_a_time!(Evt2Decoder, 4, "a 4-byte word", 1);

/// Writes EVT 2.0 with a `% evt 2.0`, `% format EVT2;height=H;width=W`, `% geometry`, `% end`
/// header. Times must be ≥ 0; backward steps must stay within one 2³⁴ µs time-base loop.
/// Triggers given to `write_triggers` go before the first event at or after their time.
pub struct Evt2Writer<W: Write> {
    words: Evt2Words<W>,
}

impl<W: Write> Evt2Writer<W> {
    pub fn new(w: W, geometry: Geometry) -> Result<Self> {
        Self::with_path(w, geometry, Path::new("<memory>"))
    }

    pub fn with_path(w: W, geometry: Geometry, path: &Path) -> Result<Self> {
        Ok(Evt2Writer { words: Evt2Words::new(w, geometry, path, None)? })
    }

    pub fn write(&mut self, b: &EventBatch) -> Result<()> {
        let s = &mut self.words;
        for i in 0..b.len() {
            let (t, x, y, p) = (b.t[i], b.x[i], b.y[i], b.p[i] & 1);
            let low = s.event_time(t, x, y)?;
            s.word(((p as u32) << 28) | (low << 22) | ((x as u32) << 11) | y as u32, 0);
            s.flush_full()?;
        }
        Ok(())
    }

    pub fn finish_into(self) -> Result<W> {
        self.words.finish_into()
    }
}

/// What an EVT 2.0 and an EVT 2.1 writer share: the header, TIME_HIGH words, queued triggers,
/// the output buffer and the errors naming the file.
pub(crate) struct Evt2Words<W: Write> {
    w: W,
    pub path: PathBuf,
    pub geometry: Geometry,
    /// `None`: EVT 2.0's 32-bit words; `Some(legacy)`: EVT 2.1's 64-bit words in that layout.
    evt21: Option<bool>,
    buf: Vec<u8>,
    time: TimeEncoder,
    highs: Vec<u64>,
    pub pending: Vec<Trigger>,
}

impl<W: Write> Evt2Words<W> {
    pub fn new(w: W, geometry: Geometry, path: &Path, evt21: Option<bool>) -> Result<Self> {
        let name = if evt21.is_some() { "EVT2.1" } else { "EVT2" };
        check_geometry(geometry, path, name)?;
        let (wd, h) = (geometry.width, geometry.height);
        let header = match evt21 {
            None => format!(
                "% evt 2.0\n% format EVT2;height={h};width={wd}\n% geometry {wd}x{h}\n% end\n"
            ),
            Some(legacy) => {
                let endian = if legacy { "endianness=legacy;" } else { "" };
                format!("% evt 2.1\n% format EVT21;{endian}height={h};width={wd}\n% geometry {wd}x{h}\n% end\n")
            }
        };
        Ok(Evt2Words {
            w,
            path: path.to_path_buf(),
            geometry,
            evt21,
            buf: header.into_bytes(),
            time: TimeEncoder::new(HIGH_BITS, 6, name),
            highs: Vec::new(),
            pending: Vec::new(),
        })
    }

    /// One word: an EVT 2.0 word is `info` alone (`mask` unused), an EVT 2.1 word both halves.
    #[inline]
    pub fn word(&mut self, info: u32, mask: u32) {
        match self.evt21 {
            None => self.buf.extend_from_slice(&info.to_le_bytes()),
            Some(legacy) => self.buf.extend_from_slice(&join(info, mask, legacy).to_le_bytes()),
        }
    }

    fn time_words(&mut self, t: i64) -> Result<u32> {
        let mut highs = std::mem::take(&mut self.highs);
        highs.clear();
        let low = self.time.set(t, &mut highs, &self.path)?;
        for &h in &highs {
            self.word((TIME_HIGH << 28) | h as u32, 0);
        }
        self.highs = highs;
        Ok(low as u32)
    }

    fn flush_triggers_until(&mut self, t: i64) -> Result<()> {
        let n = self.pending.partition_point(|tr| tr.t <= t);
        let due: Vec<Trigger> = self.pending.drain(..n).collect();
        for tr in due {
            let low = self.time_words(tr.t)?;
            self.word(
                (EXT_TRIGGER << 28)
                    | (low << 22)
                    | (((tr.id & 0x1F) as u32) << 8)
                    | (tr.value & 1) as u32,
                0,
            );
        }
        Ok(())
    }

    /// Before the word of an event at `t` and `(x, y)`: check the pixel, write the triggers due
    /// by `t` and the TIME_HIGH words up to it. Returns `t`'s low 6 bits.
    pub fn event_time(&mut self, t: i64, x: u16, y: u16) -> Result<u32> {
        check_pixel(self.geometry, x, y, &self.path)?;
        if !self.pending.is_empty() {
            self.flush_triggers_until(t)?;
        }
        self.time_words(t)
    }

    /// Write out the buffer once it holds 64 KiB.
    #[inline]
    pub fn flush_full(&mut self) -> Result<()> {
        if self.buf.len() >= 1 << 16 {
            flush(&mut self.w, &mut self.buf, &self.path)?;
        }
        Ok(())
    }

    pub fn finish_into(mut self) -> Result<W> {
        self.flush_triggers_until(i64::MAX)?;
        flush(&mut self.w, &mut self.buf, &self.path)?;
        self.w.flush().map_err(|e| Error::write(&self.path, e))?;
        Ok(self.w)
    }
}

super::raw_event_sink!(Evt2Writer, words.pending);

pub(crate) fn check_geometry(g: Geometry, path: &Path, name: &str) -> Result<()> {
    if g.width == 0 || g.height == 0 || g.width > 2048 || g.height > 2048 {
        return Err(Error::Usage(format!(
            "{}: {name} cannot encode geometry {g} (each side 1..=2048)",
            path.display()
        )));
    }
    Ok(())
}

pub(crate) fn check_pixel(g: Geometry, x: u16, y: u16, path: &Path) -> Result<()> {
    if !g.contains(x as u32, y as u32) {
        return Err(Error::Runtime(format!(
            "{}: event at ({x}, {y}) outside the {g} sensor",
            path.display()
        )));
    }
    Ok(())
}

pub(crate) fn flush<W: Write>(w: &mut W, buf: &mut Vec<u8>, path: &Path) -> Result<()> {
    w.write_all(buf).map_err(|e| Error::write(path, e))?;
    buf.clear();
    Ok(())
}

/// EVT 2.1's word layout, shared by its decoder (`evt21`) and the EVT 2.x writer here: a
/// stored 64-bit word split into (info, mask); `legacy` is the old layout with the halves swapped.
#[inline(always)]
pub(super) fn halves(v: u64, legacy: bool) -> (u32, u32) {
    if legacy {
        (v as u32, (v >> 32) as u32)
    } else {
        ((v >> 32) as u32, v as u32)
    }
}

/// The stored 64-bit EVT 2.1 word of (info, mask), the inverse of [`halves`].
#[inline(always)]
pub(super) fn join(info: u32, mask: u32, legacy: bool) -> u64 {
    if legacy {
        ((mask as u64) << 32) | info as u64
    } else {
        ((info as u64) << 32) | mask as u64
    }
}
