//! Read a Prophesee HDF5 file through the streaming source ITERS times (default 3) and print
//! open time, total time and events/s per pass. Pair with `perf stat -e task-clock` to get
//! events per CPU-second, which stays meaningful on a machine shared with other work.
//!
//! `ITERS=100 RAYON_NUM_THREADS=1 cargo run --release --example hdf5_read_rate -- FILE.hdf5`

use rotorcast::events::{EventBatch, EventSource, DEFAULT_BATCH};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path =
        std::path::PathBuf::from(std::env::args().nth(1).ok_or("usage: hdf5_read_rate FILE.hdf5")?);
    let iters: usize = std::env::var("ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(3);
    let mut batch = EventBatch::with_capacity(DEFAULT_BATCH);
    for _ in 0..iters {
        let start = Instant::now();
        let mut src = rotorcast::formats::hdf5::open(&path)?;
        let opened = start.elapsed();
        let mut n = 0;
        while src.next_batch(&mut batch, DEFAULT_BATCH)? {
            n += batch.len();
        }
        let total = start.elapsed();
        println!(
            "open {opened:?} total {total:?} events {n} -> {:.1} M events/s",
            n as f64 / total.as_secs_f64() / 1e6
        );
    }
    Ok(())
}
