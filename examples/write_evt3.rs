//! Write a large FRED-like synthetic EVT 3.0 file, streaming (bounded memory), for memory and
//! speed measurements: `cargo run --release --example write_evt3 -- OUT.raw MILLIONS`.
//! The scene matches `benches/decode_evt3.rs`: three drones firing short pixel runs along rows
//! (written as vectors) plus background noise, one time step per µs.

use rotorcast::events::{EventBatch, Geometry};
use rotorcast::formats::{self, Format};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().ok_or("usage: write_evt3 OUT.raw MILLIONS")?);
    let millions: u64 = args.next().ok_or("usage: write_evt3 OUT.raw MILLIONS")?.parse()?;
    let total = millions * 1_000_000;
    let mut sink = formats::create(&out, Format::Evt3, Geometry::GEN41)?;
    let mut stream = rotorcast::bench::decode::FredLikeStream::default();
    let mut written = 0u64;
    let mut b = EventBatch::with_capacity(1 << 17);
    while written < total {
        b.clear();
        stream.fill(&mut b, (1 << 17) - 64);
        b.truncate(b.len().min((total - written) as usize));
        written += b.len() as u64;
        sink.write_batch(&b)?;
    }
    sink.finish()?;
    eprintln!("wrote {written} events to {}", out.display());
    Ok(())
}
