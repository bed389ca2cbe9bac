//! Stage 2, candidate pixels: steady, recent periods in the propeller band, not hot.
//!
//! At frame `k` (time `t_k`), every pixel of the active tiles (ascending tile index, row-major
//! inside a tile) with window statistics `n` periods, `s` steady, `Σ` µs and age `a = t_k − hit`
//! (wrapping `u32`) is a candidate when, in `u32` arithmetic:
//!
//! 1. `n ≥ min_periods`;
//! 2. `s · 1000 ≥ steady_permille · n` (steady fraction);
//! 3. `a ≤ ⌊Σ / n⌋ · recent_permille / 1000` (the last period ended within `recent_periods`
//!    mean periods: the disc covers the pixel now);
//! 4. hot-pixel rejection: `N · 1000 ≥ share_permille · n`, with `N` the sum of the 8
//!    neighbours' window period counts (neighbours off the sensor count 0). A hot pixel fires
//!    alone; a rotor pixel's neighbours are rotor pixels. Isolated speckle that passes this in
//!    pairs falls to the disc's minimum size (stage 4).
//!
//! Every period in `Σ` is in band, so the mean `Σ / n` is too. Bounds: `n, s ≤ 65 535`,
//! `steady_permille ≤ 1000`, `share_permille ≤ 8000`, `N ≤ 8 · 65 535` and `⌊Σ/n⌋ ≤ 65 535`,
//! `recent_permille ≤ 50 000`: every product is below 2³².

use super::config::DetectConfig;
use super::freq_map::{FrequencyMap, WindowStats};

/// One candidate pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Candidate {
    pub x: u32,
    pub y: u32,
    pub stats: WindowStats,
    /// `t_k − hit`, µs: the time since its last period ended (its blade phase, stage 3).
    pub age: u32,
}

/// The integer thresholds of the candidate test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CandidateParams {
    pub min_periods: u32,
    pub steady_permille: u32,
    pub recent_permille: u32,
    pub share_permille: u32,
}

impl CandidateParams {
    pub fn new(cfg: &DetectConfig) -> Self {
        let permille = |v: f64, hi: f64| (v * 1000.0).round().clamp(0.0, hi) as u32;
        CandidateParams {
            min_periods: cfg.min_periods,
            steady_permille: permille(cfg.min_steady_fraction, 1000.0),
            recent_permille: permille(cfg.recent_periods, 50_000.0),
            share_permille: permille(cfg.hot_neighbour_share, 8000.0),
        }
    }
}

/// Tests 1–2 for one pixel: enough periods, enough of them steady.
#[inline]
pub fn is_steady(w: &WindowStats, p: &CandidateParams) -> bool {
    w.periods >= p.min_periods.max(1) && w.steady * 1000 >= p.steady_permille * w.periods
}

/// Tests 1–3 for one pixel (test 4 needs the neighbours).
#[inline]
pub fn is_steady_and_recent(w: &WindowStats, age: u32, p: &CandidateParams) -> bool {
    is_steady(w, p) && age <= (w.sum / w.periods) * p.recent_permille / 1000
}

/// Counters of one frame's candidate search.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CandidateCounts {
    pub active_tiles: usize,
    /// Pixels that passed tests 1–3.
    pub steady: usize,
    /// Of those, rejected as hot (test 4).
    pub hot: usize,
}

/// The candidates of frame time `t_k` (µs, the same time base as the events), in tile order.
pub fn find(
    map: &FrequencyMap,
    t_k: i64,
    p: &CandidateParams,
    out: &mut Vec<Candidate>,
) -> CandidateCounts {
    out.clear();
    let g = map.geometry();
    let now = t_k as u32;
    let tiles = map.active_tiles();
    let mut counts = CandidateCounts { active_tiles: tiles.len(), ..CandidateCounts::default() };
    for tile in tiles {
        let (x0, y0, x1, y1) = map.tile_rect(tile);
        for y in y0..y1 {
            for x in x0..x1 {
                let idx = map.index(x, y);
                let w = map.window_stats(idx);
                if w.periods == 0 {
                    continue;
                }
                let age = now.wrapping_sub(map.pixel(idx).hit);
                if !is_steady_and_recent(&w, age, p) {
                    continue;
                }
                counts.steady += 1;
                let mut nbr = 0u32;
                for dy in -1i32..=1 {
                    for dx in -1i32..=1 {
                        let (nx, ny) = (x as i32 + dx, y as i32 + dy);
                        if (dx, dy) == (0, 0)
                            || nx < 0
                            || ny < 0
                            || nx >= g.width as i32
                            || ny >= g.height as i32
                        {
                            continue;
                        }
                        nbr += map.window_stats(map.index(nx as u32, ny as u32)).periods;
                    }
                }
                if nbr * 1000 < p.share_permille * w.periods {
                    counts.hot += 1;
                    continue;
                }
                out.push(Candidate { x, y, stats: w, age });
            }
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Geometry;

    fn p() -> CandidateParams {
        CandidateParams::new(&DetectConfig::default())
    }

    #[test]
    fn each_test_rejects_what_it_should() {
        let p = p();
        assert_eq!(
            (p.min_periods, p.steady_permille, p.recent_permille, p.share_permille),
            (2, 500, 3000, 500)
        );
        let w = WindowStats { periods: 4, steady: 2, sum: 8000 };
        assert!(is_steady_and_recent(&w, 6000, &p));
        // Too old: more than 3 mean periods (2000 µs) ago.
        assert!(!is_steady_and_recent(&w, 6001, &p));
        // Too few steady pairs, too few periods.
        assert!(!is_steady_and_recent(&WindowStats { steady: 1, ..w }, 0, &p));
        assert!(!is_steady_and_recent(&WindowStats { periods: 1, steady: 1, sum: 2000 }, 0, &p));
        assert!(is_steady_and_recent(&WindowStats { periods: 2, steady: 1, sum: 4000 }, 0, &p));
    }

    /// A steady pixel of 2 ms period at (x, y), events from `t0`.
    fn feed_steady(m: &mut FrequencyMap, x: u16, y: u16, t0: i64) {
        let mut t = Vec::new();
        let mut pol = Vec::new();
        for i in 0..10 {
            t.extend([t0 + 2000 * i, t0 + 2000 * i + 1000]);
            pol.extend([1u8, 0]);
        }
        let n = t.len();
        m.accumulate(&t, &vec![x; n], &vec![y; n], &pol);
    }

    #[test]
    fn a_lone_steady_pixel_is_hot_and_a_patch_is_not() {
        let g = Geometry { width: 64, height: 32 };
        let mut m = FrequencyMap::new(g, &DetectConfig::default());
        feed_steady(&mut m, 5, 5, 0);
        for (x, y) in [(40, 10), (41, 10), (40, 11), (41, 11)] {
            feed_steady(&mut m, x, y, 0);
        }
        let mut out = Vec::new();
        let c = find(&m, 19_000, &p(), &mut out);
        assert_eq!((c.steady, c.hot), (5, 1));
        let xy: Vec<(u32, u32)> = out.iter().map(|c| (c.x, c.y)).collect();
        assert_eq!(xy, vec![(40, 10), (41, 10), (40, 11), (41, 11)]);
        // 9 periods of 2000 µs, 8 steady; the last ended at 18 000.
        assert_eq!(out[0].stats, WindowStats { periods: 9, steady: 8, sum: 18000 });
        assert_eq!(out[0].age, 1000);
        // Long after, nothing is recent any more.
        assert!(find(&m, 40_000, &p(), &mut out).steady == 0 && out.is_empty());
    }
}
