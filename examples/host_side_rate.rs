//! The host side alone (decode + job building, no stages) on a FRED-layout sequence folder, as
//! `rotorcast bench --only host` measures it on its generated input: ITERS passes (default 3),
//! wall time and events/s each. The thread count is rayon's (`RAYON_NUM_THREADS`); pair with
//! `/usr/bin/time -f %U` for CPU time.
//!
//! `RAYON_NUM_THREADS=2 cargo run --release --example host_side_rate -- SEQ_DIR [EVENT_FILE]`
//! (EVENT_FILE defaults to `SEQ_DIR/Event/events.raw`; the boxes are `SEQ_DIR/coordinates.txt`.)

use rotorcast::fred::annotations::{read, ParseOptions};
use rotorcast::rpm::RpmConfig;
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().ok_or("usage: host_side_rate SEQ_DIR [EVENT_FILE]")?);
    let file = args.next().map(PathBuf::from).unwrap_or_else(|| dir.join("Event/events.raw"));
    let iters: usize = std::env::var("ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(3);
    let ann = read(&dir.join("coordinates.txt"), ParseOptions::default())?;
    let cfg = RpmConfig::default();
    for _ in 0..iters {
        let mut src = rotorcast::formats::open(&file, &Default::default())?;
        let t0 = Instant::now();
        let stats = rotorcast::bench::rpm::host_side(src.as_mut(), &ann, &cfg, true)?;
        let dt = t0.elapsed().as_secs_f64();
        println!(
            "threads {} events {} jobs {} wall {dt:.3} s -> {:.1} M events/s",
            rayon::current_num_threads(),
            stats.events_seen,
            stats.jobs,
            stats.events_seen as f64 / dt / 1e6
        );
    }
    Ok(())
}
