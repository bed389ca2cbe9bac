//! The detector's frequency map on the GPU (`shaders/detect_freq_map.wgsl`, behind the RPM
//! path's cell sort) == `detect::freq_map::FrequencyMap`, bit for bit: every cell's walk
//! state, every window slot and every tile flag, and the periods recorded, after hand-made
//! events covering each case of the per-event contract, random events over several frames
//! (proptest), and a synthetic scene with one drone. Runs on whatever adapter wgpu finds
//! (lavapipe on CI; with `CI` set a missing adapter fails).

use crate::gpu_common;

use gpu_common::gpu;
use proptest::prelude::*;
use rotorcast::detect::freq_map::{FrequencyMap, HAVE_ON, OFF_SINCE};
use rotorcast::detect::{frame_of, DetectConfig};
use rotorcast::events::{EventBatch, Geometry};
use rotorcast::fred::annotations::FRAME_PERIOD_US;
use rotorcast::gpu::{GpuFrequencyMap, GpuStages};

/// The CPU map and its GPU mirror, fed the same calls.
struct Pair<'g> {
    cpu: FrequencyMap,
    gpu: GpuFrequencyMap<'g>,
}

impl<'g> Pair<'g> {
    fn new(g: &'g GpuStages, geometry: Geometry, cfg: &DetectConfig) -> Self {
        Pair {
            cpu: FrequencyMap::new(geometry, cfg),
            gpu: GpuFrequencyMap::new(g, geometry, cfg).expect("gpu map"),
        }
    }

    fn accumulate(&mut self, t: &[i64], x: &[u16], y: &[u16], p: &[u8]) {
        self.cpu.accumulate(t, x, y, p);
        self.gpu.accumulate(t, x, y, p).expect("gpu accumulate");
    }

    fn advance(&mut self) {
        self.cpu.advance();
        self.gpu.advance();
    }

    /// Every array equal; `what` names the point of the run.
    fn assert_equal(&self, what: &str) {
        let g = self.gpu.read().expect("gpu read-back");
        let c = &self.cpu;
        assert_eq!(g.current_slot, c.current_slot(), "{what}: current slot");
        if let Some(i) = (0..c.states().len()).find(|&i| g.states[i] != c.states()[i]) {
            panic!("{what}: state of cell {i}: gpu {:?} cpu {:?}", g.states[i], c.states()[i]);
        }
        if let Some(i) = (0..c.slots().len()).find(|&i| g.slots[i] != c.slots()[i]) {
            panic!("{what}: slot cell {i}: gpu {:?} cpu {:?}", g.slots[i], c.slots()[i]);
        }
        assert_eq!(g.states.len(), c.states().len(), "{what}: cells");
        assert_eq!(g.slots.len(), c.slots().len(), "{what}: slot cells");
        let flags: Vec<u32> = c.tile_flags().iter().map(|&f| f as u32).collect();
        assert_eq!(g.tile_flags, flags, "{what}: tile flags");
        assert_eq!(g.periods_recorded, c.periods_recorded, "{what}: periods recorded");
    }

    /// Feed a batch as the detector does: split at frame times, `advance` at each.
    fn push(&mut self, b: &EventBatch, k: &mut Option<i64>) {
        let n = b.len();
        if n == 0 {
            return;
        }
        let mut kk = *k.get_or_insert_with(|| frame_of(b.t[0]));
        let mut i = 0;
        while i < n {
            let t_k = kk * FRAME_PERIOD_US;
            let j = i + b.t[i..].iter().position(|&t| t > t_k).unwrap_or(n - i);
            self.accumulate(&b.t[i..j], &b.x[i..j], &b.y[i..j], &b.p[i..j]);
            if j == n {
                break;
            }
            self.advance();
            kk += 1;
            i = j;
        }
        *k = Some(kk);
    }
}

/// Columns of `(t, x, y, p)` events.
fn columns(ev: &[(i64, u16, u16, u8)]) -> (Vec<i64>, Vec<u16>, Vec<u16>, Vec<u8>) {
    (
        ev.iter().map(|e| e.0).collect(),
        ev.iter().map(|e| e.1).collect(),
        ev.iter().map(|e| e.2).collect(),
        ev.iter().map(|e| e.3).collect(),
    )
}

/// A pixel `(x, y)` and its events `(t, on)`.
type PixelEvents = ((u16, u16), Vec<(i64, bool)>);

/// Per pixel a sequence of `(t, on)`; interleaved over pixels by position (so every pixel's
/// events are scattered through the batch), each pixel keeping its own order.
fn interleave(pixels: &[PixelEvents]) -> Vec<(i64, u16, u16, u8)> {
    let longest = pixels.iter().map(|p| p.1.len()).max().unwrap_or(0);
    let mut out = Vec::new();
    for k in 0..longest {
        for ((x, y), evs) in pixels {
            if let Some(&(t, on)) = evs.get(k) {
                out.push((t, *x, *y, on as u8));
            }
        }
    }
    out
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn every_case_of_the_per_event_contract_matches_the_cpu() {
    let g = gpu();
    let cfg = DetectConfig::default();
    // 40 × 20 at 8 px tiles: 960 cells, so the cell sort takes two 8-bit passes.
    let geometry = Geometry { width: 40, height: 20 };
    let mut m = Pair::new(g, geometry, &cfg);
    let p = *m.cpu.params();
    let (lo, hi) = (p.min_period as i64, p.max_period as i64);
    let on = |t: i64| (t, true);
    let off = |t: i64| (t, false);
    let pixels = vec![
        // Burst continuation (ON, ON, ON), OFF since, then periods 2000, 2000 (steady), and an
        // ON burst without an OFF between (never counts).
        (
            (0, 0),
            vec![
                on(1000),
                on(1030),
                on(1060),
                off(2000),
                off(2010),
                on(3000),
                on(3050),
                off(4000),
                on(5000),
                on(5200),
            ],
        ),
        // OFF before any ON does nothing; then the band's edges exactly: min_period, max_period.
        (
            (39, 19),
            vec![
                off(10),
                off(20),
                on(100),
                off(200),
                on(100 + lo),
                off(200 + lo),
                on(100 + lo + hi),
            ],
        ),
        // Just outside the band at both ends: min_period − 1, max_period + 1.
        ((8, 8), vec![on(0), off(10), on(lo - 1), off(lo + 5), on(lo + hi)]),
        // The steady tolerance's edge: 2000 then 2300 (exactly 15 %: steady), then 2645
        // (2300 · 1.15 = 2645: steady), then 2000 → 2301 after a reset-free run (not steady).
        (
            (17, 3),
            vec![
                on(0),
                off(1),
                on(2000),
                off(2001),
                on(4300),
                off(4301),
                on(6945),
                off(6946),
                on(8945),
                off(8946),
                on(11246),
            ],
        ),
        // Times stepping back: a burst start before `on` gives a wrapped d, out of band.
        ((31, 12), vec![on(5000), off(5100), on(4990), off(5000), on(6990), off(7000), on(8990)]),
        // An out-of-band gap resets the steady reference.
        ((5, 15), vec![on(0), off(500), on(2000), off(2500), on(22000), off(22500), on(24000)]),
    ];
    let ev = interleave(&pixels);
    let (t, x, y, pp) = columns(&ev);
    m.accumulate(&t, &x, &y, &pp);
    m.assert_equal("one block of hand-made events");
    // The cases did what they are named for (on the CPU, which the GPU equals).
    fn st(m: &FrequencyMap, x: u32, y: u32) -> rotorcast::detect::freq_map::PixelState {
        *m.pixel(m.index(x, y))
    }
    fn stats(m: &FrequencyMap, x: u32, y: u32) -> rotorcast::detect::freq_map::WindowStats {
        m.window_stats(m.index(x, y))
    }
    let ws = |x: u32, y: u32| stats(&m.cpu, x, y);
    assert_eq!((ws(0, 0).periods, ws(0, 0).steady, ws(0, 0).sum), (2, 1, 4000));
    assert_eq!((ws(39, 19).periods, ws(39, 19).sum), (2, (lo + hi) as u32));
    assert_eq!(ws(8, 8).periods, 0);
    assert_eq!((ws(17, 3).periods, ws(17, 3).steady), (5, 2));
    assert_eq!(ws(31, 12).periods, 2);
    assert_eq!((ws(5, 15).periods, ws(5, 15).steady), (2, 0));
    assert_eq!(st(&m.cpu, 0, 0).prev_flags & 3, HAVE_ON);
    // A block ending on an OFF leaves OFF_SINCE set; the next block continues the walk.
    m.accumulate(&[9000, 26_000], &[17, 5], &[3, 15], &[0, 0]);
    assert_eq!(st(&m.cpu, 17, 3).prev_flags & 3, HAVE_ON | OFF_SINCE);
    m.advance();
    m.accumulate(&[13_546, 26_010, 28_000], &[17, 5, 5], &[3, 15, 15], &[1, 1, 1]);
    m.assert_equal("after a frame boundary");
    // Time modulo 2³²: a burst start past the wrap.
    let t0 = (1i64 << 32) - 999;
    m.advance();
    m.accumulate(&[t0, t0 + 100, t0 + 2000], &[2, 2, 2], &[2, 2, 2], &[1, 0, 1]);
    assert_eq!(stats(&m.cpu, 2, 2).periods, 1);
    // Events outside the sensor are skipped.
    m.accumulate(&[t0 + 3000, t0 + 3001], &[40, 3], &[0, 20], &[1, 1]);
    m.assert_equal("across the 2³² µs wrap");
    // The window slides: the first block's slot is cleared, its flags with it.
    m.advance();
    m.assert_equal("after the first block's slot was reused");
}

#[test]
#[cfg_attr(
    not(gpu_adapter),
    ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)"
)]
fn a_synthetic_scene_with_one_drone_matches_the_cpu_frame_by_frame() {
    let g = gpu();
    use rotorcast::synth::{Scene, SceneConfig};
    let geometry = Geometry { width: 320, height: 240 };
    let scene = Scene::new(
        SceneConfig {
            geometry,
            duration_s: 0.25,
            drones: 1,
            span_px: Some((60.0, 90.0)),
            ..SceneConfig::default()
        },
        3,
    );
    let events = scene.events(0, scene.duration_us() + 1);
    assert!(events.len() > 10_000, "{} events", events.len());
    let cfg = DetectConfig::default();
    let mut m = Pair::new(g, geometry, &cfg);
    let mut k = None;
    // Batches that do not line up with frames, as a decoder hands them over.
    let mut checks = 0;
    for (n, chunk) in (0..events.len()).step_by(20_000).enumerate() {
        let end = (chunk + 20_000).min(events.len());
        let b = EventBatch {
            t: events.t[chunk..end].to_vec(),
            x: events.x[chunk..end].to_vec(),
            y: events.y[chunk..end].to_vec(),
            p: events.p[chunk..end].to_vec(),
        };
        m.push(&b, &mut k);
        if n % 4 == 3 {
            m.assert_equal(&format!("after batch {n}"));
            checks += 1;
        }
    }
    m.assert_equal("at the end");
    assert!(
        checks >= 1 && m.cpu.periods_recorded > 100,
        "a drone's rotors record periods: {}",
        m.cpu.periods_recorded
    );
    assert!(!m.cpu.active_tiles().is_empty());
}

/// Random events on a small sensor (some outside it), times mostly rising with steps back,
/// over several frames.
fn random_events() -> impl Strategy<Value = Vec<(u32, u16, u16, u8)>> {
    prop::collection::vec((0u32..4000, 0u16..13, 0u16..10, 0u8..2, 0u32..10), 1..600).prop_map(
        |v| {
            v.into_iter()
                .map(|(dt, x, y, p, back)| (if back == 0 { u32::MAX - 50 } else { dt }, x, y, p))
                .collect()
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    #[cfg_attr(not(gpu_adapter), ignore = "no GPU adapter on this machine (install mesa-vulkan-drivers for lavapipe)")]
    fn random_events_over_several_frames_match_the_cpu(ev in random_events(), tile in 0u32..3, window in 1u32..4) {
        let g = gpu();
        let cfg = DetectConfig { tile_px: 1 << tile, window_frames: window, ..DetectConfig::default() };
        let geometry = Geometry { width: 12, height: 9 };
        let mut m = Pair::new(g, geometry, &cfg);
        // Deltas: a "step back" is −51 µs (wrapping), others forward; times stay above 0.
        let mut t = 100_000i64;
        let mut b = EventBatch::default();
        for &(d, x, y, p) in &ev {
            t = if d == u32::MAX - 50 { t - 51 } else { t + d as i64 };
            b.t.push(t);
            b.x.push(x);
            b.y.push(y);
            b.p.push(p);
        }
        let mut k = None;
        let half = b.len() / 2;
        let first = EventBatch { t: b.t[..half].to_vec(), x: b.x[..half].to_vec(), y: b.y[..half].to_vec(), p: b.p[..half].to_vec() };
        let second = EventBatch { t: b.t[half..].to_vec(), x: b.x[half..].to_vec(), y: b.y[half..].to_vec(), p: b.p[half..].to_vec() };
        m.push(&first, &mut k);
        m.assert_equal("after the first half");
        m.push(&second, &mut k);
        m.assert_equal("at the end");
    }
}
