use rotorcast::events::{EventBatch, EventSource, DEFAULT_BATCH};
use std::time::Instant;
fn main() {
    let p = std::path::PathBuf::from(std::env::args().nth(1).unwrap());
    for _ in 0..std::env::var("ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(3) {
        let t = Instant::now();
        let mut src = rotorcast::formats::hdf5::open(&p).unwrap();
        let t_open = t.elapsed();
        let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
        let mut n = 0;
        while src.next_batch(&mut b, DEFAULT_BATCH).unwrap() { n += b.len(); }
        let t_all = t.elapsed();
        println!("open {:?} total {:?} n {n} -> {:.1} Mev/s", t_open, t_all, n as f64 / t_all.as_secs_f64() / 1e6);
    }
}
