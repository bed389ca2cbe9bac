//! Per-rotor split (beyond the paper): the propeller pixels of one job are split into `k`
//! rotors by k-means on pixel coordinates, so each rotor gets its own histogram and RPM.
//!
//! Deterministic: the centres start at farthest points (the pixel farthest from the pixels'
//! mean, then each time the pixel farthest from its nearest centre, ties to the lowest index),
//! Lloyd iterations run until no label changes (at most `MAX_ITER`), ties go to the lower rotor
//! index, and a rotor that ends with no pixel is dropped. Fewer distinct propeller pixels than
//! `k` give fewer rotors. Rotors are numbered in the order their centres were chosen.

/// Label of a pixel that is no propeller pixel.
pub const NONE: u8 = u8::MAX;
const MAX_ITER: usize = 32;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct RotorSplit {
    /// Per local pixel: rotor index, or [`NONE`].
    pub labels: Vec<u8>,
    /// Rotor centres in local pixel coordinates (pixel centres at +0.5).
    pub centres: Vec<(f64, f64)>,
    /// Propeller pixels per rotor.
    pub sizes: Vec<u32>,
}

/// Split the pixels where `is_propeller(map value)` holds into at most `k` (≤ 254) rotors.
pub fn split_rotors(
    map: &[u32],
    width: u32,
    k: u32,
    is_propeller: impl Fn(u32) -> bool,
) -> RotorSplit {
    let k = k.clamp(1, 254) as usize;
    let w = width.max(1) as usize;
    let pts: Vec<(usize, f64, f64)> = map
        .iter()
        .enumerate()
        .filter(|(_, &f)| is_propeller(f))
        .map(|(i, _)| (i, (i % w) as f64 + 0.5, (i / w) as f64 + 0.5))
        .collect();
    let mut labels = vec![NONE; map.len()];
    if pts.is_empty() {
        return RotorSplit { labels, ..Default::default() };
    }
    // Farthest-point start: the pixel farthest from the mean, then repeatedly the pixel
    // farthest from its nearest centre (ties: the lowest pixel index).
    let n = pts.len() as f64;
    let mean = pts.iter().fold((0.0, 0.0), |m, &(_, x, y)| (m.0 + x / n, m.1 + y / n));
    let d2 = |a: (f64, f64), x: f64, y: f64| (x - a.0).powi(2) + (y - a.1).powi(2);
    let mut nearest: Vec<f64> = pts.iter().map(|&(_, x, y)| d2(mean, x, y)).collect();
    let mut centres: Vec<(f64, f64)> = Vec::with_capacity(k);
    while centres.len() < k {
        let (j, &dj) =
            nearest
                .iter()
                .enumerate()
                .fold((0, &-1.0), |best, (j, d)| if *d > *best.1 { (j, d) } else { best });
        if dj <= 0.0 && !centres.is_empty() {
            break; // fewer distinct pixels than rotors
        }
        let c = (pts[j].1, pts[j].2);
        centres.push(c);
        for (nd, &(_, x, y)) in nearest.iter_mut().zip(&pts) {
            *nd = nd.min(d2(c, x, y));
        }
        if centres.len() == 1 {
            nearest = pts.iter().map(|&(_, x, y)| d2(c, x, y)).collect();
        }
    }
    let k = centres.len();
    let mut assign = vec![usize::MAX; pts.len()];
    for _ in 0..MAX_ITER {
        let mut changed = false;
        for (a, &(_, x, y)) in assign.iter_mut().zip(&pts) {
            let mut best = 0;
            let mut best_d = f64::MAX;
            for (c, &(cx, cy)) in centres.iter().enumerate() {
                let d = (x - cx).powi(2) + (y - cy).powi(2);
                if d < best_d {
                    (best, best_d) = (c, d);
                }
            }
            changed |= *a != best;
            *a = best;
        }
        let mut sum = vec![(0.0, 0.0, 0usize); k];
        for (&a, &(_, x, y)) in assign.iter().zip(&pts) {
            sum[a] = (sum[a].0 + x, sum[a].1 + y, sum[a].2 + 1);
        }
        for (c, s) in centres.iter_mut().zip(&sum) {
            if s.2 > 0 {
                *c = (s.0 / s.2 as f64, s.1 / s.2 as f64);
            }
        }
        if !changed {
            break;
        }
    }
    // Drop empty rotors, renumbering the rest in order.
    let mut sizes = vec![0u32; k];
    for &a in &assign {
        sizes[a] += 1;
    }
    let mut renumber = vec![NONE; k];
    let mut out = RotorSplit::default();
    for c in 0..k {
        if sizes[c] > 0 {
            renumber[c] = out.centres.len() as u8;
            out.centres.push(centres[c]);
            out.sizes.push(sizes[c]);
        }
    }
    for (&a, &(i, _, _)) in assign.iter().zip(&pts) {
        labels[i] = renumber[a];
    }
    out.labels = labels;
    out
}
