//! Propeller RPM per (track, annotated frame): docs/method.md §2.
//!
//! Events stream once through a [`jobs::JobBuilder`], which hands out batches of finished jobs
//! (box, window, the job's events); the per-job stages of [`cpu`] (`freq_map`, `threshold`,
//! `period_hist`) and an estimator ([`peak`] for the paper's, [`refined`] for ours) turn each
//! job into one [`RpmEstimate`]. Jobs of a batch run in parallel (rayon); every job is
//! independent, so results do not depend on the thread count.

pub mod config;
pub mod cpu;
pub mod jobs;
pub mod output;
pub mod peak;
pub mod refined;
pub mod rotors;

pub use config::RpmConfig;
pub use jobs::{
    BuildStats, JobBatch, JobBuilder, JobDesc, JobEvent, JobMeta, JobRange, KeptEvent, StageParams,
};

use crate::error::Result;
use crate::events::{EventBatch, EventSource, DEFAULT_BATCH};
use crate::fred::annotations::Annotations;
use cpu::{Threshold, WalkState};
use rayon::prelude::*;

/// Which estimator turns a job's intervals into an RPM.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RpmMethod {
    /// The paper's: histogram peak bin centre (docs/method.md §2). Never changes.
    #[default]
    Paper,
    /// Burst-centre intervals at µs resolution per rotor: a harmonic-checked mode, then a
    /// least-squares line over the intervals of a fixed 25 ms before t_k (the whole window
    /// when that holds too few), read at t_k.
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
    rotor_hists: Vec<u32>,
    refined: refined::RefinedScratch,
}

/// What the per-job stages hand the estimators, however they were computed (the CPU stages of
/// [`cpu`] or the GPU kernels of [`crate::gpu`]). The estimators themselves (peak pick, the
/// refined fit, the k-means rotor split) always run on the CPU, on these values.
pub struct StageOutputs<'a> {
    /// `F` over the box; `None` when it was not needed (paper method, no rotors, no plots).
    pub map: Option<&'a [u32]>,
    pub thr: Threshold,
    /// `ΣF`: the job's events in the window.
    pub window_events: u32,
    /// `H`.
    pub hist: &'a [u32],
    /// The threshold that selects the rotor-split and refined pixels (the paper's `τ`, or the
    /// refined percentile's).
    pub rotor_thr: Threshold,
    /// Refined method only: burst intervals in the CPU walk's order.
    pub intervals: &'a [refined::Interval],
}

/// Whether a job needs its rotor split (and so its map) for this configuration.
pub fn needs_split(cfg: &RpmConfig, method: RpmMethod) -> bool {
    cfg.per_rotor || method == RpmMethod::Refined
}

/// The threshold a method selects its rotor/refined pixels with, given the paper's.
pub fn rotor_threshold(
    map: &[u32],
    thr: Threshold,
    cfg: &RpmConfig,
    method: RpmMethod,
    scratch: &mut Vec<u32>,
) -> Threshold {
    match method {
        RpmMethod::Paper => thr,
        RpmMethod::Refined => cpu::threshold(map, cfg.refined.percentile, scratch),
    }
}

/// The k-means rotor split of a job's map, when the configuration needs one.
pub fn split_for(
    map: &[u32],
    width: u32,
    rotor_thr: Threshold,
    cfg: &RpmConfig,
    method: RpmMethod,
) -> Option<rotors::RotorSplit> {
    needs_split(cfg, method)
        .then(|| rotors::split_rotors(map, width, cfg.rotors, |f| rotor_thr.is_propeller(f)))
}

/// Run one job of a batch on the CPU.
pub fn process_job(
    batch: &JobBatch,
    i: usize,
    cfg: &RpmConfig,
    method: RpmMethod,
    s: &mut JobScratch,
) -> RpmEstimate {
    let desc = &batch.jobs[i];
    let params = &batch.params;
    let events = &*batch.job_events(i);
    let pixels = desc.pixels();
    s.map.resize(pixels, 0);
    s.hist.resize(params.bins as usize, 0);
    cpu::freq_map(events, params, &mut s.map);
    let thr = cpu::threshold(&s.map, params.percentile, &mut s.counts);
    cpu::period_hist(events, params, &s.map, &thr, &mut s.walk, &mut s.hist);
    // The refined method picks its own (larger) propeller set; the paper's stays as defined.
    let rotor_thr = rotor_threshold(&s.map, thr, cfg, method, &mut s.counts);
    let split = split_for(&s.map, desc.width, rotor_thr, cfg, method);
    let rs = &mut s.refined;
    rs.intervals.clear();
    if method == RpmMethod::Refined {
        let map = &s.map;
        refined::burst_intervals(
            events,
            params,
            pixels,
            &mut rs.bursts,
            |i| rotor_thr.is_propeller(map[i]),
            &mut rs.intervals,
        );
    }
    let rotor_hists = match (&split, cfg.per_rotor) {
        (Some(sp), true) => {
            cpu::rotor_hist(
                events,
                params,
                &sp.labels,
                sp.centres.len(),
                &mut s.walk,
                &mut s.rotor_hists,
            );
            Some(s.rotor_hists.as_slice())
        }
        _ => None,
    };
    let out = StageOutputs {
        map: Some(&s.map),
        thr,
        window_events: s.map.iter().sum(),
        hist: &s.hist,
        rotor_thr,
        intervals: &rs.intervals,
    };
    finish_job(batch, i, cfg, method, &out, split, rotor_hists)
}

/// Turn one job's stage outputs into its row: the paper's peak pick, the refined fit, and the
/// per-rotor estimates from the rotor split and its histograms (`n_rotors · bins` cells).
pub fn finish_job(
    batch: &JobBatch,
    i: usize,
    cfg: &RpmConfig,
    method: RpmMethod,
    out: &StageOutputs,
    split: Option<rotors::RotorSplit>,
    rotor_hists: Option<&[u32]>,
) -> RpmEstimate {
    let desc = &batch.jobs[i];
    let meta = &batch.meta[i];
    let params = &batch.params;
    let paper = peak::paper_estimate(out.hist, params, meta.blades);
    let mut est = RpmEstimate {
        track_id: meta.track_id,
        k: meta.k,
        time_s: meta.t_k as f64 / 1e6,
        rpm: paper.rpm,
        samples: paper.samples,
        period_us: paper.period_us,
        peak_bin: paper.peak_bin,
        confidence: None,
        threshold: out.thr,
        window_events: out.window_events,
        blades: meta.blades,
        rotors: Vec::new(),
        plot: None,
    };
    if method == RpmMethod::Refined {
        let n_rotors = split.as_ref().map_or(0, |sp| sp.centres.len());
        let labels = split.as_ref().map(|sp| sp.labels.as_slice());
        let r = refined::refined_estimate(
            out.intervals,
            labels,
            n_rotors,
            params,
            &cfg.refined,
            meta.blades,
            paper.samples,
        );
        (est.rpm, est.period_us, est.confidence) = (r.rpm, r.period_us, r.confidence);
    }
    if let (Some(split), Some(hists)) = (&split, rotor_hists) {
        est.rotors =
            rotor_estimates(hists, out.intervals, params, desc, meta.blades, method, split, cfg);
    }
    if cfg.keep_plots {
        est.plot = Some(JobPlot {
            x0: desc.x0,
            y0: desc.y0,
            width: desc.width,
            height: desc.height,
            freq_map: out.map.map(<[u32]>::to_vec).unwrap_or_default(),
            hist: out.hist.to_vec(),
            rotor_labels: split.map(|sp| sp.labels),
        });
    }
    est
}

/// Each rotor's RPM with the job's method: the paper's over the rotor's own histogram, or the
/// refined period of the rotor's burst intervals.
#[allow(clippy::too_many_arguments)] // the job's pieces, each used once
fn rotor_estimates(
    hists: &[u32],
    intervals: &[refined::Interval],
    params: &StageParams,
    desc: &JobDesc,
    blades: u32,
    method: RpmMethod,
    split: &rotors::RotorSplit,
    cfg: &RpmConfig,
) -> Vec<RotorEstimate> {
    let bins = params.bins as usize;
    let labels = &split.labels;
    (0..split.centres.len())
        .map(|r| {
            let hist = &hists[r * bins..(r + 1) * bins];
            let paper = peak::paper_estimate(hist, params, blades);
            let rpm = match method {
                RpmMethod::Paper => paper.rpm,
                RpmMethod::Refined => {
                    let mine: Vec<refined::Interval> = intervals
                        .iter()
                        .copied()
                        .filter(|iv| labels[iv.pixel as usize] as usize == r)
                        .collect();
                    if paper.samples >= params.min_samples.max(1) {
                        refined::period_at_tk(&mine, params, &cfg.refined)
                            .map(|p| peak::rpm_from_period_us(p, blades))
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

/// Where the per-job stages of a batch run: [`CpuStages`] here, `gpu::GpuStages` on a device.
/// Both give identical rows (the GPU kernels are tested bit for bit against [`cpu`]).
pub trait BatchStages: Sync {
    /// Every job of the batch, results in job order.
    fn process(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>>;

    /// The batch size these stages want, `(events, jobs)`, instead of the configuration's
    /// (a GPU sized by its memory); `None` keeps the configuration's.
    fn batch_size(&self) -> Option<(usize, usize)> {
        None
    }

    /// Whether these stages take ranged jobs' events themselves (a device: see
    /// [`jobs::ranges`]); the CPU stages want every job taken by the builder.
    fn job_ranges(&self) -> bool {
        false
    }

    /// Queue a batch's work on a device and return without waiting for it, so that it runs
    /// while the host finishes the batch before; [`BatchStages::finish`] gives its rows.
    /// Stages with nothing to queue (the CPU's) start nothing.
    fn start(
        &self,
        _batch: &JobBatch,
        _cfg: &RpmConfig,
        _method: RpmMethod,
    ) -> Result<Option<StartedBatch>> {
        Ok(None)
    }

    /// The rows of a batch, given what [`BatchStages::start`] queued for it.
    fn finish(
        &self,
        batch: &JobBatch,
        started: Option<StartedBatch>,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        debug_assert!(started.is_none(), "these stages start nothing");
        self.process(batch, cfg, method)
    }
}

/// What [`BatchStages::start`] queued for a batch, owned by the stages that started it (a
/// device's buffers and pending read-back); only those stages' `finish` can use it.
pub struct StartedBatch(pub Box<dyn std::any::Any + Send>);

/// The CPU stages, jobs in parallel on the rayon pool.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuStages;

impl BatchStages for CpuStages {
    fn process(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        Ok(process_batch(batch, cfg, method))
    }
}

/// [`estimate_sequence`] with a progress callback (called after each batch) and the build counters.
pub fn estimate_sequence_with(
    source: &mut dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
    method: RpmMethod,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Vec<RpmEstimate>, BuildStats)> {
    estimate_sequence_on(&CpuStages, source, annotations, cfg, method, progress)
}

/// The configuration batches for `stages` are built with: their batch size where they ask for
/// one ([`BatchStages::batch_size`]), `cfg` otherwise.
pub fn sized_config<'a>(
    stages: &dyn BatchStages,
    cfg: &'a RpmConfig,
) -> std::borrow::Cow<'a, RpmConfig> {
    match stages.batch_size() {
        Some((batch_events, batch_jobs)) => {
            std::borrow::Cow::Owned(RpmConfig { batch_events, batch_jobs, ..cfg.clone() })
        }
        None => std::borrow::Cow::Borrowed(cfg),
    }
}

/// Every job batch of a source, in the order the builder hands them out, all in memory (for
/// benches and tests that time or compare the stages alone).
pub fn job_batches(
    source: &mut dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
) -> Result<Vec<JobBatch>> {
    Ok(job_batches_laid_out(source, annotations, cfg, false)?.0)
}

/// [`job_batches`] at the batch size `stages` want ([`sized_config`]), with ranged jobs when
/// `ranges` is set and the stages take them ([`BatchStages::job_ranges`]), and the build's
/// counters.
pub fn job_batches_for(
    stages: &dyn BatchStages,
    source: &mut dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
    ranges: bool,
) -> Result<(Vec<JobBatch>, BuildStats)> {
    let ranges = ranges && stages.job_ranges();
    job_batches_laid_out(source, annotations, &sized_config(stages, cfg), ranges)
}

fn job_batches_laid_out(
    source: &mut dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
    ranges: bool,
) -> Result<(Vec<JobBatch>, BuildStats)> {
    let mut out = Vec::new();
    let (mut builder, _) = planned_builder(source, annotations, cfg)?;
    builder.set_job_ranges(ranges);
    let stats = stream_batches(builder, source, false, &mut |b| {
        out.push(b);
        None
    })?;
    Ok((out, stats))
}

/// Stream a source through a job builder and hand every batch, in order, to `each`, which
/// may give a batch back for its buffers to be reused. With `overlap` the next events are
/// decoded while the builder takes the current ones and retires the jobs they finish (as in
/// [`estimate_sequence_on`]); without it the two run in turn. Returns the build counters.
pub fn for_each_batch(
    source: &mut dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
    overlap: bool,
    each: &mut dyn FnMut(JobBatch) -> Option<JobBatch>,
) -> Result<BuildStats> {
    let (builder, _) = planned_builder(source, annotations, cfg)?;
    stream_batches(builder, source, overlap, each)
}

/// [`for_each_batch`] with a builder made.
fn stream_batches(
    mut builder: JobBuilder,
    source: &mut dyn EventSource,
    overlap: bool,
    each: &mut dyn FnMut(JobBatch) -> Option<JobBatch>,
) -> Result<BuildStats> {
    let mut cur = EventBatch::with_capacity(DEFAULT_BATCH);
    let mut next = EventBatch::with_capacity(DEFAULT_BATCH);
    let mut more = read_batch(source, &mut cur)?;
    while more {
        more = if overlap {
            push_while_reading(&mut builder, source, &mut cur, &mut next)?
        } else {
            builder.push(&cur);
            let m = read_batch(source, &mut next)?;
            std::mem::swap(&mut cur, &mut next);
            m
        };
        while let Some(b) = builder.take_batch(false) {
            if let Some(used) = each(b) {
                builder.recycle(used);
            }
        }
    }
    builder.finish();
    while let Some(b) = builder.take_batch(true) {
        if let Some(used) = each(b) {
            builder.recycle(used);
        }
    }
    Ok(builder.stats())
}

/// [`estimate_sequence_with`] on the given stages (CPU or GPU).
///
/// Reading and job building of the next events overlap with the previous batch's stages.
pub fn estimate_sequence_on(
    stages: &dyn BatchStages,
    source: &mut dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
    method: RpmMethod,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Vec<RpmEstimate>, BuildStats)> {
    let cfg = &*sized_config(stages, cfg);
    let (mut builder, jobs_total) = planned_builder(source, annotations, cfg)?;
    builder.set_job_ranges(stages.job_ranges());
    let mut feed = BatchFeed::new(builder, source)?;
    let mut out: Vec<RpmEstimate> = Vec::with_capacity(jobs_total as usize);
    // The batch being finished (its rows) while the next is built and, on a device, queued
    // behind it: the device runs batch n + 1 while the host reads back and finishes batch n.
    let mut pending: Option<(JobBatch, Option<StartedBatch>)> = None;
    while !feed.exhausted || pending.is_some() {
        let work = pending.take();
        let (done, next_batch) = rayon::join(
            || work.map(|(b, s)| stages.finish(&b, s, cfg, method).map(|rows| (rows, b))),
            || -> Result<Option<(JobBatch, Option<StartedBatch>)>> {
                let Some(b) = feed.next_batch(source)? else { return Ok(None) };
                let started = stages.start(&b, cfg, method)?;
                Ok(Some((b, started)))
            },
        );
        if let Some(done) = done {
            let (rows, used) = done?;
            feed.builder.recycle(used);
            out.extend(rows);
            progress(Progress {
                events_read: feed.builder.stats().events_seen,
                jobs_done: out.len() as u64,
                jobs_total,
            });
        }
        pending = next_batch?;
    }
    Ok((out, feed.builder.stats()))
}

/// The builder fed from a source, one batch of finished jobs at a time. Double buffer: the
/// source decodes `next` while the builder takes `cur`.
struct BatchFeed {
    builder: JobBuilder,
    cur: EventBatch,
    next: EventBatch,
    have_cur: bool,
    /// The source is read to its end and the builder finished.
    exhausted: bool,
}

impl BatchFeed {
    fn new(builder: JobBuilder, source: &mut dyn EventSource) -> Result<Self> {
        let mut cur = EventBatch::with_capacity(DEFAULT_BATCH);
        let have_cur = read_batch(source, &mut cur)?;
        let next = EventBatch::with_capacity(DEFAULT_BATCH);
        Ok(BatchFeed { builder, cur, next, have_cur, exhausted: false })
    }

    /// The next batch of finished jobs, reading as much as it takes; `None` at the end.
    fn next_batch(&mut self, source: &mut dyn EventSource) -> Result<Option<JobBatch>> {
        while !self.exhausted {
            // Finished jobs beyond one batch go out before more is read.
            if let Some(b) = self.builder.take_batch(false) {
                return Ok(Some(b));
            }
            if self.have_cur {
                self.have_cur =
                    push_while_reading(&mut self.builder, source, &mut self.cur, &mut self.next)?;
            } else {
                self.builder.finish();
                self.exhausted = true;
            }
            if let Some(b) = self.builder.take_batch(self.exhausted) {
                return Ok(Some(b));
            }
        }
        Ok(self.builder.take_batch(true))
    }
}

/// A builder for the jobs planned from `annotations` on the source's sensor (configuration and
/// plan checked), and how many jobs that plan has.
fn planned_builder(
    source: &dyn EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
) -> Result<(JobBuilder, u64)> {
    cfg.validate()?;
    let plan = jobs::plan_jobs(annotations, source.geometry(), cfg);
    jobs::check_plan(&plan)?;
    let total = plan.len() as u64;
    Ok((JobBuilder::new(plan, cfg), total))
}

/// Take `cur` into the builder and retire the jobs it finishes while the source decodes its
/// next events into `next`; then `next` becomes `cur`. Returns whether the source had more.
fn push_while_reading(
    builder: &mut JobBuilder,
    source: &mut dyn EventSource,
    cur: &mut EventBatch,
    next: &mut EventBatch,
) -> Result<bool> {
    let (more, _) = rayon::join(
        || read_batch(source, next),
        || {
            builder.push(cur);
            builder.fill_batch()
        },
    );
    std::mem::swap(cur, next);
    more
}

/// The source's next batch; triggers are drained and dropped (RPM does not use them), so a
/// file of triggers holds one batch's worth, not all of them.
fn read_batch(source: &mut dyn EventSource, batch: &mut EventBatch) -> Result<bool> {
    crate::cancel::check()?;
    let more = source.next_batch(batch, DEFAULT_BATCH)?;
    drop(source.take_triggers());
    Ok(more)
}
