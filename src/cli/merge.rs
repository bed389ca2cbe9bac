//! `rotorcast merge`: combine the results folders of `eval --shard I/N --out DIR` runs into the
//! table, JSON, CSV and figures a single `eval` over the whole split gives (same sums in the
//! same order, same bootstrap seed).

use super::GlobalOpts;
use crate::error::{Error, Result};
use crate::eval::assemble::{self, Finished, Outputs};
use crate::eval::plots::SequencePlots;
use crate::eval::results_dir::{Manifest, Record, Store};
use crate::eval::BootstrapOptions;
use crate::track::Method;
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Results folders (`eval --out DIR`), one per shard, in any order.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    #[command(flatten)]
    pub outputs: Outputs,
}

/// The methods a results folder's `run.json` names (the first of `dirs`, which `collect`
/// checked the others against); an unknown name is an error naming that file.
pub fn run_methods(m: &Manifest, dirs: &[PathBuf]) -> Result<Vec<Method>> {
    let run_json =
        || dirs.first().map_or_else(|| PathBuf::from("run.json"), |d| d.join("run.json"));
    m.methods
        .iter()
        .map(|n| {
            Method::parse(n)
                .ok_or_else(|| Error::parse(run_json(), 1, format!("unknown method {n:?}")))
        })
        .collect()
}

/// The shard folders' runs must be shares of one run: same split, methods, configuration and
/// bootstrap. Returns the common manifest and each id's record, in split order.
pub fn collect(dirs: &[PathBuf]) -> Result<(Manifest, Vec<Record>)> {
    let mut first: Option<(PathBuf, Manifest)> = None;
    let mut found: BTreeMap<String, (PathBuf, Record)> = BTreeMap::new();
    for dir in dirs {
        let store = Store::open(dir)?;
        let m = store.manifest()?;
        if let Some((d0, m0)) = &first {
            let same = m.ids == m0.ids
                && m.methods == m0.methods
                && m.config == m0.config
                && m.bootstrap_resamples == m0.bootstrap_resamples
                && m.bootstrap_seed == m0.bootstrap_seed
                && m.split == m0.split;
            if !same {
                return Err(Error::Usage(format!(
                    "{} and {} are not shards of the same run (split, methods, configuration or bootstrap differ)",
                    d0.display(),
                    dir.display()
                )));
            }
        }
        for id in &m.shard_ids {
            let path = store.record_path(id);
            let rec = store.record(id)?.ok_or_else(|| {
                Error::read(&path, std::io::Error::new(std::io::ErrorKind::NotFound, format!("sequence {id} of this shard has no result (run unfinished? `eval --resume` completes it)")))
            })?;
            if let Some((other, _)) = found.get(id) {
                return Err(Error::Usage(format!(
                    "sequence {id} is in two shard folders: {} and {}",
                    other.display(),
                    dir.display()
                )));
            }
            found.insert(id.clone(), (dir.clone(), rec));
        }
        if first.is_none() {
            first = Some((dir.clone(), m));
        }
    }
    let (_, m) = first.ok_or_else(|| Error::Usage("give at least one results folder".into()))?;
    let missing: Vec<&str> =
        m.ids.iter().filter(|id| !found.contains_key(*id)).map(String::as_str).collect();
    if !missing.is_empty() {
        return Err(Error::Usage(format!(
            "no shard folder covers sequence(s) {} of split `{}`",
            missing.join(", "),
            m.split
        )));
    }
    let records = m.ids.iter().filter_map(|id| found.remove(id).map(|(_, r)| r)).collect();
    Ok((m, records))
}

pub fn run(args: MergeArgs, _g: &GlobalOpts) -> Result<()> {
    let outputs = args.outputs.clone();
    outputs.check()?;
    let t = Instant::now();
    let (m, records) = collect(&args.dirs)?;
    let methods = run_methods(&m, &args.dirs)?;
    let n_failed = records.iter().filter(|r| r.failure.is_some()).count();
    let total = records.len();
    let finished = Finished {
        split: m.split.clone(),
        records,
        methods: &methods,
        config: m.config,
        boot: BootstrapOptions { resamples: m.bootstrap_resamples, seed: m.bootstrap_seed },
        data_root: m.data_root.as_deref(),
        timings: vec![("merge".to_string(), t.elapsed().as_secs_f64())],
    };
    let records = finished.records.clone();
    let mut ev = assemble::evaluation(finished)?;
    let sp = SequencePlots {
        records: &records,
        methods: &methods,
        config: &m.config,
        open: Default::default(),
        windows: &[],
    };
    assemble::emit(&mut ev, &outputs, Some(&sp))?;
    if ev.sequences.is_empty() {
        return Err(assemble::nothing_scored(&ev));
    }
    if n_failed > 0 {
        return Err(Error::SomeFailed { failed: n_failed, total });
    }
    Ok(())
}
