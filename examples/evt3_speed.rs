//! Decode speed of rotorcast's EVT 3.0 reader against the `evt3` crate, timed in on-CPU
//! thread time (`/proc/thread-self/schedstat`), so that other processes on a shared machine
//! do not count: `cargo run --release --example evt3_speed [syn|evk4[_crate]]`.

use rotorcast::events::{EventBatch, Geometry, DEFAULT_BATCH, Event};
use rotorcast::formats::{self, Format, OpenOptions, header};
use std::path::Path;
struct Instant(u64);
impl Instant {
    fn now() -> Self { Instant(cpu_ns()) }
    fn elapsed(&self) -> std::time::Duration { std::time::Duration::from_nanos(cpu_ns() - self.0) }
}
/// On-CPU time of this thread (load on the shared machine does not count).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat").unwrap().split_whitespace().next().unwrap().parse().unwrap()
}

fn synthetic(n: usize) -> EventBatch {
    let mut b = EventBatch::with_capacity(n);
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut rnd = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
    let mut t = 0i64;
    while b.len() < n {
        t += 1;
        for drone in 0..3u64 {
            let cx = 200 + drone * 350; let cy = 200 + drone * 120;
            for _ in 0..1 + (rnd() & 1) {
                let r = rnd();
                let y = (cy + (r & 63)) as u16; let x0 = (cx + ((r >> 8) & 127)) as u16;
                let len = 2 + ((r >> 16) % 10) as u16; let p = ((r >> 32) & 1) as u8;
                for i in 0..len { if (r >> (40 + i)) & 3 != 0 { b.push(Event{t, x: x0+i, y, p}); } }
            }
        }
        let r = rnd();
        b.push(Event{t, x: (r % 1280) as u16, y: ((r >> 20) % 720) as u16, p: ((r >> 40) & 1) as u8});
    }
    b.truncate(n); b
}

fn ours(bytes: &[u8]) -> u64 {
    let mut src = formats::open_bytes(Path::new("b.raw"), bytes.to_vec(), &OpenOptions::default()).unwrap();
    let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
    let mut n = 0u64; let mut s = 0i64;
    while src.next_batch(&mut b, DEFAULT_BATCH).unwrap() { n += b.len() as u64; s = s.wrapping_add(b.t[b.len()/2]); }
    std::hint::black_box(s); n
}
fn decoder(payload: &[u8]) -> u64 {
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
            std::hint::black_box(&b);
            b.clear();
        }
    }
    n
}
fn crate_(payload: &[u8]) -> u64 {
    let mut dec = evt3::Evt3Decoder::new();
    let mut sink = evt3::ColumnarEventSink::with_cd_capacity(1 << 20);
    let mut n = 0u64;
    for chunk in payload.chunks(1 << 20) { dec.decode_bytes_into(chunk, &mut sink); n += sink.cd.len() as u64; std::hint::black_box(&sink); sink.clear(); }
    n
}
fn main() {
    let ev = synthetic(20_000_000);
    let syn = formats::encode_to_vec(Format::Evt3, Geometry::GEN41, &ev, &[]).unwrap();
    let evk4 = std::fs::read("../shared/fixtures/events/evk4_evt3.raw").unwrap();
    let which = std::env::args().nth(1).unwrap_or_default();
    if !which.is_empty() {
        let bytes = if which.starts_with("syn") { &syn } else { &evk4 };
        let h = header::read_header(&mut &bytes[..], Path::new("x")).unwrap();
        let payload = &bytes[h.len as usize..];
        let t0 = Instant::now();
        let mut n = 0;
        for _ in 0..10 { n += if which.ends_with("crate") { crate_(payload) } else if which.ends_with("dec") { decoder(payload) } else { ours(bytes) }; }
        println!("{which}: {:.1} M/s", n as f64 / t0.elapsed().as_secs_f64() / 1e6);
        return;
    }
    for (name, bytes) in [("syn", &syn), ("evk4", &evk4)] {
        let h = header::read_header(&mut &bytes[..], Path::new("x")).unwrap();
        let payload = &bytes[h.len as usize..];
        for _ in 0..3 {
            let t0 = Instant::now(); let n = ours(bytes); let a = t0.elapsed().as_secs_f64();
            let t0 = Instant::now(); let m = crate_(payload); let b = t0.elapsed().as_secs_f64();
            println!("{name}: ours {:.1} M/s  crate {:.1} M/s  ratio {:.2} (n {n} {m})", n as f64 / a / 1e6, m as f64 / b / 1e6, b / a);
        }
    }
}
