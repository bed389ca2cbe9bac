//! Write a large FRED-like synthetic EVT 3.0 file, streaming (bounded memory), for memory and
//! speed measurements: `cargo run --release --example write_evt3 -- OUT.raw MILLIONS`.
//! The scene matches `benches/decode_evt3.rs`: three drones firing short pixel runs along rows
//! (written as vectors) plus background noise, one time step per µs.

use rotorcast::events::{Event, EventBatch, Geometry};
use rotorcast::formats::{self, Format};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().ok_or("usage: write_evt3 OUT.raw MILLIONS")?);
    let millions: u64 = args.next().ok_or("usage: write_evt3 OUT.raw MILLIONS")?.parse()?;
    let total = millions * 1_000_000;
    let mut sink = formats::create(&out, Format::Evt3, Geometry::GEN41)?;
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let (mut t, mut written) = (0i64, 0u64);
    let mut b = EventBatch::with_capacity(1 << 17);
    while written < total {
        b.clear();
        while b.len() < (1 << 17) - 64 {
            t += 1;
            for drone in 0..3u64 {
                let (cx, cy) = (200 + drone * 350, 200 + drone * 120);
                for _ in 0..1 + (rnd() & 1) {
                    let r = rnd();
                    let (y, x0) = ((cy + (r & 63)) as u16, (cx + ((r >> 8) & 127)) as u16);
                    let (len, p) = (2 + ((r >> 16) % 10) as u16, ((r >> 32) & 1) as u8);
                    for i in 0..len {
                        if (r >> (40 + i)) & 3 != 0 {
                            b.push(Event { t, x: x0 + i, y, p });
                        }
                    }
                }
            }
            let r = rnd();
            b.push(Event { t, x: (r % 1280) as u16, y: ((r >> 20) % 720) as u16, p: ((r >> 40) & 1) as u8 });
        }
        b.truncate(b.len().min((total - written) as usize));
        written += b.len() as u64;
        sink.write_batch(&b)?;
    }
    sink.finish()?;
    eprintln!("wrote {written} events to {}", out.display());
    Ok(())
}
