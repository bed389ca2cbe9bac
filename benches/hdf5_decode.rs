//! Decode throughput of Prophesee HDF5 (ECF) files: the chunk decoder alone on one thread, and
//! the whole streaming container read (metadata, positional chunk reads, parallel decode into
//! batches). Input: `../shared/fixtures/hdf5/b_multichunk_2M` when present (2 000 003 events,
//! 123 chunks, all three coordinate encodings), else the vendored `a_small_50k`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorcast::events::{EventBatch, EventSource, DEFAULT_BATCH};
use rotorcast::formats::hdf5::{self, ecf};
use std::path::PathBuf;

fn input() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let big = root.join("../shared/fixtures/hdf5/b_multichunk_2M/events.hdf5");
    if big.exists() {
        big
    } else {
        root.join("tests/data/hdf5/a_small_50k/events.hdf5")
    }
}

fn read_through(src: &mut hdf5::Hdf5Source, batch: &mut EventBatch) -> u64 {
    let mut sum = 0u64;
    while src.next_batch(batch, DEFAULT_BATCH).unwrap() {
        sum = sum.wrapping_add(batch.t[batch.len() - 1] as u64 + batch.x[0] as u64);
    }
    sum
}

fn bench(c: &mut Criterion) {
    let path = input();
    let src = hdf5::open(&path).unwrap();
    let n = src.len();
    let container = src.container();
    let stored: Vec<Vec<u8>> = (0..container.chunks.len())
        .map(|i| {
            let mut b = vec![];
            container.read_stored(i, &mut b).unwrap();
            b
        })
        .collect();
    let mut g = c.benchmark_group(format!(
        "hdf5_decode/{}",
        path.parent().unwrap().file_name().unwrap().to_string_lossy()
    ));
    g.throughput(Throughput::Elements(n));
    g.sample_size(20);

    let mut cols = EventBatch::with_capacity(ecf::MAX_EVENTS);
    g.bench_function("ecf_chunks_1_thread", |b| {
        b.iter(|| {
            let mut total = 0;
            for s in &stored {
                cols.clear();
                total += ecf::decode(s, &mut cols).unwrap();
            }
            total
        })
    });

    let mut batch = EventBatch::with_capacity(DEFAULT_BATCH);
    g.bench_function("container_read_parallel", |b| {
        b.iter(|| {
            let mut src = hdf5::open(&path).unwrap();
            read_through(&mut src, &mut batch)
        })
    });

    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    g.bench_function("container_read_1_thread", |b| {
        b.iter(|| {
            one.install(|| {
                let mut src = hdf5::open(&path).unwrap();
                read_through(&mut src, &mut batch)
            })
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
