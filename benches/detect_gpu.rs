//! The detector's frequency map on the GPU against the CPU `FrequencyMap`, on the same events in
//! the same run: a 0.5 s one-drone 1280×720 synthetic scene, cut into frame blocks as the
//! detector cuts them. Prints events/s of both (and checks they agree); without an adapter,
//! the CPU row only. `cargo bench --bench detect_gpu`.

use rotorcast::detect::freq_map::FrequencyMap;
use rotorcast::detect::{frame_of, DetectConfig};
use rotorcast::fred::annotations::FRAME_PERIOD_US;
use rotorcast::gpu::{GpuFrequencyMap, GpuStages, Need};
use rotorcast::synth::{Scene, SceneConfig};
use std::time::Instant;

fn main() {
    let scene = Scene::new(SceneConfig { duration_s: 0.5, drones: 1, ..SceneConfig::default() }, 3);
    let geometry = scene.config.geometry;
    let events = scene.events(0, scene.duration_us() + 1);
    let cfg = DetectConfig::default();
    let mut blocks = Vec::new();
    let (mut i, n) = (0, events.len());
    let mut k = frame_of(events.t[0]);
    while i < n {
        let j = i + events.t[i..].iter().position(|&t| t > k * FRAME_PERIOD_US).unwrap_or(n - i);
        blocks.push(i..j);
        k += 1;
        i = j;
    }
    let mut cpu = FrequencyMap::new(geometry, &cfg);
    let t = Instant::now();
    for r in &blocks {
        cpu.accumulate(
            &events.t[r.clone()],
            &events.x[r.clone()],
            &events.y[r.clone()],
            &events.p[r.clone()],
        );
        cpu.advance();
    }
    let cpu_s = t.elapsed().as_secs_f64();
    println!("{}x{}, {n} events in {} frame blocks", geometry.width, geometry.height, blocks.len());
    println!("cpu FrequencyMap  {:8.1} M events/s ({:.3} s)", n as f64 / cpu_s / 1e6, cpu_s);
    let Some(g) = GpuStages::open(Need::Any).expect("adapter opens") else {
        println!("gpu: no adapter; CPU row only");
        return;
    };
    // One warm-up map (the first dispatches allocate the pool's buffers).
    let mut warm = GpuFrequencyMap::new(&g, geometry, &cfg).expect("gpu map");
    warm.accumulate(&events.t[..1], &events.x[..1], &events.y[..1], &events.p[..1])
        .expect("warm-up");
    warm.read().expect("warm-up read");
    let mut gm = GpuFrequencyMap::new(&g, geometry, &cfg).expect("gpu map");
    let t = Instant::now();
    for r in &blocks {
        gm.accumulate(
            &events.t[r.clone()],
            &events.x[r.clone()],
            &events.y[r.clone()],
            &events.p[r.clone()],
        )
        .expect("gpu accumulate");
        gm.advance();
    }
    let snap = gm.read().expect("gpu read-back");
    let gpu_s = t.elapsed().as_secs_f64();
    assert!(snap.states == cpu.states() && snap.slots == cpu.slots(), "GPU and CPU maps differ");
    println!("gpu ({})  {:8.1} M events/s ({:.3} s)", g.adapter(), n as f64 / gpu_s / 1e6, gpu_s);
}
