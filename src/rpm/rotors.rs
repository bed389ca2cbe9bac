//! Per-rotor split (beyond the paper): the propeller pixels of one job are split into `k`
//! rotors by k-means on pixel coordinates, so each rotor gets its own histogram and RPM.
//!
//! Deterministic: the centres start on a `cols × rows` grid over the propeller pixels' bounding
//! box (for k = 4 the box's quadrant centres, where a quadcopter's rotors sit), Lloyd iterations
//! run until no label changes (at most `MAX_ITER`), ties go to the lower rotor index, and a
//! rotor that ends with no pixel is dropped. Fewer propeller pixels than `k` gives fewer rotors.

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
pub fn split_rotors(map: &[u32], width: u32, k: u32, is_propeller: impl Fn(u32) -> bool) -> RotorSplit {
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
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for &(_, x, y) in &pts {
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
    }
    let cols = (k as f64).sqrt().ceil() as usize;
    let rows = k.div_ceil(cols);
    let mut centres: Vec<(f64, f64)> = (0..k)
        .map(|c| {
            let (cx, cy) = ((c % cols) as f64 + 0.5, (c / cols) as f64 + 0.5);
            (x0 + (x1 - x0) * cx / cols as f64, y0 + (y1 - y0) * cy / rows as f64)
        })
        .collect();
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
