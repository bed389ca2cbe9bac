//! `rotorcast decode <EVENTS> [--limit N] [--csv OUT|-] [--geometry WxH] [--no-time-shift]`:
//! a `t,x,y,p` header line, then one line per event in file order (t in µs after the shift,
//! p 1 = ON, 0 = OFF), to stdout or OUT. Formats integers by hand into a 1 MiB buffer: printing
//! is the bottleneck of this command, not decoding.

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::events::{EventBatch, DEFAULT_BATCH};
use crate::formats;
use clap::Args;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct DecodeArgs {
    /// Event file (.raw EVT 3.0/2.0/2.1, .dat, .hdf5/.h5 Prophesee HDF5 with ECF).
    pub events: PathBuf,
    /// Stop after N events.
    #[arg(long)]
    pub limit: Option<u64>,
    /// Write to this file instead of stdout (`-` = stdout).
    #[arg(long, value_name = "OUT|-")]
    pub csv: Option<PathBuf>,
    #[command(flatten)]
    pub file: super::EventFileArgs,
}

/// Append the decimal digits of `v` to `out`.
#[inline]
fn push_int(out: &mut Vec<u8>, v: i64) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    let neg = v < 0;
    let mut u = v.unsigned_abs();
    loop {
        i -= 1;
        tmp[i] = b'0' + (u % 10) as u8;
        u /= 10;
        if u == 0 {
            break;
        }
    }
    if neg {
        out.push(b'-');
    }
    out.extend_from_slice(&tmp[i..]);
}

/// Append `t,x,y,p\n` lines for the events `range` of `b`.
pub fn format_lines(b: &EventBatch, range: std::ops::Range<usize>, out: &mut Vec<u8>) {
    for i in range {
        push_int(out, b.t[i]);
        out.push(b',');
        push_int(out, b.x[i] as i64);
        out.push(b',');
        push_int(out, b.y[i] as i64);
        out.push(b',');
        out.push(b'0' + b.p[i]);
        out.push(b'\n');
    }
}

pub fn run(args: DecodeArgs, _g: &GlobalOpts) -> Result<()> {
    let opts = args.file.open_options();
    let mut src = formats::open(&args.events, &opts)?;
    // The shared output helper: through symlinks, in place for FIFOs and devices, atomically
    // for regular files (a failed decode leaves no half CSV behind).
    let mut w = crate::eval::output_path::create(args.csv.as_deref().unwrap_or(Path::new("-")))?;
    let label = w.path().to_path_buf();
    let result = write_all(&mut *src, &mut w, args.limit, &label).and_then(|()| w.finish());
    super::warn_if_damaged(&*src, &args.events);
    match result {
        Err(Error::Write { source, .. }) if source.kind() == std::io::ErrorKind::BrokenPipe => {
            Ok(())
        }
        Err(Error::BrokenPipe) => Ok(()),
        other => other,
    }
}

fn write_all(
    src: &mut dyn crate::events::EventSource,
    w: &mut dyn Write,
    limit: Option<u64>,
    label: &Path,
) -> Result<()> {
    let mut buf = Vec::with_capacity(1 << 20);
    buf.extend_from_slice(b"t,x,y,p\n");
    let mut left = limit.unwrap_or(u64::MAX);
    let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
    while left > 0 && src.next_batch(&mut b, DEFAULT_BATCH)? {
        let n = (b.len() as u64).min(left) as usize;
        left -= n as u64;
        // Chunks keep the buffer near 1 MiB (≤ 30 bytes per line).
        for start in (0..n).step_by(16_384) {
            let end = (start + 16_384).min(n);
            format_lines(&b, start..end, &mut buf);
            w.write_all(&buf).map_err(|e| Error::write(label, e))?;
            buf.clear();
        }
    }
    w.write_all(&buf).map_err(|e| Error::write(label, e))?;
    w.flush().map_err(|e| Error::write(label, e))
}
