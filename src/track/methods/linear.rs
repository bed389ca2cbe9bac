//! The paper's "average of four previous poses": `v = (p_k − p_{k−4}) / (4Δt)`, no filtering.

use crate::track::motion::Motion;
use crate::track::DT_S;

pub fn run_linear(c: &[[f64; 2]]) -> Vec<Option<Motion>> {
    (0..c.len())
        .map(|i| {
            (i >= 4).then(|| Motion {
                p: c[i],
                v: [(c[i][0] - c[i - 4][0]) / (4.0 * DT_S), (c[i][1] - c[i - 4][1]) / (4.0 * DT_S)],
                a: [0.0; 2],
                decay: 0.0,
            })
        })
        .collect()
}
