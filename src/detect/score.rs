//! Scoring detections against annotations, frame by frame.
//!
//! Frames scored: every frame index `k ≥ from_k` that has a ground-truth or a detected box. In
//! each frame, boxes are matched one to one, greedily by IoU descending (ties: lower
//! ground-truth track id, then lower detection id), pairs with IoU ≥ the threshold only. At
//! each threshold: true positives (matches), false positives (unmatched detections), false
//! negatives (unmatched ground truth), precision `TP/(TP+FP)`, recall `TP/(TP+FN)`, F1
//! `2TP/(2TP+FP+FN)`, the mean IoU of the matches, and ID switches: for each ground-truth
//! track, the number of times its matched detection id differs from the id of its previous
//! match (frames without a match in between do not reset it). Ratios without data are `None`.
//! Pooled figures sum the counts of sequences and recompute the ratios.

use crate::fred::annotations::{Annotations, BBox};
use std::collections::BTreeMap;

/// The IoU thresholds reported.
pub const THRESHOLDS: [f64; 2] = [0.5, 0.3];

/// IoU of two annotation boxes (areas of `[x1, x2) × [y1, y2)`; 0 when the union is empty).
pub fn iou(a: &BBox, b: &BBox) -> f64 {
    let ix = (a.x2.min(b.x2) - a.x1.max(b.x1)).max(0.0);
    let iy = (a.y2.min(b.y2) - a.y1.max(b.y1)).max(0.0);
    let inter = ix * iy;
    let union = (a.x2 - a.x1) * (a.y2 - a.y1) + (b.x2 - b.x1) * (b.y2 - b.y1) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Counts and ratios at one IoU threshold.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ThresholdScore {
    pub iou: f64,
    pub tp: u64,
    pub fp: u64,
    #[serde(rename = "fn")]
    pub fn_: u64,
    pub precision: Option<f64>,
    pub recall: Option<f64>,
    pub f1: Option<f64>,
    pub mean_iou: Option<f64>,
    /// Σ IoU of the matches (for pooling the mean).
    #[serde(skip)]
    pub iou_sum: f64,
    pub id_switches: u64,
    /// The most ID switches of any one ground-truth track.
    pub max_id_switches_per_track: u64,
}

impl ThresholdScore {
    fn finish(&mut self) {
        let ratio = |a: u64, b: u64| (b > 0).then(|| a as f64 / b as f64);
        self.precision = ratio(self.tp, self.tp + self.fp);
        self.recall = ratio(self.tp, self.tp + self.fn_);
        self.f1 = ratio(2 * self.tp, 2 * self.tp + self.fp + self.fn_);
        self.mean_iou = (self.tp > 0).then(|| self.iou_sum / self.tp as f64);
    }
}

/// The score of one sequence, or pooled over several.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Score {
    pub frames: u64,
    pub gt_boxes: u64,
    pub detected_boxes: u64,
    pub gt_tracks: u64,
    pub detected_tracks: u64,
    /// One entry per [`THRESHOLDS`] value, in that order.
    pub thresholds: Vec<ThresholdScore>,
}

impl Score {
    /// The entry for threshold `iou` (exactly one of [`THRESHOLDS`]).
    pub fn at(&self, iou: f64) -> Option<&ThresholdScore> {
        self.thresholds.iter().find(|t| t.iou == iou)
    }

    /// Sum the counts of several scores and recompute the ratios.
    pub fn pool<'a>(scores: impl IntoIterator<Item = &'a Score>) -> Score {
        let mut p = Score {
            thresholds: THRESHOLDS
                .iter()
                .map(|&iou| ThresholdScore { iou, ..Default::default() })
                .collect(),
            ..Default::default()
        };
        for s in scores {
            p.frames += s.frames;
            p.gt_boxes += s.gt_boxes;
            p.detected_boxes += s.detected_boxes;
            p.gt_tracks += s.gt_tracks;
            p.detected_tracks += s.detected_tracks;
            for (a, b) in p.thresholds.iter_mut().zip(&s.thresholds) {
                a.tp += b.tp;
                a.fp += b.fp;
                a.fn_ += b.fn_;
                a.iou_sum += b.iou_sum;
                a.id_switches += b.id_switches;
                a.max_id_switches_per_track =
                    a.max_id_switches_per_track.max(b.max_id_switches_per_track);
            }
        }
        for t in &mut p.thresholds {
            t.finish();
        }
        p
    }
}

/// Boxes per frame: `k → [(id, box)]`, ids ascending.
fn by_frame(a: &Annotations, from_k: i64) -> BTreeMap<i64, Vec<(u32, BBox)>> {
    let mut m: BTreeMap<i64, Vec<(u32, BBox)>> = BTreeMap::new();
    for t in &a.tracks {
        for f in t.frames.iter().filter(|f| f.k >= from_k) {
            m.entry(f.k).or_default().push((t.id, f.bbox));
        }
    }
    m
}

/// Greedy one-to-one matching of one frame at IoU ≥ `thr`: `(gt index, det index, IoU)`.
pub fn match_frame(gt: &[(u32, BBox)], det: &[(u32, BBox)], thr: f64) -> Vec<(usize, usize, f64)> {
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, g) in gt.iter().enumerate() {
        for (j, d) in det.iter().enumerate() {
            let v = iou(&g.1, &d.1);
            if v >= thr && v > 0.0 {
                pairs.push((v, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| {
        b.0.total_cmp(&a.0).then(gt[a.1].0.cmp(&gt[b.1].0)).then(det[a.2].0.cmp(&det[b.2].0))
    });
    let (mut gu, mut du) = (vec![false; gt.len()], vec![false; det.len()]);
    let mut out = Vec::new();
    for (v, i, j) in pairs {
        if !gu[i] && !du[j] {
            gu[i] = true;
            du[j] = true;
            out.push((i, j, v));
        }
    }
    out
}

/// Score `detections` against `truth` over the frames `k ≥ from_k`.
pub fn score(truth: &Annotations, detections: &Annotations, from_k: i64) -> Score {
    let gt = by_frame(truth, from_k);
    let det = by_frame(detections, from_k);
    let frames: std::collections::BTreeSet<i64> = gt.keys().chain(det.keys()).copied().collect();
    let mut s = Score {
        frames: frames.len() as u64,
        gt_boxes: gt.values().map(|v| v.len() as u64).sum(),
        detected_boxes: det.values().map(|v| v.len() as u64).sum(),
        gt_tracks: truth.tracks.iter().filter(|t| t.frames.iter().any(|f| f.k >= from_k)).count()
            as u64,
        detected_tracks: detections
            .tracks
            .iter()
            .filter(|t| t.frames.iter().any(|f| f.k >= from_k))
            .count() as u64,
        thresholds: Vec::new(),
    };
    let empty = Vec::new();
    for &thr in &THRESHOLDS {
        let mut ts = ThresholdScore { iou: thr, ..Default::default() };
        // Per ground-truth track: the id of its last match and its switches.
        let mut last: BTreeMap<u32, (u32, u64)> = BTreeMap::new();
        for k in &frames {
            let g = gt.get(k).unwrap_or(&empty);
            let d = det.get(k).unwrap_or(&empty);
            let m = match_frame(g, d, thr);
            ts.tp += m.len() as u64;
            ts.fp += (d.len() - m.len()) as u64;
            ts.fn_ += (g.len() - m.len()) as u64;
            for &(i, j, v) in &m {
                ts.iou_sum += v;
                let (gid, did) = (g[i].0, d[j].0);
                match last.get_mut(&gid) {
                    Some((prev, n)) => {
                        if *prev != did {
                            *n += 1;
                            *prev = did;
                        }
                    }
                    None => {
                        last.insert(gid, (did, 0));
                    }
                }
            }
        }
        ts.id_switches = last.values().map(|v| v.1).sum();
        ts.max_id_switches_per_track = last.values().map(|v| v.1).max().unwrap_or(0);
        ts.finish();
        s.thresholds.push(ts);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fred::annotations::{parse, ParseOptions};

    fn ann(text: &str) -> Annotations {
        parse(text, std::path::Path::new("t.txt"), ParseOptions::default()).unwrap()
    }

    fn bb(x1: f64, y1: f64, x2: f64, y2: f64) -> BBox {
        BBox { x1, y1, x2, y2 }
    }

    #[test]
    fn iou_of_hand_made_boxes() {
        let a = bb(0.0, 0.0, 10.0, 10.0);
        assert_eq!(iou(&a, &a), 1.0);
        assert_eq!(iou(&a, &bb(5.0, 0.0, 15.0, 10.0)), 1.0 / 3.0);
        assert_eq!(iou(&a, &bb(0.0, 0.0, 10.0, 5.0)), 0.5);
        assert_eq!(iou(&a, &bb(10.0, 0.0, 20.0, 10.0)), 0.0);
        assert_eq!(iou(&bb(1.0, 1.0, 1.0, 1.0), &bb(1.0, 1.0, 1.0, 1.0)), 0.0);
    }

    #[test]
    fn greedy_matching_takes_the_best_pair_first() {
        // Ground truth A at 0..10, B at 8..18; one detection at 6..16 overlaps B more (8/12 vs 4/16).
        let gt = [(1, bb(0.0, 0.0, 10.0, 10.0)), (2, bb(8.0, 0.0, 18.0, 10.0))];
        let det = [(7, bb(6.0, 0.0, 16.0, 10.0))];
        assert_eq!(match_frame(&gt, &det, 0.3), vec![(1, 0, 8.0 / 12.0)]);
        // At 0.7 nothing qualifies.
        assert!(match_frame(&gt, &det, 0.7).is_empty());
    }

    #[test]
    fn counts_ratios_and_id_switches_are_exact() {
        // Frames 0–3 of one ground-truth track (10×10 at x = 0).
        let truth = ann("0.0: 0, 0, 10, 10, 1\n0.033333: 0, 0, 10, 10, 1\n0.066666: 0, 0, 10, 10, 1\n0.099999: 0, 0, 10, 10, 1\n");
        // Frame 0: exact (id 5). Frame 1: IoU 1/3 (id 5). Frame 2: exact but id 6 (a switch),
        // plus a false positive far away. Frame 3: missed. Frame 4: a detection, no truth.
        let dets = ann(
            "0.0: 0, 0, 10, 10, 5\n0.033333: 5, 0, 15, 10, 5\n0.066666: 0, 0, 10, 10, 6\n0.066666: 100, 100, 110, 110, 7\n0.133332: 0, 0, 10, 10, 6\n",
        );
        let s = score(&truth, &dets, 0);
        assert_eq!(
            (s.frames, s.gt_boxes, s.detected_boxes, s.gt_tracks, s.detected_tracks),
            (5, 4, 5, 1, 3)
        );
        let a = s.at(0.5).unwrap();
        assert_eq!((a.tp, a.fp, a.fn_, a.id_switches), (2, 3, 2, 1));
        assert_eq!(
            (a.precision, a.recall, a.f1, a.mean_iou),
            (Some(0.4), Some(0.5), Some(4.0 / 9.0), Some(1.0))
        );
        let b = s.at(0.3).unwrap();
        assert_eq!((b.tp, b.fp, b.fn_, b.id_switches), (3, 2, 1, 1));
        assert_eq!(b.f1, Some(6.0 / 9.0));
        assert_eq!(b.mean_iou, Some((1.0 + 1.0 / 3.0 + 1.0) / 3.0));
        // From frame 2 on: frames 2, 3, 4; no switch (the first match there is id 6).
        let s2 = score(&truth, &dets, 2);
        let a2 = s2.at(0.5).unwrap();
        assert_eq!((s2.frames, a2.tp, a2.fp, a2.fn_, a2.id_switches), (3, 1, 2, 1, 0));
        // Pooling two copies doubles the counts and keeps the ratios.
        let p = Score::pool([&s, &s]);
        let pa = p.at(0.5).unwrap();
        assert_eq!(
            (p.frames, pa.tp, pa.fp, pa.fn_, pa.id_switches, pa.max_id_switches_per_track),
            (10, 4, 6, 4, 2, 1)
        );
        assert_eq!((pa.f1, pa.mean_iou), (Some(4.0 / 9.0), Some(1.0)));
        // Nothing at all: no ratios.
        let e = score(&Annotations::default(), &Annotations::default(), 0);
        assert_eq!((e.frames, e.at(0.5).unwrap().f1), (0, None));
    }
}
