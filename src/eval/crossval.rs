//! Held-out evaluation: tune on each fold's training sequences, score its held-out ones.
//!
//! Folds are leave-one-sequence-out over the given sequences ([`loo`]) or read from a file
//! ([`read_folds`]: one fold per line, `TRAIN ids -> TEST ids`). [`run`] hands tuning only the
//! training sequences' inputs (a held-out sequence cannot reach it) and scores the tuned config
//! on the held-out ones.
//!
//! Intervals come from a paired **block bootstrap over windows** ([`block_bootstrap`]): two or
//! four sequences are too few to resample, and windows of one track overlap their horizons, so
//! the unit is a block of `block` consecutive windows of one track segment. Resampling blocks
//! with replacement keeps the correlation inside a block; the same blocks are drawn for every
//! method, so differences between methods are paired. Reported per method and figure (ADE/FDE at
//! 0.4/0.8 s): the window mean with its 2.5–97.5 % interval, the relative difference to
//! `linear` (fraction, negative = better) and, for RPM-informed methods, the difference to their
//! RPM-free counterpart (pixels).
use crate::error::{Error, Result};
use crate::eval::bootstrap::{Interval, SplitMix64};
use crate::eval::score::{score_sequence, SequenceInput, SequenceResult};
use crate::eval::tune::{self, TuneEvent};
use crate::track::{Method, TrackConfig, HORIZONS};
use std::path::Path;

/// One fold: tune on `train`, score `test`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Fold {
    pub name: String,
    pub train: Vec<String>,
    pub test: Vec<String>,
}

/// Leave-one-sequence-out folds over `ids` (at least two).
pub fn loo(ids: &[String]) -> Result<Vec<Fold>> {
    if ids.len() < 2 {
        return Err(Error::Usage(format!(
            "--folds loo needs at least two sequences, found {}",
            ids.len()
        )));
    }
    Ok(ids
        .iter()
        .map(|held| Fold {
            name: format!("hold out {held}"),
            train: ids.iter().filter(|i| *i != held).cloned().collect(),
            test: vec![held.clone()],
        })
        .collect())
}

/// Parse a folds file: one fold per line `TRAIN -> TEST`, ids separated by spaces or commas
/// (FRED's `N/` accepted); blank lines and `#` comments ignored. A fold needs both sides, and
/// no id on both.
pub fn parse_folds(text: &str, path: &Path) -> Result<Vec<Fold>> {
    let mut folds = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let bad = |msg: String| Error::parse(path, i + 1, msg);
        let (train, test) = line
            .split_once("->")
            .ok_or_else(|| bad(format!("expected `TRAIN ids -> TEST ids`, got {line:?}")))?;
        let ids = |side: &str| -> Result<Vec<String>> {
            side.split(|c: char| c == ',' || c.is_whitespace())
                .filter(|s| !s.is_empty())
                .map(|s| {
                    let s = s.trim_end_matches('/');
                    s.parse::<u64>()
                        .map(|n| n.to_string())
                        .map_err(|_| bad(format!("{s:?} is not a sequence id")))
                })
                .collect()
        };
        let (train, test) = (ids(train)?, ids(test)?);
        if train.is_empty() || test.is_empty() {
            return Err(bad("a fold needs training and held-out sequences".into()));
        }
        if let Some(both) = test.iter().find(|t| train.contains(t)) {
            return Err(bad(format!("sequence {both} is both a training and a held-out sequence")));
        }
        folds.push(Fold { name: line.to_string(), train, test });
    }
    if folds.is_empty() {
        return Err(Error::parse(path, 1, "no folds in the file"));
    }
    Ok(folds)
}

pub fn read_folds(path: &Path) -> Result<Vec<Fold>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    parse_folds(&text, path)
}

/// How to tune and resample.
#[derive(Clone, Debug)]
pub struct Options {
    /// Each fold is tuned exactly as `rotorcast tune` tunes (the same stages, rounds and
    /// objective by default), so the held-out figures are those of tune's own configuration.
    pub tuning: tune::Settings,
    /// Windows per bootstrap block.
    pub block: usize,
    pub resamples: usize,
    pub seed: u64,
}

/// One method's held-out figures, in the order ADE 0.4, ADE 0.8, FDE 0.4, FDE 0.8.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodFigures {
    pub method: Method,
    pub windows: [usize; 2],
    pub figures: [Interval; 4],
    /// `(m − linear)/linear`, fraction.
    pub vs_linear: Option<[Interval; 4]>,
    /// `m − counterpart` in pixels, for RPM-informed methods.
    pub vs_counterpart: Option<(Method, [Interval; 4])>,
}

/// Figures of one set of held-out windows (a fold, or all folds pooled).
#[derive(Clone, Debug, PartialEq)]
pub struct Figures {
    pub methods: Vec<MethodFigures>,
    /// Methods that could not run on some held-out sequence, with the reason.
    pub unavailable: Vec<(Method, String)>,
    pub blocks: [usize; 2],
}

#[derive(Clone, Debug)]
pub struct FoldResult {
    pub fold: Fold,
    pub tuned: tune::Tuned,
    pub figures: Figures,
}

#[derive(Clone, Debug)]
pub struct Crossval {
    pub folds: Vec<FoldResult>,
    pub pooled: Figures,
}

/// Tune on one fold's training inputs only. Kept separate so that what tuning sees is exactly
/// its argument.
pub fn tune_fold(
    train: &[SequenceInput],
    start: TrackConfig,
    settings: &tune::Settings,
    log: impl FnMut(&TuneEvent),
) -> tune::Tuned {
    tune::run(train, start, settings, log)
}

/// Run every fold. `inputs` must hold every sequence the folds name.
pub fn run(
    inputs: &[SequenceInput],
    folds: &[Fold],
    methods: &[Method],
    start: TrackConfig,
    opts: &Options,
    mut log: impl FnMut(&str, &TuneEvent),
) -> Result<Crossval> {
    let find = |id: &String| {
        inputs.iter().find(|s| &s.id == id).ok_or_else(|| {
            Error::Usage(format!("fold names sequence {id}, which is not in the dataset"))
        })
    };
    let methods = with_references(methods);
    let mut out = Vec::new();
    let mut pooled: Vec<SequenceResult> = Vec::new();
    for fold in folds {
        let train: Vec<SequenceInput> =
            fold.train.iter().map(|id| find(id).cloned()).collect::<Result<_>>()?;
        let tuned = tune_fold(&train, start, &opts.tuning, |e| log(&fold.name, e));
        let results: Vec<SequenceResult> = fold
            .test
            .iter()
            .map(|id| score_sequence(find(id)?, &methods, &tuned.config))
            .collect::<Result<_>>()?;
        let figures = block_bootstrap(&results, &methods, opts)?;
        pooled.extend(results);
        out.push(FoldResult { fold: fold.clone(), tuned, figures });
    }
    let pooled = block_bootstrap(&pooled, &methods, opts)?;
    Ok(Crossval { folds: out, pooled })
}

/// `methods` plus `linear` and each RPM-informed method's counterpart (the references).
pub fn with_references(methods: &[Method]) -> Vec<Method> {
    let mut v = vec![Method::Linear];
    for &m in methods {
        for x in [m.rpm_free_counterpart(), Some(m)].into_iter().flatten() {
            if !v.contains(&x) {
                v.push(x);
            }
        }
    }
    v
}

/// Per horizon: blocks of consecutive windows and, per method, the block sums of ADE and FDE.
struct Blocks {
    windows: Vec<usize>,
    /// `sums[m][b] = (Σ ADE, Σ FDE)` of method m over block b.
    sums: Vec<Vec<(f64, f64)>>,
}

fn blocks(
    results: &[SequenceResult],
    methods: &[Method],
    hi: usize,
    block: usize,
) -> Result<Blocks> {
    let mut windows = Vec::new();
    let mut sums: Vec<Vec<(f64, f64)>> = vec![Vec::new(); methods.len()];
    for r in results {
        let per: Vec<_> = methods
            .iter()
            .map(|&m| r.scores(m, hi))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| {
                Error::Runtime(format!("internal: a method is unavailable on sequence {}", r.id))
            })?;
        let keys = &per[0].windows;
        if per.iter().any(|h| {
            h.windows.len() != keys.len()
                || h.windows.iter().zip(keys).any(|(a, b)| (a.track, a.k) != (b.track, b.k))
        }) {
            return Err(Error::Runtime(format!(
                "internal: methods were scored on different windows of sequence {}",
                r.id
            )));
        }
        // Cut where the track changes, k is not consecutive (segment gap), or the block is full.
        let mut start = 0;
        for i in 1..=keys.len() {
            let cut = i == keys.len()
                || keys[i].track != keys[i - 1].track
                || keys[i].k != keys[i - 1].k + 1
                || i - start >= block;
            if cut {
                windows.push(i - start);
                for (m, h) in per.iter().enumerate() {
                    let w = &h.windows[start..i];
                    sums[m].push((w.iter().map(|w| w.ade).sum(), w.iter().map(|w| w.fde).sum()));
                }
                start = i;
            }
        }
    }
    Ok(Blocks { windows, sums })
}

/// A statistic of every method's (ADE, FDE) means.
type Stat<'a> = &'a dyn Fn(&[(f64, f64)]) -> f64;

/// Means (ADE, FDE) of every method over a multiset of blocks.
fn means(b: &Blocks, idx: impl Iterator<Item = usize> + Clone) -> Vec<(f64, f64)> {
    let n: usize = idx.clone().map(|i| b.windows[i]).sum();
    b.sums
        .iter()
        .map(|s| {
            let (a, f) = idx.clone().fold((0.0, 0.0), |(a, f), i| (a + s[i].0, f + s[i].1));
            (a / n as f64, f / n as f64)
        })
        .collect()
}

/// The figures of `methods` over `results` (methods unavailable on any of them are listed, not
/// scored) with paired block-bootstrap intervals.
pub fn block_bootstrap(
    results: &[SequenceResult],
    methods: &[Method],
    opts: &Options,
) -> Result<Figures> {
    let mut unavailable = Vec::new();
    let scored: Vec<Method> = methods
        .iter()
        .copied()
        .filter(|&m| {
            let why = results.iter().find_map(|r| match r.outcome(m) {
                Some(crate::eval::Outcome::Unavailable(u)) => Some(u.to_string()),
                None => Some("not run".into()),
                _ => None,
            });
            why.map(|w| unavailable.push((m, w))).is_none()
        })
        .collect();
    if scored.is_empty() {
        return Ok(Figures { methods: Vec::new(), unavailable, blocks: [0, 0] });
    }
    let mut per_h = Vec::new();
    for hi in 0..HORIZONS.len() {
        per_h.push(blocks(results, &scored, hi, opts.block.max(1))?);
    }
    // estimates[h] and draws[h][resample] of every method's (ADE, FDE).
    let mut rng = SplitMix64::new(opts.seed);
    let mut est = Vec::new();
    let mut draws: Vec<Vec<Vec<(f64, f64)>>> = Vec::new();
    for b in &per_h {
        let nb = b.windows.len();
        est.push(if nb == 0 { vec![(f64::NAN, f64::NAN); scored.len()] } else { means(b, 0..nb) });
        let mut d = Vec::with_capacity(opts.resamples);
        if nb > 0 {
            for _ in 0..opts.resamples {
                let idx: Vec<usize> = (0..nb).map(|_| rng.below(nb)).collect();
                d.push(means(b, idx.iter().copied()));
            }
        }
        draws.push(d);
    }
    // Figure f ∈ 0..4 → (horizon, metric): ADE 0.4, ADE 0.8, FDE 0.4, FDE 0.8.
    let pick = |f: usize, v: &[(f64, f64)], m: usize| if f < 2 { v[m].0 } else { v[m].1 };
    let interval = |f: usize, stat: Stat| {
        let h = f % 2;
        let mut v: Vec<f64> = draws[h].iter().map(|d| stat(d)).filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        Interval::from_draws(stat(&est[h]), &v, per_h[h].windows.len())
    };
    let pos = |m: Method| scored.iter().position(|x| *x == m);
    let lin = pos(Method::Linear);
    let methods = scored
        .iter()
        .enumerate()
        .map(|(mi, &m)| {
            let figures = std::array::from_fn(|f| interval(f, &|v| pick(f, v, mi)));
            let vs_linear = lin.filter(|&l| l != mi).map(|l| {
                std::array::from_fn(|f| interval(f, &|v| pick(f, v, mi) / pick(f, v, l) - 1.0))
            });
            let vs_counterpart =
                m.rpm_free_counterpart().and_then(|c| Some((c, pos(c)?))).map(|(c, ci)| {
                    (c, std::array::from_fn(|f| interval(f, &|v| pick(f, v, mi) - pick(f, v, ci))))
                });
            MethodFigures {
                method: m,
                windows: [per_h[0].windows.iter().sum(), per_h[1].windows.iter().sum()],
                figures,
                vs_linear,
                vs_counterpart,
            }
        })
        .collect();
    Ok(Figures { methods, unavailable, blocks: [per_h[0].windows.len(), per_h[1].windows.len()] })
}
