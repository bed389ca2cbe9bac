//! Generation speed of the synthetic scene generator (events/s) and the time to write the demo
//! dataset. Record figures in BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorcast::events::EventBatch;
use rotorcast::synth::{write_dataset, DatasetConfig, DroneClass, Generator, Scene, SceneConfig};
use std::time::Duration;

fn generate(c: &mut Criterion) {
    let mut g = c.benchmark_group("synth");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    for (name, class) in [("mini2", DroneClass::DjiMini2), ("air75", DroneClass::BetafpvAir75)] {
        let cfg = SceneConfig {
            duration_s: 1.0,
            drones: 1,
            classes: vec![class],
            ..SceneConfig::default()
        };
        let scene = Scene::new(cfg, 3);
        let n = scene.events(0, scene.duration_us()).len() as u64;
        g.throughput(Throughput::Elements(n));
        g.bench_function(format!("generate_1s_1280x720_{name}"), |b| {
            b.iter(|| {
                let mut gen = Generator::new(&scene);
                let mut batch = EventBatch::default();
                let mut total = 0;
                while gen.step(&mut batch, None) {
                    total += batch.len();
                    batch.clear();
                }
                total
            })
        });
    }
    g.finish();
}

fn demo_dataset(c: &mut Criterion) {
    let mut g = c.benchmark_group("synth");
    g.sample_size(10).measurement_time(Duration::from_secs(30));
    let cfg = DatasetConfig::demo(0);
    g.bench_function("write_demo_dataset", |b| {
        b.iter(|| {
            let dir = tempfile::tempdir().unwrap();
            write_dataset(dir.path(), &cfg).unwrap().events()
        })
    });
    g.finish();
}

criterion_group!(benches, generate, demo_dataset);
criterion_main!(benches);
