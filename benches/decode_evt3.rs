//! EVT 3.0 decoding throughput: rotorcast's streaming reader against the `evt3` crate on the
//! same bytes, in the same run. Inputs: a 20 M-event FRED-like synthetic file encoded here
//! (vectors along rows, as cameras write them) and the EVK4 fixture when `../shared` exists.
//! Both decoders stream: ours hands out `DEFAULT_BATCH`-event batches, the `evt3` crate gets
//! 1 MiB byte chunks into a columnar sink that is cleared after each chunk.
//! `cargo bench --features bench-baselines --bench decode_evt3` (the `evt3` crate is behind it).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorcast::events::{EventBatch, Geometry, DEFAULT_BATCH};
use rotorcast::formats::{self, header, Format, OpenOptions};
use std::hint::black_box;
use std::path::Path;

fn synthetic(n: usize) -> EventBatch {
    rotorcast::bench::decode::FredLikeStream::take(n)
}

fn ours(bytes: &[u8]) -> u64 {
    let opts = OpenOptions::default();
    let mut src = formats::open_bytes(Path::new("bench.raw"), bytes.to_vec(), &opts).unwrap();
    let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
    let mut n = 0u64;
    while src.next_batch(&mut b, DEFAULT_BATCH).unwrap() {
        n += b.len() as u64;
        black_box(&b);
    }
    n
}

fn ours_decoder(payload: &[u8]) -> u64 {
    rotorcast::bench::decode::evt3_decoder_only(payload)
}

fn evt3_crate(payload: &[u8]) -> u64 {
    rotorcast::bench::decode::evt3_crate(payload)
}

fn bench_one(c: &mut Criterion, name: &str, bytes: &[u8]) {
    let h = header::read_header(&mut &bytes[..], Path::new(name)).unwrap();
    let payload = &bytes[h.len as usize..];
    let n = ours(bytes);
    assert_eq!(n, evt3_crate(payload), "both decoders see the same events");
    assert_eq!(n, ours_decoder(payload));
    let mut g = c.benchmark_group(format!("decode_evt3/{name}"));
    g.throughput(Throughput::Elements(n));
    g.sample_size(10);
    g.measurement_time(std::time::Duration::from_secs(8));
    g.bench_function("rotorcast_reader", |bch| bch.iter(|| ours(black_box(bytes))));
    g.bench_function("rotorcast_decoder", |bch| bch.iter(|| ours_decoder(black_box(payload))));
    g.bench_function("evt3_crate", |bch| bch.iter(|| evt3_crate(black_box(payload))));
    g.finish();
}

fn decode(c: &mut Criterion) {
    let events = synthetic(20_000_000);
    let bytes = formats::encode_to_vec(Format::Evt3, Geometry::GEN41, &events, &[]).unwrap();
    drop(events);
    eprintln!("synthetic: 20 M events in {} bytes", bytes.len());
    bench_one(c, "synthetic_20M", &bytes);
    let evk4 =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/events/evk4_evt3.raw");
    match std::fs::read(&evk4) {
        Ok(b) => bench_one(c, "evk4", &b),
        Err(_) => eprintln!("skipping the EVK4 fixture: {} not present", evk4.display()),
    }
    let street = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gen41_street_evt3.raw"),
    )
    .unwrap();
    bench_one(c, "gen41_street", &street);
}

criterion_group!(benches, decode);
criterion_main!(benches);
