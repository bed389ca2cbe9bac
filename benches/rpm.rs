//! Whole RPM stage (job building + per-job stages + estimator) on a synthetic sequence with
//! FRED-like rates (4 s, 2 drones, 1.5 M/s background: ≈ 13.8 M events), 1 and 2 threads.
//! Throughput is in input events. `cargo bench --bench rpm`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorcast::bench::rpm::{BenchInput, BenchOptions};
use rotorcast::rpm::RpmMethod;
use std::time::Duration;

fn rpm_stage(c: &mut Criterion) {
    let input = BenchInput::generate(&BenchOptions::default());
    let mut g = c.benchmark_group("rpm_stage");
    g.throughput(Throughput::Elements(input.events.len() as u64));
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(8));
    for method in [RpmMethod::Paper, RpmMethod::Refined] {
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let name = format!("{}/{}t", format!("{method:?}").to_lowercase(), threads);
            g.bench_function(name, |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let (s, _) = pool.install(|| input.run_once(method)).unwrap();
                        total += Duration::from_secs_f64(s);
                    }
                    total
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, rpm_stage);
criterion_main!(benches);
