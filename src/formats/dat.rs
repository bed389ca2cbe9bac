//! Prophesee DAT: `% key value` header, two bytes (event type 0x0C, event size 8), then 8-byte
//! little-endian CD records `t: u32` µs, `x:14 y:14 p:4` (Prophesee's specification: https://docs.prophesee.ai/stable/data/file_formats/dat.html).
//!
//! The 32-bit time is unwrapped by adding 2³² whenever it drops by more than 2³¹. Records with
//! a polarity other than 0 or 1 are ignored and counted (`unknown_words`); events outside the
//! geometry are dropped and counted. DAT times are not shifted by default (a `ts_shift_us`
//! given explicitly is still subtracted).

use super::evt2::{check_pixel, flush};
use super::stream::Out;
use super::TimeShift;
use crate::error::{Error, Result};
use crate::events::{EventBatch, EventSink, Geometry, Trigger};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Event type byte for CD events, and their record size.
pub const CD_TYPE: u8 = 0x0C;
pub const CD_SIZE: u8 = 8;

/// Read and check the type/size bytes after the header at `header_len`; returns the offset of
/// the first record.
pub fn read_preamble<R: Read + Seek>(r: &mut R, path: &Path, header_len: u64) -> Result<u64> {
    r.seek(SeekFrom::Start(header_len)).map_err(|e| Error::read(path, e))?;
    let mut two = [0u8; 2];
    let mut got = 0;
    while got < 2 {
        match r.read(&mut two[got..]) {
            Ok(0) => {
                return Err(Error::corrupt(
                    path,
                    header_len + got as u64,
                    "file ends before the DAT event type and size bytes",
                ))
            }
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(Error::read(path, e)),
        }
    }
    if two != [CD_TYPE, CD_SIZE] {
        return Err(Error::corrupt(
            path,
            header_len,
            format!(
                "DAT event type/size is 0x{:02X}/{} (only CD events, type 0x0C size 8, are supported)",
                two[0], two[1]
            ),
        ));
    }
    Ok(header_len + 2)
}

/// DAT decoder state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DatDecoder {
    width: u32,
    height: u32,
    shift: i64,
    last: u32,
    loops: i64,
}

impl DatDecoder {
    pub fn new(geometry: Geometry, shift: TimeShift) -> Self {
        let shift = match shift {
            TimeShift::Fixed(s) => s,
            TimeShift::None | TimeShift::Default => 0,
        };
        DatDecoder { width: geometry.width, height: geometry.height, shift, last: 0, loops: 0 }
    }
}

/// What a run of DAT records does to the decoder (for [`super::parallel`]): first and last
/// 32-bit time, and the wraps between consecutive records.
#[derive(Clone, Copy, Debug, Default)]
pub struct DatSummary {
    first: Option<u32>,
    last: u32,
    wraps: i64,
}

impl super::parallel::SplitDecoder for DatDecoder {
    type Summary = DatSummary;

    fn summarize(data: &[u8]) -> DatSummary {
        let mut s = DatSummary::default();
        for r in data.chunks_exact(8) {
            let t = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
            if s.first.is_none() {
                s.first = Some(t);
            } else if t < s.last && s.last - t > 1 << 31 {
                s.wraps += 1;
            }
            s.last = t;
        }
        s
    }

    fn can_advance(&self) -> bool {
        true
    }

    fn advance(&mut self, s: &DatSummary) {
        if let Some(first) = s.first {
            self.loops += s.wraps << 32;
            if first < self.last && self.last - first > 1 << 31 {
                self.loops += 1 << 32;
            }
            self.last = s.last;
        }
    }
}

impl DatDecoder {
    /// One CD record.
    #[inline(always)]
    fn word(&mut self, r: [u8; 8], out: &mut Out<'_>) {
        let t = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
        let w = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
        if t < self.last && self.last - t > 1 << 31 {
            self.loops += 1 << 32;
            out.stats.time_wraps += 1;
        }
        self.last = t;
        let x = w & 0x3FFF;
        let y = (w >> 14) & 0x3FFF;
        let p = w >> 28;
        if p > 1 {
            out.stats.unknown_words += 1;
            out.stats.invalid_words += 1;
        } else if x < self.width && y < self.height {
            out.events.push(self.loops + t as i64 - self.shift, x as u16, y as u16, p as u8);
        } else {
            out.stats.out_of_sensor += 1;
        }
    }
}

super::stream::word_at_a_time!(DatDecoder, 8, "an 8-byte record", 1);

/// Writes DAT v2 CD files (`% Version 2`, `% Width`, `% Height`). DAT has no trigger records:
/// `write_triggers` with any trigger is an error. Times must be ≥ 0, the first below 2³², and
/// consecutive times less than 2³¹ µs apart without a backward step across a 2³² wrap.
pub struct DatWriter<W: Write> {
    w: W,
    path: PathBuf,
    geometry: Geometry,
    buf: Vec<u8>,
    last: Option<i64>,
}

impl<W: Write> DatWriter<W> {
    pub fn new(w: W, geometry: Geometry) -> Result<Self> {
        Self::with_path(w, geometry, Path::new("<memory>"))
    }

    pub fn with_path(w: W, geometry: Geometry, path: &Path) -> Result<Self> {
        if geometry.width == 0
            || geometry.height == 0
            || geometry.width > 1 << 14
            || geometry.height > 1 << 14
        {
            return Err(Error::Usage(format!(
                "{}: DAT cannot encode geometry {geometry} (each side 1..=16384)",
                path.display()
            )));
        }
        let mut buf =
            format!("% Version 2\n% Width {}\n% Height {}\n", geometry.width, geometry.height)
                .into_bytes();
        buf.extend_from_slice(&[CD_TYPE, CD_SIZE]);
        Ok(DatWriter { w, path: path.to_path_buf(), geometry, buf, last: None })
    }

    fn check_time(&self, t: i64) -> Result<()> {
        let bad = |why: &str| {
            Err(Error::Runtime(format!(
                "{}: DAT cannot encode time {t} µs: {why}",
                self.path.display()
            )))
        };
        if t < 0 {
            return bad("negative");
        }
        match self.last {
            None if t >= 1 << 32 => bad("the first time must be below 2^32 µs"),
            Some(l) if t > l && t - l >= 1 << 31 => bad("a forward step of 2^31 µs or more"),
            Some(l) if t < l && (l - t > 1 << 31 || (l >> 32) != (t >> 32)) => {
                bad("a backward step across a 2^32 wrap or longer than 2^31 µs")
            }
            _ => Ok(()),
        }
    }

    pub fn write(&mut self, b: &EventBatch) -> Result<()> {
        for i in 0..b.len() {
            let (t, x, y, p) = (b.t[i], b.x[i], b.y[i], b.p[i] & 1);
            check_pixel(self.geometry, x, y, &self.path)?;
            self.check_time(t)?;
            self.last = Some(t);
            self.buf.extend_from_slice(&(t as u32).to_le_bytes());
            let w = (x as u32) | ((y as u32) << 14) | ((p as u32) << 28);
            self.buf.extend_from_slice(&w.to_le_bytes());
            if self.buf.len() >= 1 << 16 {
                flush(&mut self.w, &mut self.buf, &self.path)?;
            }
        }
        Ok(())
    }

    pub fn finish_into(mut self) -> Result<W> {
        flush(&mut self.w, &mut self.buf, &self.path)?;
        self.w.flush().map_err(|e| Error::write(&self.path, e))?;
        Ok(self.w)
    }
}

impl<W: Write> EventSink for DatWriter<W> {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        self.write(batch)
    }
    fn write_triggers(&mut self, triggers: &[Trigger]) -> Result<()> {
        if triggers.is_empty() {
            return Ok(());
        }
        Err(Error::Unsupported {
            path: self.path.clone(),
            msg: format!("DAT CD files cannot hold triggers ({} given)", triggers.len()),
        })
    }
    fn finish(self: Box<Self>) -> Result<()> {
        self.finish_into().map(|_| ())
    }
}
