//! GPU == CPU, bit for bit, stage by stage: frequency maps, the cell sort, τ / |A| / |P|,
//! histograms, refined burst intervals and per-rotor histograms, on hand-built jobs and on
//! random batches (proptest). Runs on whatever adapter wgpu finds (lavapipe on CI).

use crate::gpu_common;

use gpu_common::{assert_stages_equal, batch, gpu, own_gpu, with_gaps};
use proptest::prelude::*;
use rotorcast::rpm::{JobEvent, RpmConfig, StageParams};

const ON: u32 = 1;
const OFF: u32 = 0;

fn params() -> StageParams {
    StageParams::new(&RpmConfig::default())
}

fn ev(t: u32, cell: u32, p: u32) -> JobEvent {
    JobEvent { t, pixel: (cell << 1) | p }
}

/// OFF/ON square wave at one cell: `n` periods of `period` µs from `t0`.
fn wave(cell: u32, t0: u32, period: u32, n: u32) -> Vec<JobEvent> {
    (0..n)
        .flat_map(|j| [ev(t0 + j * period, cell, OFF), ev(t0 + j * period + period / 2, cell, ON)])
        .collect()
}

fn merged(mut parts: Vec<Vec<JobEvent>>) -> Vec<JobEvent> {
    let mut all: Vec<JobEvent> = parts.drain(..).flatten().collect();
    all.sort_by_key(|e| e.t); // stable: equal times keep their order
    all
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn hand_built_jobs_match_the_cpu() {
    let g = gpu();
    let p = params();
    let span = p.span;
    let jobs = vec![
        // An empty box and a box without events.
        (5, 5, 0, 0, vec![]),
        (0, 0, 4, 4, vec![]),
        // One event.
        (3, 3, 2, 2, vec![ev(span, 3, ON)]),
        // A box on the sensor's corner and edges, with two rotors' square waves.
        (
            0,
            0,
            12,
            12,
            merged(vec![wave(0, 1, 1000, 120), wave(143, 7, 700, 170), wave(13, 30_000, 1300, 60)]),
        ),
        (1268, 708, 12, 12, merged(vec![wave(11, 3, 900, 130), wave(132, 5, 900, 130)])),
        // Equal timestamps across cells and within a cell.
        (40, 40, 3, 3, (0..600).map(|j| ev(1 + (j / 6) * 250, j % 9, j % 2)).collect()),
        // Times at both ends of the job's span, and the window start itself.
        (
            7,
            9,
            2,
            1,
            vec![
                ev(1, 0, OFF),
                ev(p.window_start, 0, ON),
                ev(p.window_start + 1, 0, OFF),
                ev(span, 0, ON),
            ],
        ),
    ];
    assert_stages_equal(g, &batch(p, jobs), 20, 4);
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn a_job_over_the_whole_sensor_matches_the_cpu() {
    let g = gpu();
    let p = params();
    // 1280 × 720 cells (larger than any workgroup memory), events spread over the sensor.
    let cells = 1280 * 720;
    let mut parts: Vec<Vec<JobEvent>> =
        (0..40u32).map(|k| wave(k * 23_017 % cells, 1 + k * 37, 800 + 10 * k, 120)).collect();
    parts.push((0..5000u32).map(|j| ev(1 + j * 25, (j * 7919) % cells, j % 2)).collect());
    let jobs = vec![(0, 0, 1280, 720, merged(parts)), (100, 100, 6, 6, wave(7, 11, 1000, 100))];
    assert_stages_equal(g, &batch(p, jobs), 20, 4);
}

/// Random jobs: box sizes, event counts (zero included), times with repeats, polarities.
fn random_job(p: StageParams) -> impl Strategy<Value = (u32, u32, u32, u32, Vec<JobEvent>)> {
    (0u32..1270, 0u32..710, 0u32..14, 0u32..14).prop_flat_map(move |(x0, y0, w, h)| {
        let cells = w * h;
        let events = if cells == 0 {
            Just(vec![]).boxed()
        } else {
            // Few distinct times so that equal timestamps are common; some cells crowded.
            prop::collection::vec((0u32..400, 0..cells, 0u32..2, any::<bool>()), 0..500)
                .prop_map(move |raw| {
                    let mut v: Vec<JobEvent> = raw
                        .into_iter()
                        .map(|(slot, c, pol, hot)| {
                            let t = 1 + slot * (p.span / 400);
                            ev(t.min(p.span), if hot { c % 3.min(cells) } else { c }, pol)
                        })
                        .collect();
                    v.sort_by_key(|e| e.t);
                    v
                })
                .boxed()
        };
        events.prop_map(move |e| (x0, y0, w, h, e))
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    #[cfg_attr(not(gpu_adapter), ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)")]
    fn random_batches_match_the_cpu(
        jobs in prop::collection::vec(random_job(params()), 1..24),
        percentile in 1u32..=100,
        refined in 1u32..=100,
        rotors in 1u32..6,
        gaps in prop::collection::vec(prop_oneof![Just(0usize), 1usize..40], 24),
    ) {
        let g = gpu();
        let p = StageParams { percentile, ..params() };
        // Gaps between jobs' events, as the builder leaves them, must not be read.
        assert_stages_equal(g, &with_gaps(batch(p, jobs), &gaps), refined, rotors);
    }
}

/// A batch split into many groups by a small binding limit and a job too large for any group
/// (run by the CPU stages), and a cell longer than the old one-invocation walk limit (walked
/// in pieces on the GPU): the rows equal the CPU's and only the too-large job falls back.
#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn split_batches_and_cpu_fallbacks_give_the_cpu_rows() {
    gpu();
    use rotorcast::gpu::{GpuStages, Need};
    use rotorcast::rpm::{BatchStages, CpuStages, RpmMethod};
    // 4 KiB bindings: at most 512 events (8 bytes each, 256 with the refined method's
    // 16-byte intervals) per group.
    let g = GpuStages::open(Need::Any).unwrap().unwrap().with_binding_limit(4096);
    let p = params();
    let mut jobs: Vec<_> = (0..12u32)
        .map(|k| {
            (
                10 * k,
                20,
                6,
                5,
                merged(vec![wave(k % 30, 1 + k, 900 + 50 * k, 60), wave(29 - k % 30, 3, 1100, 50)]),
            )
        })
        .collect();
    // 1200 events: more than one binding holds.
    jobs.insert(
        5,
        (300, 300, 10, 10, merged((0..6).map(|c| wave(c * 13, 1 + c, 1000, 100)).collect())),
    );
    // One cell with 40 000 events, past the 32 768 one invocation could walk: walked in
    // pieces of WALK_SEGMENT events (only fits one group with a large binding).
    let long = (0..40_000u32).map(|j| ev(1 + j * 3, 0, j % 2)).collect::<Vec<_>>();
    for method in [RpmMethod::Paper, RpmMethod::Refined] {
        for per_rotor in [false, true] {
            let cfg = RpmConfig { per_rotor, ..RpmConfig::default() };
            // With gaps between the jobs' events: groups are sized by the slots they upload.
            let b = with_gaps(batch(p, jobs.clone()), &[40; 13]);
            g.reset_timings();
            let (cpu, rows) = (
                CpuStages.process(&b, &cfg, method).unwrap(),
                g.process(&b, &cfg, method).unwrap(),
            );
            assert_eq!(cpu, rows, "{method:?}, per_rotor {per_rotor}");
            let t = g.timings();
            assert!(t.groups >= 3, "{method:?}: {} groups", t.groups);
            assert_eq!(t.cpu_fallback_jobs, 1, "{method:?}: the 1200-event job runs on the CPU");
        }
        let whole = own_gpu();
        let b = batch(p, vec![(0, 0, 2, 2, long.clone()), (5, 5, 3, 3, wave(4, 1, 1000, 100))]);
        let cfg = RpmConfig::default();
        whole.reset_timings();
        assert_eq!(
            CpuStages.process(&b, &cfg, method).unwrap(),
            whole.process(&b, &cfg, method).unwrap(),
            "{method:?}: long cell"
        );
        assert_eq!(
            whole.timings().cpu_fallback_jobs,
            0,
            "{method:?}: the long cell stays on the GPU"
        );
    }
}

/// Counts far above 255 so that every byte of `threshold.wgsl`'s radix select matters (cells
/// of 300, 1 000, 5 000 and 30 000 window events among small ones, blocks of equal counts), at
/// percentiles whose rank falls inside those blocks; and a job of 70 000 events, which
/// `pixel_scatter` places in three dispatch windows, beside small jobs.
#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn large_counts_and_multi_window_scatter_match_the_cpu() {
    let g = gpu();
    let p = params();
    // `n` events alternating OFF/ON at one cell, spread over the window (times ≥ window start).
    let burst = |cell: u32, n: u32, step: u32| -> Vec<JobEvent> {
        (0..n).map(|j| ev(p.window_start + 1 + j * step, cell, j % 2)).collect()
    };
    let mut parts: Vec<Vec<JobEvent>> = vec![
        burst(0, 300, 300),
        burst(1, 300, 301),
        burst(2, 1000, 99),
        burst(3, 5000, 19),
        burst(4, 30_000, 3),
    ];
    parts.extend((5..40).map(|c| burst(c, 2 + c % 7, 2000)));
    let counts = merged(parts);
    // 70 000 events over 10 cells (7 000 each): three scatter windows of 32 768.
    let big = merged(
        (0..10)
            .map(|c| (0..7000u32).map(|j| ev(1 + j * 17 + c, 20 + c, (j + c) % 2)).collect())
            .collect(),
    );
    for percentile in [1, 50, 80, 88, 95, 100] {
        let p = StageParams { percentile, ..params() };
        let jobs = vec![
            (0, 0, 0, 0, vec![]),
            (10, 10, 7, 6, counts.clone()),
            (50, 50, 6, 6, big.clone()),
            (90, 90, 3, 3, wave(4, 1, 1000, 50)),
        ];
        assert_stages_equal(g, &batch(p, jobs), percentile.min(60), 4);
    }
}

/// Cells far longer than one walk piece (WALK_SEGMENT events), with states that cross the cuts
/// of `sorted`: alternating ON/OFF, bursts of thousands of ONs, OFF runs of thousands, equal
/// times at a cut; every stage (the refined intervals and the rotor histograms included)
/// equals the CPU's, with no job flagged. A cell whose walk back to a piece's start passes
/// WALK_LIMIT (an OFF run of 40 000 events between ONs) is flagged, and its job's row still
/// equals the CPU's; without the limit (as on a hardware adapter) it stays on the GPU.
#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn long_cells_are_walked_in_pieces_and_match_the_cpu() {
    use rotorcast::gpu::interface::{WALK_LIMIT, WALK_SEGMENT};
    use rotorcast::rpm::{BatchStages, CpuStages, RpmMethod};
    let g = gpu();
    let p = params();
    let seg = WALK_SEGMENT;
    // Inside the window, so that every cell is a propeller cell at a low percentile.
    let t0 = p.window_start + 1;
    // Bursts of `on` ONs closed by `off` OFFs, `step` µs apart.
    let bursts = |cell: u32, on: u32, off: u32, n: u32, step: u32| -> Vec<JobEvent> {
        (0..n).map(|j| ev(t0 + j * step, cell, ((j % (on + off)) < on) as u32)).collect()
    };
    let alternating: Vec<JobEvent> = (0..3 * seg + 17).map(|j| ev(t0 + j * 3, 1, j % 2)).collect();
    let long_bursts = bursts(2, 5000, 3, 3 * seg, 1);
    let long_offs = bursts(3, 7, 6000, 4 * seg, 2);
    // Equal times in pairs, so a cut falls between two events of one time.
    let equal_times: Vec<JobEvent> =
        (0..2 * seg + 9).map(|j| ev(t0 + (j / 2) * 5, 4, (j / 3) % 2)).collect();
    let cells =
        merged(vec![alternating, long_bursts, long_offs, equal_times, wave(5, 1, 900, 200)]);
    for percentile in [1, 50, 90] {
        let p = StageParams { percentile, ..p };
        let b = batch(p, vec![(0, 0, 3, 2, cells.clone()), (40, 40, 4, 4, wave(6, 3, 1100, 300))]);
        assert_stages_equal(g, &b, percentile.min(60), 2);
        let out = g.debug_outputs(&b, Some(50), None).expect("gpu stages");
        assert_eq!(
            out.too_long,
            vec![0, 0],
            "percentile {percentile}: no walk back passes WALK_LIMIT"
        );
    }
    // An OFF run longer than WALK_LIMIT between two ONs, crossing cuts.
    let run = WALK_LIMIT + 8000;
    let mut flagged: Vec<JobEvent> = vec![ev(t0, 0, 1)];
    flagged.extend((0..run).map(|j| ev(t0 + 1 + j, 0, 0)));
    flagged.extend((0..100).map(|j| ev(t0 + run + 10 + 7 * j, 0, (j + 1) % 2)));
    let b = batch(p, vec![(0, 0, 1, 1, flagged), (5, 5, 3, 3, wave(4, 1, 1000, 100))]);
    let out = g.debug_outputs(&b, Some(50), None).expect("gpu stages");
    assert_eq!(out.too_long, vec![1, 0], "the 40 000-OFF run is flagged");
    let g = own_gpu();
    for method in [RpmMethod::Paper, RpmMethod::Refined] {
        let cfg = RpmConfig::default();
        g.reset_timings();
        assert_eq!(
            CpuStages.process(&b, &cfg, method).unwrap(),
            g.process(&b, &cfg, method).unwrap(),
            "{method:?}: flagged job"
        );
        assert_eq!(
            g.timings().cpu_fallback_jobs,
            1,
            "{method:?}: the flagged job is rerun on the CPU"
        );
    }
    // A hardware adapter walks back without a limit: the same job stays on the GPU.
    let unlimited = own_gpu().with_walk_limit(u32::MAX);
    assert_stages_equal(&unlimited, &b, 50, 2);
    for method in [RpmMethod::Paper, RpmMethod::Refined] {
        let cfg = RpmConfig::default();
        assert_eq!(
            CpuStages.process(&b, &cfg, method).unwrap(),
            unlimited.process(&b, &cfg, method).unwrap(),
            "{method:?}: unlimited walk back"
        );
        assert_eq!(
            unlimited.timings().cpu_fallback_jobs,
            0,
            "{method:?}: no fallback without the limit"
        );
    }
}

/// A batch of 2 100 jobs in one group (boxes from 1×1 to 40×30, empty jobs and empty boxes
/// among them, gaps between their events): every stage of every job equals the CPU's, and so
/// do the rows of both methods, with and without rotors.
#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn a_batch_of_more_than_2000_jobs_matches_the_cpu() {
    use rotorcast::rpm::{BatchStages, CpuStages, RpmMethod};
    let g = gpu();
    let p = params();
    let jobs: Vec<_> = (0..2100u32)
        .map(|k| {
            let (w, h) = (1 + k % 40, 1 + (k / 7) % 30);
            let cells = w * h;
            let events = match k % 11 {
                0 => vec![],
                _ => merged(
                    (0..1 + k % 5)
                        .map(|r| {
                            wave(
                                (k * 13 + r * 7) % cells,
                                1 + k % 97 + r,
                                700 + 37 * ((k + r) % 20),
                                40 + k % 60,
                            )
                        })
                        .collect(),
                ),
            };
            let (w, h) = if k % 29 == 0 { (0, 0) } else { (w, h) };
            let events = if w == 0 { vec![] } else { events };
            (k % 1200, (k * 3) % 700, w, h, events)
        })
        .collect();
    let gaps: Vec<usize> = (0..jobs.len()).map(|k| k % 3).collect();
    let b = with_gaps(batch(p, jobs), &gaps);
    assert!(b.len() > 2000);
    assert_stages_equal(g, &b, 60, 3);
    let g = own_gpu();
    for method in [RpmMethod::Paper, RpmMethod::Refined] {
        for per_rotor in [false, true] {
            let cfg = RpmConfig { per_rotor, ..RpmConfig::default() };
            g.reset_timings();
            assert_eq!(
                CpuStages.process(&b, &cfg, method).unwrap(),
                g.process(&b, &cfg, method).unwrap(),
                "{method:?}, per_rotor {per_rotor}"
            );
            let t = g.timings();
            assert_eq!(
                (t.groups, t.cpu_fallback_jobs),
                (1, 0),
                "{method:?}: one group, all on the GPU"
            );
        }
    }
}
