//! Propeller RPM per (track, annotated frame): DESIGN.md §4.
//!
//! Events stream once through a [`jobs::JobBuilder`], which hands out batches of finished jobs
//! (box, window, the job's events); the per-job stages of [`cpu`] (`freq_map`, `threshold`,
//! `period_hist`) and an estimator ([`peak`] for the paper's, [`refined`] for ours) turn each
//! job into one [`RpmEstimate`]. Jobs of a batch run in parallel (rayon); every job is
//! independent, so results do not depend on the thread count.


pub mod accuracy;
pub mod bench;
pub mod config;
pub mod cpu;
pub mod jobs;
pub mod output;
pub mod peak;
pub mod refined;
pub mod rotors;

pub use config::RpmConfig;
pub use jobs::{BuildStats, JobBatch, JobBuilder, JobDesc, JobEvent, JobMeta, StageParams};

use crate::error::Result;
use crate::events::{EventBatch, EventSource, DEFAULT_BATCH};
use crate::fred::annotations::Annotations;
use cpu::{Threshold, WalkState};
use rayon::prelude::*;

/// Which estimator turns a job's intervals into an RPM.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RpmMethod {
    /// The paper's: histogram peak bin centre (DESIGN.md §4). Never changes.
    #[default]
    Paper,
    /// µs-resolution median around a harmonic-checked mode, over a period-adaptive window.
    Refined,
}

/// One rotor of a job (with `per_rotor`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RotorEstimate {
    /// Centre on the sensor, pixels.
    pub cx: f64,
    pub cy: f64,
    pub pixels: u32,
    pub rpm: Option<f64>,
    /// ΣH of the rotor's own histogram.
    pub samples: u32,
}

/// A job's intermediate results, kept with `keep_plots`.
#[derive(Clone, Debug, PartialEq)]
pub struct JobPlot {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    /// `F`, row-major over the box.
    pub freq_map: Vec<u32>,
    /// `H` (the paper's histogram over all propeller pixels).
    pub hist: Vec<u32>,
    /// Rotor label per pixel ([`rotors::NONE`] for none), with `per_rotor`.
    pub rotor_labels: Option<Vec<u8>>,
}

/// The output row of one job.
#[derive(Clone, Debug, PartialEq)]
pub struct RpmEstimate {
    pub track_id: u32,
    pub k: i64,
    /// `t_k` in seconds.
    pub time_s: f64,
    /// `None` when `samples < min_samples` or the box is empty.
    pub rpm: Option<f64>,
    /// `ΣH`.
    pub samples: u32,
    /// Blade-passage period behind `rpm`, µs.
    pub period_us: Option<f64>,
    /// The paper's peak bin `b*` (for every method).
    pub peak_bin: Option<u32>,
    /// Refined method only: share of intervals near the estimated period.
    pub confidence: Option<f64>,
    pub threshold: Threshold,
    /// Job events in the window `W` (both polarities, whole box).
    pub window_events: u32,
    pub blades: u32,
    /// With `per_rotor`: one entry per rotor found, in grid order.
    pub rotors: Vec<RotorEstimate>,
    pub plot: Option<JobPlot>,
}

/// Scratch buffers reused across the jobs a worker runs.
#[derive(Default)]
pub struct JobScratch {
    map: Vec<u32>,
    counts: Vec<u32>,
    walk: WalkState,
    hist: Vec<u32>,
    refined: refined::RefinedScratch,
}

/// Run one job of a batch.
pub fn process_job(batch: &JobBatch, i: usize, cfg: &RpmConfig, method: RpmMethod, s: &mut JobScratch) -> RpmEstimate {
    let desc = &batch.jobs[i];
    let meta = &batch.meta[i];
    let params = &batch.params;
    let events = batch.job_events(i);
    let pixels = desc.pixels();
    s.map.resize(pixels, 0);
    s.hist.resize(params.bins as usize, 0);
    cpu::freq_map(events, params, &mut s.map);
    let thr = cpu::threshold(&s.map, params.percentile, &mut s.counts);
    cpu::period_hist(events, params, &s.map, &thr, &mut s.walk, &mut s.hist);
    let paper = peak::paper_estimate(&s.hist, params, meta.blades);
    let window_events = s.map.iter().sum();
    let mut est = RpmEstimate {
        track_id: meta.track_id,
        k: meta.k,
        time_s: meta.t_k as f64 / 1e6,
        rpm: paper.rpm,
        samples: paper.samples,
        period_us: paper.period_us,
        peak_bin: paper.peak_bin,
        confidence: None,
        threshold: thr,
        window_events,
        blades: meta.blades,
        rotors: Vec::new(),
        plot: None,
    };
    // The refined method picks its own (larger) propeller set; the paper's stays as defined.
    let rotor_thr = match method {
        RpmMethod::Paper => thr,
        RpmMethod::Refined => cpu::threshold(&s.map, cfg.refined.percentile, &mut s.counts),
    };
    let split = (cfg.per_rotor || method == RpmMethod::Refined)
        .then(|| rotors::split_rotors(&s.map, desc.width, cfg.rotors, |f| rotor_thr.is_propeller(f)));
    if method == RpmMethod::Refined {
        let map = &s.map;
        let rs = &mut s.refined;
        refined::burst_intervals(events, params, pixels, &mut rs.bursts, |i| rotor_thr.is_propeller(map[i]), &mut rs.intervals);
        let n_rotors = split.as_ref().map_or(0, |sp| sp.centres.len());
        let labels = split.as_ref().map(|sp| sp.labels.as_slice());
        let r = refined::refined_estimate(&rs.intervals, labels, n_rotors, params, &cfg.refined, meta.blades, paper.samples);
        (est.rpm, est.period_us, est.confidence) = (r.rpm, r.period_us, r.confidence);
    }
    if cfg.per_rotor {
        if let Some(split) = &split {
            est.rotors = rotor_estimates(events, params, desc, meta.blades, method, split, cfg, s);
        }
    }
    if cfg.keep_plots {
        est.plot = Some(JobPlot {
            x0: desc.x0,
            y0: desc.y0,
            width: desc.width,
            height: desc.height,
            freq_map: s.map.clone(),
            hist: s.hist.clone(),
            rotor_labels: split.map(|sp| sp.labels),
        });
    }
    est
}

/// Each rotor's RPM with the job's method: the paper's over the rotor's own histogram, or the
/// refined period of the rotor's burst intervals (already in `s.refined.intervals`).
#[allow(clippy::too_many_arguments)] // the job's pieces, passed apart to keep borrows disjoint
fn rotor_estimates(
    events: &[JobEvent],
    params: &StageParams,
    desc: &JobDesc,
    blades: u32,
    method: RpmMethod,
    split: &rotors::RotorSplit,
    cfg: &RpmConfig,
    s: &mut JobScratch,
) -> Vec<RotorEstimate> {
    let n = split.centres.len();
    let bins = params.bins as usize;
    let mut hists = vec![0u32; n * bins];
    let labels = &split.labels;
    cpu::for_each_period(events, params, labels.len(), &mut s.walk, |i| labels[i] != rotors::NONE, |i, _, delta| {
        hists[labels[i] as usize * bins + (delta / params.bin_us) as usize] += 1;
    });
    (0..n)
        .map(|r| {
            let hist = &hists[r * bins..(r + 1) * bins];
            let paper = peak::paper_estimate(hist, params, blades);
            let rpm = match method {
                RpmMethod::Paper => paper.rpm,
                RpmMethod::Refined => {
                    let mine: Vec<refined::Interval> = s
                        .refined
                        .intervals
                        .iter()
                        .copied()
                        .filter(|iv| labels[iv.pixel as usize] as usize == r)
                        .collect();
                    if paper.samples >= params.min_samples.max(1) {
                        refined::period_at_tk(&mine, params, &cfg.refined).map(|p| peak::rpm_from_period_us(p, blades))
                    } else {
                        None
                    }
                }
            };
            RotorEstimate {
                cx: desc.x0 as f64 + split.centres[r].0,
                cy: desc.y0 as f64 + split.centres[r].1,
                pixels: split.sizes[r],
                rpm,
                samples: paper.samples,
            }
        })
        .collect()
}

/// Run every job of a batch, in parallel, results in job order.
pub fn process_batch(batch: &JobBatch, cfg: &RpmConfig, method: RpmMethod) -> Vec<RpmEstimate> {
    (0..batch.len())
        .into_par_iter()
        .with_min_len(1)
        .map_init(JobScratch::default, |s, i| process_job(batch, i, cfg, method, s))
        .collect()
}

/// Where a streaming estimate stands, for progress bars.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Progress {
    pub events_read: u64,
    pub jobs_done: u64,
    pub jobs_total: u64,
}

/// RPM for every (track, annotated frame) of a sequence: one row per job, in (t_k, track) order.
pub fn estimate_sequence(
    source: &mut dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
    method: RpmMethod,
) -> Result<Vec<RpmEstimate>> {
    Ok(estimate_sequence_with(source, annotations, cfg, method, &mut |_| {})?.0)
}

/// [`estimate_sequence`] with a progress callback (called after each batch) and the build counters.
///
/// Reading and job building of the next events overlap with the previous batch's jobs.
pub fn estimate_sequence_with(
    source: &mut dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
    method: RpmMethod,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Vec<RpmEstimate>, BuildStats)> {
    cfg.validate()?;
    let plan = jobs::plan_jobs(annotations, source.geometry(), cfg);
    jobs::check_plan(&plan)?;
    let jobs_total = plan.len() as u64;
    let mut builder = JobBuilder::new(plan, cfg);
    // Double buffer: the source decodes `next` while the builder takes `cur`.
    let mut cur = EventBatch::with_capacity(DEFAULT_BATCH);
    let mut next = EventBatch::with_capacity(DEFAULT_BATCH);
    let mut have_cur = read_batch(source, &mut cur)?;
    let mut out: Vec<RpmEstimate> = Vec::with_capacity(jobs_total as usize);
    let mut pending: Option<JobBatch> = None;
    let mut exhausted = false;
    while !exhausted || pending.is_some() {
        let work = pending.take();
        let (done, next_batch) = rayon::join(
            || work.map(|b| (process_batch(&b, cfg, method), b)),
            || -> Result<Option<JobBatch>> {
                while !exhausted {
                    // Finished jobs beyond one batch go out before more is read.
                    if let Some(b) = builder.take_batch(false) {
                        return Ok(Some(b));
                    }
                    if have_cur {
                        let (more, ()) = rayon::join(|| read_batch(source, &mut next), || builder.push(&cur));
                        std::mem::swap(&mut cur, &mut next);
                        have_cur = more?;
                    } else {
                        builder.finish();
                        exhausted = true;
                    }
                    if let Some(b) = builder.take_batch(exhausted) {
                        return Ok(Some(b));
                    }
                }
                Ok(builder.take_batch(true))
            },
        );
        if let Some((rows, used)) = done {
            builder.recycle(used);
            out.extend(rows);
            progress(Progress {
                events_read: builder.stats().events_seen,
                jobs_done: out.len() as u64,
                jobs_total,
            });
        }
        pending = next_batch?;
    }
    Ok((out, builder.stats()))
}

/// The source's next batch; triggers are drained and dropped (RPM does not use them), so a
/// file of triggers holds one batch's worth, not all of them.
fn read_batch(source: &mut dyn EventSource, batch: &mut EventBatch) -> Result<bool> {
    let more = source.next_batch(batch, DEFAULT_BATCH)?;
    drop(source.take_triggers());
    Ok(more)
}
