//! `rotorcast bench`: throughput (events/s) of the decoding and RPM stages on generated
//! FRED-like inputs, each beside a baseline measured in the same run: EVT 3.0 decoding against
//! the `evt3` crate (a build with `--features bench-baselines`), the HDF5 reader and the RPM
//! stage against their own single-thread runs.

use super::GlobalOpts;
use crate::bench::rpm::BenchOptions;
use crate::bench::{self, Figure};
use crate::error::{Error, Result};
use crate::rpm::RpmMethod;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Millions of events for the decoding benches.
    #[arg(long, default_value_t = 20.0)]
    pub decode_millions: f64,
    /// Simulated seconds of the RPM bench's sequence (2 drones, FRED-like background).
    #[arg(long, default_value_t = 4.0)]
    pub rpm_seconds: f64,
    /// Timed runs per setting; the best is reported.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Only these stages (comma-separated: decode, rpm, host, gpu). `host`: decode + job
    /// building alone beside the whole paper stage, from EVT 3.0 (sequential and parallel
    /// reader) and HDF5 files of the RPM bench's scene. `gpu`: the RPM stages alone on the CPU
    /// and on the GPU over the same batches (with `--backend auto`, a hardware adapter only;
    /// `--backend gpu` also benches a software adapter such as lavapipe).
    #[arg(long, default_value = "decode,rpm,host,gpu")]
    pub only: String,
    /// Also write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: BenchArgs, g: &GlobalOpts) -> Result<()> {
    let stages: Vec<&str> = args.only.split(',').map(str::trim).collect();
    if let Some(bad) = stages.iter().find(|s| !["decode", "rpm", "host", "gpu"].contains(s)) {
        return Err(Error::Usage(format!(
            "--only: unknown stage {bad:?} (decode, rpm, host, gpu)"
        )));
    }
    if !(args.decode_millions > 0.0 && args.rpm_seconds > 0.0) {
        return Err(Error::Usage("--decode-millions and --rpm-seconds must be positive".into()));
    }
    let threads = rayon::current_num_threads();
    if !g.quiet {
        eprintln!("bench: {threads} thread(s), {} repeats (best wall time reported)", args.repeats);
    }
    let mut figs: Vec<Figure> = Vec::new();
    if stages.contains(&"decode") {
        if !bench::decode::BASELINES && !g.quiet {
            eprintln!(
                "bench: the evt3 crate's baseline row is left out: this binary was built without \
                 `--features bench-baselines`"
            );
        }
        figs.extend(bench::decode::run((args.decode_millions * 1e6) as usize, args.repeats)?);
    }
    // The RPM rows: one thread (the baseline) and, on a machine with more, all of them.
    let thread_counts = if threads > 1 { vec![1, threads] } else { vec![1] };
    if stages.contains(&"rpm") {
        let o = BenchOptions {
            seconds: args.rpm_seconds,
            threads: thread_counts.clone(),
            methods: vec![RpmMethod::Paper, RpmMethod::Refined],
            repeats: args.repeats,
            ..BenchOptions::default()
        };
        for f in crate::bench::rpm::run(&o)? {
            let method = format!("{:?}", f.method).to_lowercase();
            figs.push(Figure {
                stage: "rpm".into(),
                variant: format!(
                    "{method} ({} thread{})",
                    f.threads,
                    if f.threads == 1 { "" } else { "s" }
                ),
                events: f.events,
                seconds: f.seconds,
                baseline: f.method == RpmMethod::Paper && f.threads == 1,
                ..Figure::default()
            });
        }
    }
    if stages.contains(&"host") {
        let o = BenchOptions {
            seconds: args.rpm_seconds,
            threads: thread_counts.clone(),
            repeats: args.repeats,
            ..BenchOptions::default()
        };
        for f in crate::bench::rpm::run_host(&o)? {
            use crate::bench::rpm::{HostWork, Reader};
            let reader = match f.reader {
                Reader::Evt3Sequential => "evt3 sequential reader, read then build (before)",
                Reader::Evt3Parallel => "evt3 parallel reader, overlapped",
                Reader::Hdf5 => "hdf5 reader, overlapped",
            };
            figs.push(Figure {
                stage: match f.work {
                    HostWork::Decode => "decode alone".into(),
                    HostWork::HostSide => "host side (decode+jobs)".into(),
                    HostWork::Stages => "rpm paper from file".into(),
                    HostWork::Copies => "machine check".into(),
                },
                variant: if f.work == HostWork::Copies {
                    // Its ratio to the baseline is the cores the other rows really had.
                    format!(
                        "evt3 decoding on 1 thread, {} at once (the cores this machine gives now)",
                        f.threads
                    )
                } else {
                    format!(
                        "{reader}{} ({} thread{})",
                        if f.scalar_loops { ", scalar loops" } else { "" },
                        f.threads,
                        if f.threads == 1 { "" } else { "s" }
                    )
                },
                events: f.events,
                seconds: f.seconds,
                baseline: f.threads == 1
                    && (f.reader == Reader::Evt3Sequential || f.work == HostWork::Copies),
                ..Figure::default()
            });
        }
    }
    let mut work = String::new();
    if stages.contains(&"gpu") {
        let (f, w) = gpu_figures(&args, g)?;
        figs.extend(f);
        work = w;
    }
    print!("{}", bench::format_table(&figs));
    print!("{work}");
    if let Some(p) = &args.json {
        let text = serde_json::to_string_pretty(&figs)
            .map_err(|e| Error::Runtime(format!("bench JSON: {e}")))?;
        std::fs::write(p, text).map_err(|e| Error::write(p, e))?;
    }
    Ok(())
}

/// The RPM stages alone over the same prebuilt batches: CPU (all threads, the baseline) and
/// GPU, with the GPU's upload, compute and readback shown as their own rows (events/s over
/// each phase's time alone).
fn gpu_figures(args: &BenchArgs, g: &GlobalOpts) -> Result<(Vec<Figure>, String)> {
    // `gpu` without an adapter is an error here too; `auto` without a hardware one skips.
    let stages = super::backend::open_stages(&GlobalOpts { quiet: true, ..g.clone() })?;
    let Some(gpu) = stages.gpu() else {
        if !g.quiet {
            eprintln!(
                "bench: gpu rows skipped ({}; --backend gpu also benches software adapters)",
                stages.describe()
            );
        }
        return Ok((Vec::new(), String::new()));
    };
    if !g.quiet {
        eprintln!("bench: gpu rows on adapter: {}", gpu.adapter());
        eprintln!("bench: {}", stages.describe());
    }
    let o = BenchOptions { seconds: args.rpm_seconds, ..BenchOptions::default() };
    let input = crate::bench::rpm::BenchInput::generate(&o);
    // The CPU's batches (every job taken on the host) and the GPU's (ranged where it takes them).
    let batches = crate::bench::gpu::build_batches(&input, gpu, false)?;
    let gpu_batches = crate::bench::gpu::build_batches(&input, gpu, true)?;
    let mut figs = Vec::new();
    // The kernel column is as wide as the longest kernel name, so the rows line up.
    let wk = crate::gpu::Kernel::ALL
        .iter()
        .map(|k| k.name().len())
        .max()
        .unwrap_or(0)
        .max("gpu kernel".len());
    let mut work = format!(
        "\n{:<8} {:<wk$} {:>10} {:>12} {:>14} {:>14} {:>14}\n",
        "method", "gpu kernel", "dispatches", "workgroups", "items", "items/group", "longest chain"
    );
    let threads = rayon::current_num_threads();
    for method in [RpmMethod::Paper, RpmMethod::Refined] {
        let f = crate::bench::gpu::run(&input, &batches, &gpu_batches, gpu, method, args.repeats)?;
        let m = format!("{method:?}").to_lowercase();
        let row = |variant: String, seconds: f64, baseline: bool| Figure {
            stage: format!("{m} stages"),
            variant,
            events: f.events,
            seconds,
            baseline,
            ..Figure::default()
        };
        figs.push(row(format!("{m}, cpu ({threads} threads)"), f.cpu_seconds, true));
        figs.push(row(format!("{m}, gpu total"), f.gpu_seconds, false));
        figs.push(row(format!("{m}, gpu upload"), f.gpu.upload.as_secs_f64(), false));
        figs.push(row(format!("{m}, gpu compute"), f.gpu.compute.as_secs_f64(), false));
        figs.push(row(format!("{m}, gpu readback"), f.gpu.readback.as_secs_f64(), false));
        if let Some((dt, _)) = f.host_taken {
            figs.push(row(format!("{m}, gpu total (jobs taken on the host)"), dt, false));
        }
        for k in crate::gpu::Kernel::ALL {
            let dt = f.profiled.kernels[k as usize].as_secs_f64();
            let w = f.profiled.work[k as usize];
            if dt > 0.0 {
                figs.push(Figure {
                    workgroups: Some(w.workgroups),
                    longest_chain: Some(w.longest_chain),
                    ..row(format!("{m}, gpu {} (profiled)", k.name()), dt, false)
                });
            }
            if w.dispatches > 0 {
                work.push_str(&format!(
                    "{:<8} {:<wk$} {:>10} {:>12} {:>14} {:>14.1} {:>14}\n",
                    m,
                    k.name(),
                    w.dispatches,
                    w.workgroups,
                    w.items,
                    w.items as f64 / w.workgroups.max(1) as f64,
                    w.longest_chain
                ));
            }
        }
        work.push_str(&format!(
            "{m}: upload {:.2} bytes and {:.2} event slots per file event ({} bytes); {} groups, {} jobs on the CPU fallback\n",
            f.gpu.upload_bytes as f64 / f.events.max(1) as f64,
            f.gpu.events as f64 / f.events.max(1) as f64,
            f.gpu.upload_bytes,
            f.gpu.groups,
            f.gpu.cpu_fallback_jobs
        ));
        let per_event = |n: u64| n as f64 / f.events.max(1) as f64;
        work.push_str(&format!(
            "{m}: host copies {:.2} per file event building the GPU's batches, {:.2} building the CPU's (every job taken on the host)\n",
            per_event(f.host_copies),
            per_event(f.host_copies_host_taken),
        ));
        if let Some((_, t)) = f.host_taken {
            work.push_str(&format!(
                "{m}: with every job taken on the host the GPU uploads {:.2} bytes and {:.2} event slots per file event ({} bytes)\n",
                per_event(t.upload_bytes),
                per_event(t.events),
                t.upload_bytes
            ));
        }
        if !g.quiet {
            eprintln!(
                "bench: {m}: {} batches, {} jobs, {} event copies; gpu {} groups, {} jobs on the CPU fallback",
                f.batches, f.jobs, f.assigned, f.gpu.groups, f.gpu.cpu_fallback_jobs
            );
        }
    }
    let slots: u64 = gpu_batches.batches.iter().map(|b| b.events.len() as u64).sum();
    work.push_str(&format!(
        "(items: event slots for job_take, freq_map and the sort, map cells for the threshold and the cell walks, elements for the scans, bins for the select; {slots} event slots in {} batches)\n",
        gpu_batches.batches.len(),
    ));
    Ok((figs, work))
}
