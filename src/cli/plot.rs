//! `rotorcast plot`: the figures of saved results (one or more `eval --out DIR` folders, e.g.
//! the shards of one run), without recomputing: boxplots, error versus horizon, trajectory
//! overlays for chosen windows over the event frame, RPM over time.

use super::GlobalOpts;
use crate::error::Result;
use crate::eval::assemble::{self, Finished};
use crate::eval::output_path::{check_dir, Staged};
use crate::eval::plots::{self, SequencePlots};
use crate::eval::BootstrapOptions;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Results folders (`eval --out DIR`; several: the shards of one run).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Folder for the figures (PNG and SVG).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Window to overlay, `SEQUENCE:TRACK:K` (repeatable); default a typical window (median
    /// kalman FDE at 0.8 s) of each of the first three sequences.
    #[arg(long = "window", value_name = "SEQ:TRACK:K", value_parser = window_arg)]
    pub windows: Vec<(String, u32, i64)>,
}

fn window_arg(s: &str) -> std::result::Result<(String, u32, i64), String> {
    let parts: Vec<&str> = s.split(':').collect();
    match parts.as_slice() {
        [id, t, k] => Ok((
            id.to_string(),
            t.parse().map_err(|_| format!("track {t:?} is not a number"))?,
            k.parse().map_err(|_| format!("frame {k:?} is not a number"))?,
        )),
        _ => Err(format!("{s:?}: expected SEQUENCE:TRACK:K, e.g. 60:0:120")),
    }
}

pub fn run(args: PlotArgs, g: &GlobalOpts) -> Result<()> {
    check_dir(&args.out, "--out")?;
    let (m, records) = super::merge::collect(&args.dirs)?;
    let methods = super::merge::run_methods(&m, &args.dirs)?;
    let finished = Finished {
        split: m.split.clone(),
        records: records.clone(),
        methods: &methods,
        config: m.config,
        boot: BootstrapOptions { resamples: m.bootstrap_resamples, seed: m.bootstrap_seed },
        data_root: m.data_root.as_deref(),
        timings: Vec::new(),
    };
    let ev = assemble::evaluation(finished)?;
    if ev.sequences.is_empty() {
        return Err(assemble::nothing_scored(&ev));
    }
    let mut set = Staged::default();
    let mut paths = plots::stage_plots(&ev, &args.out, &mut set)?;
    let sp = SequencePlots {
        records: &records,
        methods: &methods,
        config: &m.config,
        open: Default::default(),
        windows: &args.windows,
    };
    paths.extend(plots::stage_sequence_plots(&sp, &args.out, &mut set)?);
    set.commit()?;
    if !g.quiet {
        eprintln!("rotorcast: {} figure files in {}", paths.len(), args.out.display());
    }
    Ok(())
}
