//! Prophesee EVT 2.1: 64-bit words, up to 32 events per word (Prophesee's specification: https://docs.prophesee.ai/stable/data/encoding_formats/evt21.html).
//!
//! Each word is a 32-bit info half (`type:4 t_low:6 x:11 y:11`, type in the top bits, as EVT
//! 2.0) and a 32-bit valid mask: one event at `(x + i, y)` per set bit i. The GenX320 layout
//! stores the word as one little-endian u64 with the mask in bits 31..0; the legacy (IMX636)
//! layout stores the info half first, then the mask. Time base, wraps, shift, triggers and
//! unknown words as EVT 2.0.

use super::evt2::{check_pixel, halves, Evt2Words, TimeHigh, TIME_HIGH};
use super::stream::Out;
use super::TimeShift;
use crate::error::Result;
use crate::events::{EventBatch, Geometry};
use std::io::Write;
use std::path::Path;

/// EVT 2.1 decoder state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Evt21Decoder {
    width: u32,
    height: u32,
    legacy: bool,
    time: TimeHigh,
}

impl Evt21Decoder {
    pub fn new(geometry: Geometry, shift: TimeShift, legacy: bool) -> Self {
        Evt21Decoder {
            width: geometry.width,
            height: geometry.height,
            legacy,
            time: TimeHigh::new(shift),
        }
    }
}

impl super::parallel::SplitDecoder for Evt21Decoder {
    type Summary = (super::evt2::TimeHighSummary, super::evt2::TimeHighSummary);

    /// Both layouts' summaries: which applies is the decoder's (`legacy`) to say.
    fn summarize(data: &[u8]) -> Self::Summary {
        let mut s = Self::Summary::default();
        for &w in data.as_chunks::<8>().0 {
            let v = u64::from_le_bytes(w);
            let (info, legacy) = (halves(v, false).0, halves(v, true).0);
            if info >> 28 == TIME_HIGH {
                s.0.add(info & 0x0FFF_FFFF);
            }
            if legacy >> 28 == TIME_HIGH {
                s.1.add(legacy & 0x0FFF_FFFF);
            }
        }
        s
    }

    fn can_advance(&self) -> bool {
        self.time.started
    }

    fn advance(&mut self, s: &Self::Summary) {
        self.time.advance(if self.legacy { &s.1 } else { &s.0 });
    }
}

impl Evt21Decoder {
    /// One word: the CD events of its mask, or whatever else [`TimeHigh::cd_word`] makes of it.
    #[inline(always)]
    fn word(&mut self, w: [u8; 8], out: &mut Out<'_>) {
        let (info, mask) = halves(u64::from_le_bytes(w), self.legacy);
        if let Some(p) = self.time.cd_word(info, out) {
            let y = info & 0x7FF;
            let x = (info >> 11) & 0x7FF;
            let t = self.time.at(info);
            let y_ok = y < self.height;
            let mut m = mask;
            while m != 0 {
                let i = m.trailing_zeros();
                let xi = x + i;
                if y_ok && xi < self.width {
                    out.events.push(t, xi as u16, y as u16, p);
                } else {
                    out.stats.out_of_sensor += 1;
                }
                m &= m - 1;
            }
        }
    }
}

super::stream::word_at_a_time!(Evt21Decoder, 8, "an 8-byte word", 32);

/// Writes EVT 2.1 (`legacy` selects the IMX636 layout and says so in the header with
/// `endianness=legacy`). Events sharing time, row and polarity with increasing x within 32
/// pixels share one word. Time rules and triggers as [`Evt2Writer`](super::evt2::Evt2Writer).
pub struct Evt21Writer<W: Write> {
    words: Evt2Words<W>,
}

impl<W: Write> Evt21Writer<W> {
    pub fn new(w: W, geometry: Geometry, legacy: bool) -> Result<Self> {
        Self::with_path(w, geometry, legacy, Path::new("<memory>"))
    }

    pub fn with_path(w: W, geometry: Geometry, legacy: bool, path: &Path) -> Result<Self> {
        Ok(Evt21Writer { words: Evt2Words::new(w, geometry, path, Some(legacy))? })
    }

    pub fn write(&mut self, b: &EventBatch) -> Result<()> {
        let s = &mut self.words;
        let n = b.len();
        let mut i = 0;
        while i < n {
            let (t, x, y, p) = (b.t[i], b.x[i] as u32, b.y[i], b.p[i] & 1);
            let low = s.event_time(t, b.x[i], y)?;
            let mut mask = 1u32;
            let mut j = i + 1;
            while j < n
                && b.t[j] == t
                && b.y[j] == y
                && (b.p[j] & 1) == p
                && b.x[j] > b.x[j - 1]
                && (b.x[j] as u32) < x + 32
            {
                check_pixel(s.geometry, b.x[j], y, &s.path)?;
                mask |= 1 << (b.x[j] as u32 - x);
                j += 1;
            }
            s.word(((p as u32) << 28) | (low << 22) | (x << 11) | y as u32, mask);
            i = j;
            s.flush_full()?;
        }
        Ok(())
    }

    pub fn finish_into(self) -> Result<W> {
        self.words.finish_into()
    }
}

super::raw_event_sink!(Evt21Writer, words.pending);
