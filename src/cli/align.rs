//! `rotorcast align --sequence DIR | --events FILE --boxes FILE [--json]`: the
//! `--event-time-offset-us` that puts an event file on its annotations' clock, estimated from
//! the data (`fred::align`): where the boxes are, the events must be.

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::fred::align::{estimate_offset, AlignOptions, Alignment};
use crate::fred::annotations::{self, ParseOptions};
use crate::fred::sequence::{AnnotationFile, Sequence};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct AlignArgs {
    /// A FRED sequence folder (its event file and `coordinates.txt`).
    #[arg(long, required_unless_present = "events", conflicts_with_all = ["events", "boxes"])]
    pub sequence: Option<PathBuf>,
    /// Event file (EVT 3.0 / 2.0 / 2.1 .raw, .dat, Prophesee .hdf5).
    #[arg(long, requires = "boxes")]
    pub events: Option<PathBuf>,
    /// FRED `coordinates.txt` with the boxes.
    #[arg(long)]
    pub boxes: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Sensor geometry WxH, for files whose header does not say.
    #[arg(long, value_name = "WxH", value_parser = super::info::geometry_arg)]
    pub geometry: Option<crate::events::Geometry>,
}

pub fn run(args: AlignArgs, _g: &GlobalOpts) -> Result<()> {
    // The times as the file stores them: the offset found replaces every other shift.
    let opts = crate::formats::OpenOptions {
        time_shift: false,
        geometry: args.geometry,
        ts_shift_us: None,
        strict: false,
    };
    let (events, boxes) = match (&args.sequence, &args.events, &args.boxes) {
        (Some(dir), _, _) => {
            let seq = Sequence::open(dir, AnnotationFile::Coordinates)?;
            let events = seq.events.clone().ok_or_else(|| {
                Error::read(
                    dir.join("Event"),
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "no events.hdf5 or events.raw to align",
                    ),
                )
            })?;
            (events, seq.annotations.clone())
        }
        (None, Some(e), Some(b)) => (e.clone(), b.clone()),
        _ => return Err(Error::Usage("give --sequence DIR, or --events FILE --boxes FILE".into())),
    };
    let ann = annotations::read(&boxes, ParseOptions::default())?;
    let mut source = crate::formats::open(&events, &opts)?;
    let a = estimate_offset(source.as_mut(), &ann, &events, &AlignOptions::default())?;
    let text = if args.json {
        serde_json::to_string_pretty(&a)
            .map_err(|e| Error::Runtime(format!("cannot serialise the alignment: {e}")))?
            + "\n"
    } else {
        describe(&a, &events)
    };
    crate::eval::output_path::print(&text)
}

fn s(us: i64) -> String {
    format!("{:.3} s", us as f64 * 1e-6)
}

/// The report: both time ranges, the offset with its resolution and evidence, and the option.
pub fn describe(a: &Alignment, events: &std::path::Path) -> String {
    let runner_up =
        a.runner_up.map_or("no other candidate more than 1 s away".to_string(), |(d, c)| {
            format!("next best {c:.3} at {}", s(d))
        });
    format!(
        "events       {} .. {} in {} ({} events, times as stored)\n\
         annotations  {} .. {}\n\
         offset       {} (± {}): contrast {:.3} inside the boxes against rings around them over {} frames; {runner_up}\n\
         confidence   {}\n\
         use          --event-time-offset-us {}{}\n",
        s(a.events_us.0),
        s(a.events_us.1),
        events.display(),
        a.events,
        s(a.annotations_us.0),
        s(a.annotations_us.1),
        s(a.offset_us),
        s(a.resolution_us),
        a.contrast,
        a.frames,
        if a.confident { "high" } else { "low: the boxes barely stand out at any offset (a still drone, or boxes over the whole view); check the result on a plot" },
        a.offset_us,
        if a.confident { "" } else { " (only once a plot confirms it)" },
    )
}
