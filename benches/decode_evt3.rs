//! EVT 3.0 decoding throughput: rotorcast's streaming reader against the `evt3` crate on the
//! same bytes, in the same run. Inputs: a 20 M-event FRED-like synthetic file encoded here
//! (vectors along rows, as cameras write them) and the EVK4 fixture when `../shared` exists.
//! Both decoders stream: ours hands out `DEFAULT_BATCH`-event batches, the `evt3` crate gets
//! 1 MiB byte chunks into a columnar sink that is cleared after each chunk.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorcast::events::{EventBatch, Geometry, DEFAULT_BATCH};
use rotorcast::formats::{self, header, Format, OpenOptions};
use std::hint::black_box;
use std::path::Path;

/// A FRED-like scene: a few drones whose propellers fire short runs of pixels along rows,
/// plus sparse background noise, at ~5 M events/s.
fn synthetic(n: usize) -> EventBatch {
    let mut b = EventBatch::with_capacity(n);
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut t = 0i64;
    while b.len() < n {
        t += 1;
        for drone in 0..3u64 {
            let cx = 200 + drone * 350;
            let cy = 200 + drone * 120;
            // 1–2 rows of a blade edge: runs of 2–11 pixels.
            for _ in 0..1 + (rnd() & 1) {
                let r = rnd();
                let y = (cy + (r & 63)) as u16;
                let x0 = (cx + ((r >> 8) & 127)) as u16;
                let len = 2 + ((r >> 16) % 10) as u16;
                let p = ((r >> 32) & 1) as u8;
                for i in 0..len {
                    if (r >> (40 + i)) & 3 != 0 {
                        b.t.push(t);
                        b.x.push(x0 + i);
                        b.y.push(y);
                        b.p.push(p);
                    }
                }
            }
        }
        let r = rnd();
        b.t.push(t);
        b.x.push((r % 1280) as u16);
        b.y.push(((r >> 20) % 720) as u16);
        b.p.push(((r >> 40) & 1) as u8);
    }
    b.truncate(n);
    b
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

/// Our decoder alone on the payload, fed 1 MiB slices like the crate below (no reader, no copy).
fn ours_decoder(payload: &[u8]) -> u64 {
    use rotorcast::formats::{evt3::Evt3Decoder, stream::WordDecoder, TimeShift};
    let mut dec = Evt3Decoder::new(Geometry::GEN41, TimeShift::Default);
    let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
    let (mut trig, mut stats) = (Vec::new(), Default::default());
    let mut n = 0u64;
    for chunk in payload.chunks(1 << 20) {
        let mut rest = chunk;
        while !rest.is_empty() {
            let used = dec.decode(rest, &mut b, DEFAULT_BATCH, &mut trig, &mut stats);
            rest = &rest[used..];
            n += b.len() as u64;
            black_box(&b);
            b.clear();
        }
    }
    n
}

fn evt3_crate(payload: &[u8]) -> u64 {
    let mut dec = evt3::Evt3Decoder::new();
    let mut sink = evt3::ColumnarEventSink::with_cd_capacity(1 << 20);
    let mut n = 0u64;
    for chunk in payload.chunks(1 << 20) {
        dec.decode_bytes_into(chunk, &mut sink);
        n += sink.cd.len() as u64;
        black_box(&sink);
        sink.clear();
    }
    n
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
    let evk4 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/events/evk4_evt3.raw");
    match std::fs::read(&evk4) {
        Ok(b) => bench_one(c, "evk4", &b),
        Err(_) => eprintln!("skipping the EVK4 fixture: {} not present", evk4.display()),
    }
    let street = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gen41_street_evt3.raw")).unwrap();
    bench_one(c, "gen41_street", &street);
}

criterion_group!(benches, decode);
criterion_main!(benches);
