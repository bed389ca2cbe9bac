//! Measuring harnesses, above what they measure: throughput for `rotorcast bench` and the
//! criterion benches (each stage against a baseline measured in the same run, on inputs
//! generated here: no dataset needed), and RPM accuracy against a synthetic scene's truth.

pub mod accuracy;
pub mod decode;
pub mod gpu;
pub mod rpm;

/// One measured setting.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Figure {
    pub stage: String,
    pub variant: String,
    pub events: u64,
    /// Best wall time of the repeats.
    pub seconds: f64,
    /// Whether this row is the stage's baseline.
    pub baseline: bool,
    /// A profiled GPU kernel's rows: workgroups dispatched, and the longest serial chain
    /// (items one invocation takes one after another; for the cell walks, the longest cell's
    /// events).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub workgroups: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub longest_chain: Option<u64>,
}

impl Figure {
    pub fn events_per_s(&self) -> f64 {
        self.events as f64 / self.seconds
    }
}

/// Drain a source in the batches job building reads (triggers dropped, as `rpm` does): the
/// events decoded.
pub fn drain(source: &mut dyn crate::events::EventSource) -> crate::Result<u64> {
    let mut b = crate::events::EventBatch::with_capacity(crate::events::DEFAULT_BATCH);
    let mut n = 0;
    while source.next_batch(&mut b, crate::events::DEFAULT_BATCH)? {
        n += std::hint::black_box(&b).len() as u64;
        drop(source.take_triggers());
    }
    Ok(n)
}

/// A rayon pool of `threads` workers (at least one) for a bench setting.
pub fn thread_pool(threads: usize) -> crate::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| crate::error::Error::Runtime(format!("bench: thread pool: {e}")))
}

/// Best wall time of `repeats` runs of `f` (which returns the events it processed).
pub fn best_of(
    repeats: usize,
    mut f: impl FnMut() -> crate::Result<u64>,
) -> crate::Result<(f64, u64)> {
    let mut best = f64::INFINITY;
    let mut n = 0;
    for _ in 0..repeats.max(1) {
        let t = std::time::Instant::now();
        n = f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok((best, n))
}

/// A table of figures: each row with its throughput and its ratio to its stage's baseline.
/// The text columns are as wide as their longest entry, so every row lines up.
pub fn format_table(figs: &[Figure]) -> String {
    let width = |head: &str, cell: fn(&Figure) -> &str| {
        figs.iter()
            .map(|f| cell(f).chars().count())
            .chain([head.chars().count()])
            .max()
            .unwrap_or(0)
    };
    let (ws, wv) = (width("stage", |f| &f.stage), width("variant", |f| &f.variant));
    let mut s = format!(
        "{:<ws$} {:<wv$} {:>12} {:>10} {:>12} {:>12}\n",
        "stage", "variant", "events", "seconds", "M events/s", "× baseline"
    );
    for f in figs {
        let base = figs.iter().find(|b| b.stage == f.stage && b.baseline);
        let ratio = base
            .map_or(String::from("-"), |b| format!("{:.2}", f.events_per_s() / b.events_per_s()));
        s.push_str(&format!(
            "{:<ws$} {:<wv$} {:>12} {:>10.4} {:>12.1} {:>12}\n",
            f.stage,
            f.variant,
            f.events,
            f.seconds,
            f.events_per_s() / 1e6,
            if f.baseline { "baseline".to_string() } else { ratio }
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_columns_line_up_with_long_variants() {
        let fig = |stage: &str, variant: &str, baseline| Figure {
            stage: stage.into(),
            variant: variant.into(),
            events: 1000,
            seconds: 0.5,
            baseline,
            ..Figure::default()
        };
        let figs = [
            fig(
                "decode",
                "evt3 decoding on 1 thread, 2 at once (the cores this machine gives now)",
                true,
            ),
            fig("refined stages", "refined, gpu burst_intervals (profiled)", false),
            fig("decode", "short", false),
        ];
        let t = format_table(&figs);
        // The `events` column ends at the same character on every line.
        let ends: Vec<usize> = t
            .lines()
            .map(|l| {
                let cell = if l.starts_with("stage") { "events" } else { "1000" };
                l[..l.find(cell).unwrap()].chars().count() + cell.len()
            })
            .collect();
        assert!(ends.windows(2).all(|w| w[0] == w[1]), "{t}");
    }
}
