//! Decode speed of rotorcast's EVT 3.0 reader against the `evt3` crate, timed in on-CPU
//! thread time (`/proc/thread-self/schedstat`), so that other processes on a shared machine
//! do not count:
//! `cargo run --release --features bench-baselines --example evt3_speed [syn|evk4[_crate]]`.

use rotorcast::events::{EventBatch, Geometry};
use rotorcast::formats::{self, header, Format};
use std::path::Path;
struct Instant(u64);
impl Instant {
    fn now() -> Self {
        Instant(cpu_ns())
    }
    fn elapsed(&self) -> std::time::Duration {
        std::time::Duration::from_nanos(cpu_ns() - self.0)
    }
}
/// On-CPU time of this thread (load on the shared machine does not count).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

use rotorcast::bench::decode::{
    evt3_crate as crate_, evt3_decoder_only as decoder, read_evt3, FredLikeStream,
};

fn synthetic(n: usize) -> EventBatch {
    FredLikeStream::take(n)
}

fn ours(bytes: &[u8]) -> u64 {
    read_evt3(bytes).unwrap()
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
        for _ in 0..10 {
            n += if which.ends_with("crate") {
                crate_(payload)
            } else if which.ends_with("dec") {
                decoder(payload)
            } else {
                ours(bytes)
            };
        }
        println!("{which}: {:.1} M/s", n as f64 / t0.elapsed().as_secs_f64() / 1e6);
        return;
    }
    for (name, bytes) in [("syn", &syn), ("evk4", &evk4)] {
        let h = header::read_header(&mut &bytes[..], Path::new("x")).unwrap();
        let payload = &bytes[h.len as usize..];
        for _ in 0..3 {
            let t0 = Instant::now();
            let n = ours(bytes);
            let a = t0.elapsed().as_secs_f64();
            let t0 = Instant::now();
            let m = crate_(payload);
            let b = t0.elapsed().as_secs_f64();
            println!(
                "{name}: ours {:.1} M/s  crate {:.1} M/s  ratio {:.2} (n {n} {m})",
                n as f64 / a / 1e6,
                m as f64 / b / 1e6,
                b / a
            );
        }
    }
}
