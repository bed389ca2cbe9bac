//! From per-sequence records to the reports, the same way for `eval` and `merge`: results in
//! split order (the order sums and the bootstrap see them), failures listed, provenance from the
//! records, every output staged and renamed into place together.

use crate::error::{Error, Result};
use crate::eval::output_path::Staged;
use crate::eval::results_dir::Record;
use crate::eval::{report, BootstrapOptions, Evaluation};
use crate::track::{Method, TrackConfig};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a finished run (or a merge of shard runs) reports.
pub struct Finished<'a> {
    pub split: String,
    /// Records in split order.
    pub records: Vec<Record>,
    pub methods: &'a [Method],
    pub config: TrackConfig,
    pub boot: BootstrapOptions,
    pub data_root: Option<&'a Path>,
    pub timings: Vec<(String, f64)>,
}

/// Build the evaluation, also when no sequence was scored (its reports then list the
/// failures; [`nothing_scored`] is the error the caller ends with).
pub fn evaluation(f: Finished) -> Result<Evaluation> {
    let mut results = Vec::new();
    let mut failed = Vec::new();
    let dir = PathBuf::from("<record>");
    for r in &f.records {
        match (&r.failure, r.result(&dir)?) {
            (Some(why), _) => failed.push(why.clone()),
            (None, Some(res)) => results.push(res),
            (None, None) => {}
        }
    }
    let t = Instant::now();
    let methods = crate::eval::summarise(&results, f.methods, f.boot);
    let mut timings = f.timings;
    timings.push(("summary+bootstrap".to_string(), t.elapsed().as_secs_f64()));
    let refs: Vec<&Record> = f.records.iter().collect();
    let provenance = crate::eval::provenance::build(f.data_root, &f.config, f.methods, &refs);
    let damage =
        f.records.iter().filter_map(|r| Some((r.id.clone(), r.input.damage.clone()?))).collect();
    let coverage = f
        .records
        .iter()
        .filter_map(|r| Some((r.id.clone(), r.input.rpm_coverage.clone()?)))
        .collect();
    Ok(Evaluation {
        split: f.split,
        sequences: results,
        methods,
        timings,
        config: f.config,
        failed,
        provenance,
        damage,
        coverage,
    })
}

/// The error of a run that scored no sequence, naming each failure (exit 2).
pub fn nothing_scored(ev: &Evaluation) -> Error {
    let list: Vec<String> = ev.failed.iter().map(|x| format!("{}: {}", x.id, x.error)).collect();
    Error::NothingScored(list.join("; "))
}

/// Where the reports go (`--json`, `--csv`, `--plots`; the same options on `eval` and `merge`).
#[derive(Clone, Debug, Default, clap::Args)]
pub struct Outputs {
    /// Write the results as JSON (`-` for stdout).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write per-sequence CSV here, and per-window CSV beside it as `<stem>.windows.csv`.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write the figures (PNG and SVG) into this folder.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Not an option: a host that reads the JSON (the Python module) prints no table.
    #[arg(skip)]
    pub no_table: bool,
}

impl Outputs {
    /// Check every path before any computation.
    pub fn check(&self) -> Result<()> {
        use crate::eval::output_path::{check_dir, check_file};
        if let Some(p) = &self.json {
            check_file(p, "--json")?;
        }
        if let Some(p) = &self.csv {
            if p == Path::new("-") {
                return Err(Error::Usage("--csv -: the CSV writes two files; give a path".into()));
            }
            check_file(p, "--csv")?;
        }
        if let Some(d) = &self.plots {
            check_dir(d, "--plots")?;
        }
        Ok(())
    }
}

/// Print the table (to stderr when the JSON goes to stdout) and write every output; with
/// `seq_plots`, the per-sequence figures too. With no scored sequence, the table is only the
/// failure list, and the JSON and CSV still record the failures (a shard of a cluster run
/// whose sequences all failed is finished, and `merge` reads it); there are no figures.
pub fn emit(
    ev: &mut Evaluation,
    out: &Outputs,
    seq_plots: Option<&crate::eval::plots::SequencePlots>,
) -> Result<()> {
    let json_to_stdout = out.json.as_deref() == Some(Path::new("-"));
    let replaced: usize = ev.sequences.iter().map(|s| s.replaced).sum();
    let scored = !ev.sequences.is_empty();
    let text = if scored {
        format!(
            "{}Annotation lines replaced by a later line for the same frame: {replaced}\n",
            report::table(ev)
        )
    } else {
        report::failure_list(ev)
    };
    let t = Instant::now();
    let mut set = Staged::default();
    if let Some(p) = &out.csv {
        report::stage_csv(ev, p, &windows_csv_path(p), &mut set)?;
    }
    if let (Some(dir), true) = (&out.plots, scored) {
        crate::eval::plots::stage_plots(ev, dir, &mut set)?;
        if let Some(sp) = seq_plots {
            crate::eval::plots::stage_sequence_plots(sp, dir, &mut set)?;
        }
    }
    ev.timings.push(("write".to_string(), t.elapsed().as_secs_f64()));
    if let Some(p) = &out.json {
        set.add(p, &report::json_bytes(ev)?)?;
    }
    set.commit()?;
    // Printed after the files are in place, so that a closed stdout (`| head`) loses nothing.
    if out.no_table {
        return Ok(());
    }
    let times: Vec<String> = ev.timings.iter().map(|(k, v)| format!("{k} {v:.3} s")).collect();
    say(&format!("{text}Time per stage: {}\n", times.join(", ")), json_to_stdout)
}

fn say(text: &str, to_stderr: bool) -> Result<()> {
    if to_stderr {
        eprint!("{text}");
        Ok(())
    } else {
        crate::eval::output_path::print(text)
    }
}

/// `out.csv` → `out.windows.csv`.
pub fn windows_csv_path(p: &Path) -> PathBuf {
    let stem = p.file_stem().map_or("eval".into(), |s| s.to_string_lossy().to_string());
    p.with_file_name(format!("{stem}.windows.csv"))
}
