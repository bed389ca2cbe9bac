//! Criterion: the RPM stages alone over prebuilt job batches, CPU against GPU, on a 1 s
//! two-drone FRED-like scene. Prints why and measures only the CPU when no adapter exists.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorcast::bench::rpm::{BenchInput, BenchOptions};
use rotorcast::gpu::{GpuStages, Need};
use rotorcast::rpm::{BatchStages, CpuStages, RpmMethod};

fn stages(c: &mut Criterion) {
    let input = BenchInput::generate(&BenchOptions { seconds: 1.0, ..BenchOptions::default() });
    let gpu = GpuStages::open(Need::Any).expect("adapter opens");
    // The batches the GPU asks for (device-sized on a hardware adapter); the CPU runs the same.
    let sizing: &dyn BatchStages = match &gpu {
        Some(g) => g,
        None => &CpuStages,
    };
    // The CPU's batches take every job on the host; the GPU's are ranged where it takes them.
    let batches = rotorcast::bench::gpu::build_batches(&input, sizing, false).expect("batches");
    let gpu_batches = rotorcast::bench::gpu::build_batches(&input, sizing, true).expect("batches");
    match &gpu {
        Some(g) => eprintln!("gpu bench: adapter: {}", g.adapter()),
        None => eprintln!("gpu bench: no adapter; CPU rows only"),
    }
    let mut group = c.benchmark_group("rpm_stages");
    group.sample_size(10);
    group.throughput(Throughput::Elements(input.events.len() as u64));
    let run = |s: &dyn BatchStages, batches: &[rotorcast::rpm::JobBatch]| {
        for b in batches {
            std::hint::black_box(s.process(b, &input.config, RpmMethod::Paper).expect("stages"));
        }
    };
    group.bench_function("paper/cpu", |b| b.iter(|| run(&CpuStages, &batches.batches)));
    if let Some(g) = &gpu {
        group.bench_function("paper/gpu", |b| b.iter(|| run(g, &gpu_batches.batches)));
    }
    group.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
