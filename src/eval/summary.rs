//! Aggregation over a split: the primary mean over all windows, per-sequence means with their
//! median and quartiles, and the paired bootstrap against `kalman`.

use crate::eval::bootstrap::{paired, Paired, PairedDiff};
use crate::eval::metrics::Quartiles;
use crate::eval::score::SequenceResult;
use crate::track::{Method, HORIZONS};

#[derive(Clone, Debug, PartialEq)]
pub struct HorizonSummary {
    pub horizon: usize,
    pub windows: usize,
    /// Mean over all windows of the split (`None` with no windows).
    pub ade: Option<f64>,
    pub fde: Option<f64>,
    /// Sequences with at least one window.
    pub sequences: usize,
    pub ade_per_sequence: Option<Quartiles>,
    pub fde_per_sequence: Option<Quartiles>,
    /// Mean error at each step h = 1…H over all windows.
    pub step_mean: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct MethodSummary {
    pub method: Method,
    pub horizons: Vec<HorizonSummary>,
    /// Ids of the sequences where the method could not run, with the reason.
    pub unavailable: Vec<(String, String)>,
    /// Against `kalman` per horizon: (ADE, FDE) paired differences; `None` for `kalman` itself
    /// or when `kalman` was not run.
    pub vs_kalman: Vec<Option<(PairedDiff, PairedDiff)>>,
    /// When some method is unavailable on some sequences: this method's figures over only the
    /// sequences where every method ran (the windows all methods share), so that the headline
    /// compares like with like. `None` when every method ran everywhere.
    pub shared: Option<Vec<HorizonSummary>>,
}

#[derive(Clone, Copy, Debug)]
pub struct BootstrapOptions {
    pub resamples: usize,
    pub seed: u64,
}

impl Default for BootstrapOptions {
    fn default() -> Self {
        Self {
            resamples: crate::eval::bootstrap::DEFAULT_RESAMPLES,
            seed: crate::eval::bootstrap::DEFAULT_SEED,
        }
    }
}

pub fn summarise(
    results: &[SequenceResult],
    methods: &[Method],
    boot: BootstrapOptions,
) -> Vec<MethodSummary> {
    let scored = |r: &SequenceResult, m: Method| {
        matches!(r.outcome(m), Some(crate::eval::score::Outcome::Scored(_)))
    };
    // A method that ran on no sequence (no RPM anywhere, no ground truth for oracle-rpm) is left
    // out of the shared windows, so that the others still have a comparison.
    let ran: Vec<Method> =
        methods.iter().copied().filter(|&m| results.iter().any(|r| scored(r, m))).collect();
    let everywhere = |r: &&SequenceResult| ran.iter().all(|&m| scored(r, m));
    let common: Vec<SequenceResult> = results.iter().filter(everywhere).cloned().collect();
    let partial = common.len() < results.len();
    methods
        .iter()
        .map(|&m| {
            let horizons = HORIZONS
                .iter()
                .enumerate()
                .map(|(hi, &h)| horizon_summary(results, m, hi, h))
                .collect();
            let unavailable = results
                .iter()
                .filter_map(|r| match r.outcome(m) {
                    Some(crate::eval::score::Outcome::Unavailable(u)) => {
                        Some((r.id.clone(), u.to_string()))
                    }
                    _ => None,
                })
                .collect();
            let vs_kalman = (0..HORIZONS.len())
                .map(|hi| {
                    if m == Method::Kalman || !methods.contains(&Method::Kalman) {
                        return None;
                    }
                    let pairs = |fde: bool| -> Vec<Paired> {
                        results
                            .iter()
                            .filter_map(|r| {
                                let a = r.scores(m, hi)?;
                                let b = r.scores(Method::Kalman, hi)?;
                                let (sa, sb) = if fde {
                                    (a.fde_sum(), b.fde_sum())
                                } else {
                                    (a.ade_sum(), b.ade_sum())
                                };
                                Some(Paired { sum: sa, sum_ref: sb, windows: a.windows.len() })
                            })
                            .collect()
                    };
                    Some((
                        paired(&pairs(false), boot.resamples, boot.seed)?,
                        paired(&pairs(true), boot.resamples, boot.seed)?,
                    ))
                })
                .collect();
            let shared = (partial && ran.contains(&m)).then(|| {
                HORIZONS
                    .iter()
                    .enumerate()
                    .map(|(hi, &h)| horizon_summary(&common, m, hi, h))
                    .collect()
            });
            MethodSummary { method: m, horizons, unavailable, vs_kalman, shared }
        })
        .collect()
}

fn horizon_summary(results: &[SequenceResult], m: Method, hi: usize, h: usize) -> HorizonSummary {
    let (mut n, mut ade, mut fde) = (0usize, 0.0, 0.0);
    let mut step = vec![0.0; h];
    let (mut seq_ade, mut seq_fde) = (Vec::new(), Vec::new());
    for s in results.iter().filter_map(|r| r.scores(m, hi)) {
        n += s.windows.len();
        ade += s.ade_sum();
        fde += s.fde_sum();
        for (a, b) in step.iter_mut().zip(&s.step_error_sum) {
            *a += b;
        }
        if let Some((a, f)) = s.mean() {
            seq_ade.push(a);
            seq_fde.push(f);
        }
    }
    let mean = |sum: f64| (n > 0).then(|| sum / n as f64);
    HorizonSummary {
        horizon: h,
        windows: n,
        ade: mean(ade),
        fde: mean(fde),
        sequences: seq_ade.len(),
        ade_per_sequence: Quartiles::of(&seq_ade),
        fde_per_sequence: Quartiles::of(&seq_fde),
        step_mean: step.iter().map(|s| if n > 0 { s / n as f64 } else { f64::NAN }).collect(),
    }
}
