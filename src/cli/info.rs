//! `rotorcast info <EVENTS> [--json] [--geometry WxH] [--no-time-shift]`: format, geometry,
//! event counts (ON/OFF), triggers, ignored words, time range, mean and peak event rate, file
//! size. Streams the file once; memory is one batch plus one counter per second of recording.

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::events::{EventBatch, Geometry, DEFAULT_BATCH};
use crate::formats::{self, header::parse_geometry, validate::DamageReport, OpenOptions};
use clap::Args;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Event file (.raw EVT 3.0/2.0/2.1, .dat, .hdf5/.h5 Prophesee HDF5 with ECF).
    pub events: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub file: super::EventFileArgs,
}

/// clap parser for `--geometry WxH`.
pub fn geometry_arg(s: &str) -> std::result::Result<Geometry, String> {
    parse_geometry(s).ok_or_else(|| {
        format!("`{s}` is not WIDTHxHEIGHT (e.g. 1280x720) where {}", Geometry::LIMIT_TEXT)
    })
}

/// What `info` reports.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Info {
    pub file: String,
    pub format: String,
    pub geometry: Geometry,
    pub file_size_bytes: u64,
    /// Whether times were shifted (OpenEB's default for EVT files, or a fixed offset; DAT and
    /// HDF5 times are kept as stored unless an offset is given).
    pub time_shift: bool,
    /// µs subtracted from every time as read (0 when none; `None` for a file without events,
    /// where the default shift is not known).
    pub time_shift_us: Option<i64>,
    /// A fixed shift subtracted instead of the default (`--event-time-offset-us`).
    pub time_offset_us: Option<i64>,
    pub events: u64,
    pub events_on: u64,
    pub events_off: u64,
    pub triggers: u64,
    pub unknown_words: u64,
    /// The part of `unknown_words` of types the format does not define (a sign of damage).
    pub invalid_words: u64,
    pub out_of_sensor: u64,
    pub time_wraps: u64,
    /// Times of the first and last event in file order, µs.
    pub t_first_us: Option<i64>,
    pub t_last_us: Option<i64>,
    pub t_min_us: Option<i64>,
    pub t_max_us: Option<i64>,
    pub duration_s: f64,
    /// Events per second over the whole span (`None` for a span of 0).
    pub mean_rate_per_s: Option<f64>,
    /// Most events in one 1 s bin (bins start at the first event's time); for a recording
    /// shorter than 1 s, which has no whole bin, its mean rate.
    pub peak_rate_per_s: u64,
    /// Signs of damage (`formats::validate`); `damaged` summarises them.
    pub damage: Option<DamageReport>,
    pub damaged: bool,
}

/// Stream `path` once and gather the [`Info`].
pub fn gather(path: &Path, opts: &OpenOptions) -> Result<Info> {
    let file_size_bytes = std::fs::metadata(path).map_err(|e| Error::read(path, e))?.len();
    let format = formats::format_of(path)?;
    let mut src = formats::open(path, opts)?;
    let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
    let (mut on, mut n, mut triggers) = (0u64, 0u64, 0u64);
    let (mut t_first, mut t_last) = (None, None);
    let (mut lo, mut hi) = (i64::MAX, i64::MIN);
    let mut bins: BTreeMap<i64, u64> = BTreeMap::new();
    while src.next_batch(&mut b, DEFAULT_BATCH)? {
        triggers += src.take_triggers().len() as u64;
        let Some(&first) = b.t.first() else { continue };
        let anchor = *t_first.get_or_insert(first);
        t_last = b.t.last().copied();
        n += b.len() as u64;
        on += b.p.iter().map(|&p| p as u64).sum::<u64>();
        // Runs of one bin are the rule (times are nearly sorted): count them without a lookup each.
        let mut cur_bin = i64::MIN;
        let mut cur_count = 0u64;
        for &t in &b.t {
            lo = lo.min(t);
            hi = hi.max(t);
            let bin = (t - anchor).div_euclid(1_000_000);
            if bin != cur_bin {
                if cur_count > 0 {
                    *bins.entry(cur_bin).or_default() += cur_count;
                }
                cur_bin = bin;
                cur_count = 0;
            }
            cur_count += 1;
        }
        if cur_count > 0 {
            *bins.entry(cur_bin).or_default() += cur_count;
        }
    }
    triggers += src.take_triggers().len() as u64;
    let stats = src.stats();
    let span_us = if n > 0 { hi - lo } else { 0 };
    let duration_s = span_us as f64 / 1e6;
    let mean_rate_per_s = (span_us > 0).then(|| n as f64 / duration_s);
    // A recording under 1 s has no whole bin: its busiest "1 s bin" would be all of it, below
    // the rate it ran at.
    let busiest = bins.values().copied().max().unwrap_or(0);
    let peak_rate_per_s = match mean_rate_per_s {
        Some(mean) if span_us < 1_000_000 => mean.round() as u64,
        _ => busiest,
    };
    let shifted = match (opts.shift(), format) {
        (formats::TimeShift::Fixed(_), _) => true,
        (formats::TimeShift::Default, formats::Format::Dat | formats::Format::Hdf5) => false,
        (formats::TimeShift::Default, _) => true,
        (formats::TimeShift::None, _) => false,
    };
    let time_shift_us = match (shifted, t_first) {
        (false, _) => Some(0),
        (true, None) => None,
        (true, Some(t)) => first_unshifted(path, opts)?.map(|raw| raw - t),
    };
    Ok(Info {
        file: path.display().to_string(),
        format: format.name().to_string(),
        geometry: src.geometry(),
        file_size_bytes,
        time_shift: shifted,
        time_shift_us,
        time_offset_us: opts.ts_shift_us.filter(|_| opts.time_shift),
        events: n,
        events_on: on,
        events_off: n - on,
        triggers,
        unknown_words: stats.unknown_words,
        invalid_words: stats.invalid_words,
        out_of_sensor: stats.out_of_sensor,
        time_wraps: stats.time_wraps,
        t_first_us: t_first,
        t_last_us: t_last,
        t_min_us: (n > 0).then_some(lo),
        t_max_us: (n > 0).then_some(hi),
        duration_s,
        mean_rate_per_s,
        peak_rate_per_s,
        damage: src.damage(),
        damaged: src.damage().is_some_and(|r| r.is_damaged()),
    })
}

/// The first event's time as encoded (no shift): the shift applied is its difference to the
/// shifted first time. Reads only up to the first event.
fn first_unshifted(path: &Path, opts: &OpenOptions) -> Result<Option<i64>> {
    let raw = OpenOptions { time_shift: false, ts_shift_us: None, strict: false, ..*opts };
    let mut src = formats::open(path, &raw)?;
    let mut b = EventBatch::with_capacity(4096);
    while src.next_batch(&mut b, 4096)? {
        if let Some(&t) = b.t.first() {
            return Ok(Some(t));
        }
    }
    Ok(None)
}

fn opt(v: Option<i64>) -> String {
    v.map_or("-".into(), |v| v.to_string())
}

pub fn run(args: InfoArgs, _g: &GlobalOpts) -> Result<()> {
    let opts = args.file.open_options();
    let info = gather(&args.events, &opts)?;
    if let Some(r) = info.damage.filter(|r| r.is_damaged()) {
        super::warn(&r.warning(&args.events));
    }
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let text = if args.json {
        let mut s = serde_json::to_string_pretty(&info)
            .map_err(|e| Error::Runtime(format!("cannot serialise info: {e}")))?;
        s.push('\n');
        s
    } else {
        format!(
            "file            {}\n\
             format          {}\n\
             geometry        {}\n\
             file size       {} bytes\n\
             time shift      {}\n\
             events          {} ({} ON, {} OFF)\n\
             triggers        {}\n\
             ignored words   {} (unknown types, OTHERS, CONTINUED; {} of undefined types)\n\
             out of sensor   {}\n\
             time wraps      {}\n\
             first/last t    {} / {} µs\n\
             time range      {} .. {} µs ({:.6} s)\n\
             mean rate       {}\n\
             peak rate       {}\n\
             damage          {}\n",
            info.file,
            info.format,
            info.geometry,
            info.file_size_bytes,
            {
                let us =
                    info.time_shift_us.map_or("? µs (no events)".into(), |us| format!("{us} µs"));
                let is = |f: formats::Format| info.format == f.name();
                if info.time_offset_us.is_some() {
                    format!("fixed: {us} subtracted")
                } else if !opts.time_shift {
                    "off (--no-time-shift)".into()
                } else if is(formats::Format::Hdf5) {
                    "none (HDF5 times are used as stored; compare first/last t with the annotations)".into()
                } else if is(formats::Format::Dat) {
                    "none (DAT times are used as recorded)".into()
                } else {
                    format!("OpenEB default: {us} subtracted")
                }
            },
            info.events,
            info.events_on,
            info.events_off,
            info.triggers,
            info.unknown_words,
            info.invalid_words,
            info.out_of_sensor,
            info.time_wraps,
            opt(info.t_first_us),
            opt(info.t_last_us),
            opt(info.t_min_us),
            opt(info.t_max_us),
            info.duration_s,
            info.mean_rate_per_s.map_or("-".into(), |r| format!("{r:.0} events/s")),
            if info.duration_s < 1.0 && info.mean_rate_per_s.is_some() {
                format!(
                    "{} events/s (recording shorter than 1 s: its mean rate)",
                    info.peak_rate_per_s
                )
            } else {
                format!("{} events in the busiest 1 s bin", info.peak_rate_per_s)
            },
            match info.damage {
                Some(r) if r.is_damaged() => r.describe(),
                Some(_) => "none seen".into(),
                None => "not checked".into(),
            },
        )
    };
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Error::write("<stdout>", e)),
    }
}
