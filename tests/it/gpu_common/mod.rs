//! The GPU the GPU tests run on, and the CPU oracle they compare it with.
//!
//! Every test that needs an adapter carries
//! `#[cfg_attr(not(gpu_adapter), ignore = "no GPU adapter on this machine …")]`: `build.rs`
//! sets `gpu_adapter` where wgpu should find one (`CI` set, a Vulkan driver manifest, macOS,
//! Windows), so elsewhere those tests show as *ignored* instead of passing without checking
//! anything, and where one should be, a missing adapter fails them ([`gpu`] panics). The
//! adapter used is printed once per test run.

use rotorcast::fred::annotations::BBox;
use rotorcast::gpu::{GpuStages, Need};
use rotorcast::rpm::cpu::{self, Threshold, WalkState};
use rotorcast::rpm::jobs::ranges::{job_take, GAP_PIXEL};
use rotorcast::rpm::refined::{self, BurstState, Interval};
use rotorcast::rpm::rotors::{split_rotors, RotorSplit};
use rotorcast::rpm::{
    BatchStages, JobBatch, JobDesc, JobEvent, JobMeta, RpmConfig, RpmEstimate, RpmMethod,
    StageParams, StartedBatch,
};
use std::sync::OnceLock;

/// The shared stages on the adapter wgpu finds, if any (opened once per test run).
pub fn found() -> Option<&'static GpuStages> {
    static GPU: OnceLock<Option<GpuStages>> = OnceLock::new();
    GPU.get_or_init(|| {
        let g = GpuStages::open(Need::Any).expect("an adapter was found but failed to open");
        match &g {
            Some(s) => eprintln!("gpu tests: adapter: {}", s.adapter()),
            None => eprintln!(
                "gpu tests: no adapter (available: {:?})",
                rotorcast::gpu::device::list_adapters()
            ),
        }
        g
    })
    .as_ref()
}

/// What a GPU test says when it runs without an adapter.
pub const NO_ADAPTER: &str =
    "no GPU adapter found, yet this GPU test runs: build.rs set cfg(gpu_adapter) \
     (CI is set, a Vulkan driver manifest was found, or the platform has Metal or DX12) or the \
     test was run with --ignored. .ci/run installs lavapipe (mesa-vulkan-drivers); `touch \
     build.rs` after removing a driver";

/// The shared stages; panics without an adapter (a GPU test only runs where one should be).
pub fn gpu() -> &'static GpuStages {
    found().unwrap_or_else(|| panic!("{NO_ADAPTER}"))
}

/// Stages of this test's own (on the adapter [`gpu`] found), for tests that read the timings
/// and counters, which the shared instance sums over every test running at once.
pub fn own_gpu() -> GpuStages {
    gpu();
    GpuStages::open(Need::Any)
        .expect("the adapter opened before")
        .expect("the adapter is still there")
}

/// A batch from hand-made jobs: `(x0, y0, width, height, events in time order)`.
pub fn batch(params: StageParams, jobs: Vec<(u32, u32, u32, u32, Vec<JobEvent>)>) -> JobBatch {
    let mut b = JobBatch { params, ..JobBatch::default() };
    for (n, (x0, y0, width, height, events)) in jobs.into_iter().enumerate() {
        b.jobs.push(JobDesc {
            x0,
            y0,
            width,
            height,
            event_offset: b.events.len() as u32,
            event_count: events.len() as u32,
            map_offset: b.map_len as u32,
            _pad: 0,
        });
        b.map_len += (width * height) as usize;
        b.events.extend(events);
        b.meta.push(JobMeta {
            track_id: n as u32,
            k: n as i64,
            t_k: 33_333 * n as i64,
            blades: 2,
            bbox: BBox {
                x1: x0 as f64,
                y1: y0 as f64,
                x2: (x0 + width) as f64,
                y2: (y0 + height) as f64,
            },
        });
    }
    b
}

/// The same batch with `gaps[i]` slots after job `i`'s events, as the job builder leaves for a
/// job's rejected candidates. The slots hold events at cell 0 inside the window, so a stage
/// that read past a job's slice would count them.
pub fn with_gaps(b: JobBatch, gaps: &[usize]) -> JobBatch {
    let junk = JobEvent { t: b.params.span, pixel: 1 };
    let mut out = JobBatch { jobs: Vec::new(), events: Vec::new(), ..b.clone() };
    for (i, d) in b.jobs.iter().enumerate() {
        out.jobs.push(JobDesc { event_offset: out.events.len() as u32, ..*d });
        out.events.extend_from_slice(&b.job_events(i));
        out.events.extend(std::iter::repeat_n(junk, gaps.get(i).copied().unwrap_or(0)));
    }
    out
}

/// Each event's slot in job `i` of `b`: its index, or for a ranged job the index of the
/// candidate it came from (the slots between hold gaps).
pub fn event_slots(b: &JobBatch, i: usize) -> Vec<u32> {
    let d = &b.jobs[i];
    match b.ranges.get(i).filter(|r| !r.is_host()) {
        None => (0..d.event_count).collect(),
        Some(r) => {
            let kept = &b.streams[r.stream as usize];
            let candidates = &kept[r.first as usize..(r.first + d.event_count) as usize];
            (0..d.event_count)
                .filter(|&k| {
                    let e = job_take(d, r.time_offset, b.params.span, candidates[k as usize]);
                    e.pixel != GAP_PIXEL
                })
                .collect()
        }
    }
}

/// Stages that take ranged jobs' events on the device whatever the adapter: the shared
/// stages' batches built as ranges.
pub struct Ranged<'a>(pub &'a GpuStages);

impl BatchStages for Ranged<'_> {
    fn process(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> rotorcast::Result<Vec<RpmEstimate>> {
        self.0.process(batch, cfg, method)
    }
    fn batch_size(&self) -> Option<(usize, usize)> {
        self.0.batch_size()
    }
    fn job_ranges(&self) -> bool {
        true
    }
    fn start(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> rotorcast::Result<Option<StartedBatch>> {
        self.0.start(batch, cfg, method)
    }
    fn finish(
        &self,
        batch: &JobBatch,
        started: Option<StartedBatch>,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> rotorcast::Result<Vec<RpmEstimate>> {
        self.0.finish(batch, started, cfg, method)
    }
}

/// Every stage of one job on the CPU, in the GPU's output layout.
pub struct CpuJob {
    pub map: Vec<u32>,
    pub thr: [u32; 4],
    pub hist: Vec<u32>,
    pub start: Vec<u32>,
    pub end: Vec<u32>,
    pub sorted: Vec<[u32; 2]>,
    pub thr_refined: [u32; 4],
    pub intervals: Vec<Interval>,
    pub split: RotorSplit,
    pub rotor_hist: Vec<u32>,
}

fn quad(t: Threshold, sum: u32) -> [u32; 4] {
    [t.active, t.tau, t.propeller, sum]
}

pub fn cpu_job(b: &JobBatch, i: usize, refined_percentile: u32, rotors: u32) -> CpuJob {
    let d = &b.jobs[i];
    let p = &b.params;
    let ev = b.job_events(i);
    let pixels = d.pixels();
    let mut map = vec![0; pixels];
    let ev = &ev[..];
    cpu::freq_map(ev, p, &mut map);
    let sum = map.iter().sum();
    let mut scratch = Vec::new();
    let thr = cpu::threshold(&map, p.percentile, &mut scratch);
    let mut walk = WalkState::default();
    let mut hist = vec![0; p.bins as usize];
    cpu::period_hist(ev, p, &map, &thr, &mut walk, &mut hist);
    let (mut start, mut end, mut sorted) = (Vec::new(), Vec::new(), Vec::new());
    cpu::pixel_sort(ev, pixels, &mut start, &mut end, &mut sorted);
    let thr_r = cpu::threshold(&map, refined_percentile, &mut scratch);
    let mut intervals = Vec::new();
    refined::burst_intervals(
        ev,
        p,
        pixels,
        &mut BurstState::default(),
        |c| thr_r.is_propeller(map[c]),
        &mut intervals,
    );
    let split = split_rotors(&map, d.width, rotors, |f| thr.is_propeller(f));
    let mut rotor_hist = Vec::new();
    cpu::rotor_hist(ev, p, &split.labels, split.centres.len(), &mut walk, &mut rotor_hist);
    CpuJob {
        map,
        thr: quad(thr, sum),
        hist,
        start,
        end,
        sorted,
        thr_refined: quad(thr_r, sum),
        intervals,
        split,
        rotor_hist,
    }
}

/// Run every stage of `b` on the GPU and on the CPU and assert each output equal, per job.
pub fn assert_stages_equal(gpu: &GpuStages, b: &JobBatch, refined_percentile: u32, rotors: u32) {
    let cpu: Vec<CpuJob> =
        (0..b.len()).map(|i| cpu_job(b, i, refined_percentile, rotors)).collect();
    let splits: Vec<RotorSplit> = cpu.iter().map(|c| c.split.clone()).collect();
    let g = gpu.debug_outputs(b, Some(refined_percentile), Some(&splits)).expect("gpu stages");
    let (map, offsets, sorted) =
        (g.map.as_ref().unwrap(), g.offsets.as_ref().unwrap(), g.sorted.as_ref().unwrap());
    let bins = b.params.bins as usize;
    let mut rotor_at = 0;
    for (i, c) in cpu.iter().enumerate() {
        let d = &b.jobs[i];
        let cells = d.map_offset as usize..d.map_offset as usize + d.pixels();
        let evs = d.event_offset as usize..d.event_offset as usize + c.sorted.len();
        let what = format!("job {i} ({}x{} box, {} events)", d.width, d.height, c.sorted.len());
        assert_eq!(&map[cells.clone()], &c.map[..], "freq_map, {what}");
        assert_eq!(&offsets[cells.clone()], &c.start[..], "pixel_sort starts, {what}");
        let ends: Vec<u32> = cells.clone().map(|k| offsets[b.map_len + k]).collect();
        if let Some(k) = (0..ends.len()).find(|&k| ends[k] != c.end[k]) {
            panic!(
                "pixel_sort ends, {what}: first difference at cell {k}: gpu {} cpu {} (start {})",
                ends[k], c.end[k], c.start[k]
            );
        }
        // `sorted` carries each event's slot in its job: for a ranged job, its candidate's.
        let slots = event_slots(b, i);
        let want: Vec<[u32; 2]> =
            c.sorted.iter().map(|&[t, w]| [t, slots[(w >> 1) as usize] << 1 | (w & 1)]).collect();
        assert_eq!(&sorted[evs], &want[..], "pixel_sort order, {what}");
        assert_eq!(g.thr[i], c.thr, "threshold [|A|, τ, |P|, ΣF], {what}");
        assert_eq!(&g.hist[i * bins..(i + 1) * bins], &c.hist[..], "period_hist, {what}");
        assert_eq!(g.thr_refined.as_ref().unwrap()[i], c.thr_refined, "refined threshold, {what}");
        assert_eq!(g.intervals.as_ref().unwrap()[i], c.intervals, "burst_intervals, {what}");
        let n = c.split.centres.len() * bins;
        assert_eq!(
            &g.rotor_hist.as_ref().unwrap()[rotor_at..rotor_at + n],
            &c.rotor_hist[..],
            "rotor_hist, {what}"
        );
        rotor_at += n;
        let longest = (0..d.pixels()).map(|k| c.end[k] - c.start[k]).max().unwrap_or(0);
        assert!(
            g.too_long[i] == 0 || longest > rotorcast::gpu::interface::WALK_LIMIT,
            "spurious too-long flag, {what} (longest cell {longest} events)"
        );
    }
}
