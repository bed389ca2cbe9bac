//! Stage 5, tracking: drone boxes associated across frames, with births and deaths by
//! hysteresis.
//!
//! Each track keeps its last box, the frame it was seen and a velocity (box-centre step per
//! frame, an exponential average with weight `velocity_gain` per new step). At frame `k` its
//! predicted box is the last box moved by `velocity · (k − last seen)`. A (track, detection)
//! pair is admissible when the IoU of the predicted and detected boxes is at least `iou_gate`
//! or the centres are within `centre_gate` times the predicted box's longer side. Admissible
//! pairs are assigned greedily: highest IoU first, then nearest centre, then lowest track and
//! detection index (so the result is fixed for given inputs).
//!
//! A detection without a track starts a tentative one. A tentative track becomes confirmed
//! (takes the next id, from 1) at `birth_hits` consecutive matched frames, and its tentative
//! frames are reported then too; a tentative track that misses a frame is dropped. A confirmed
//! track that goes `death_misses` frames without a match ends. Only matched frames are reported:
//! a missed frame has no box.

use super::cluster::PixelBox;
use super::config::TrackerConfig;

/// A reported box: frame, track id, box (whole pixels) and the drone's blade-pass frequency.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TrackedBox {
    pub k: i64,
    pub id: u32,
    pub bbox: PixelBox,
    pub frequency_hz: f64,
}

/// One detection handed to the tracker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    pub bbox: PixelBox,
    pub frequency_hz: f64,
}

#[derive(Clone, Debug)]
struct Track {
    id: Option<u32>,
    bbox: PixelBox,
    last_k: i64,
    vel: (f64, f64),
    hits: u32,
    misses: u32,
    /// Matched frames while tentative, reported at confirmation.
    pending: Vec<(i64, Detection)>,
}

/// IoU of two boxes in whole pixels (`[x1, x2) × [y1, y2)`; 0 for two empty boxes).
pub fn iou(a: &PixelBox, b: &PixelBox) -> f64 {
    let ix = a.x2.min(b.x2).saturating_sub(a.x1.max(b.x1)) as f64;
    let iy = a.y2.min(b.y2).saturating_sub(a.y1.max(b.y1)) as f64;
    let inter = ix * iy;
    let area = |r: &PixelBox| (r.x2 - r.x1) as f64 * (r.y2 - r.y1) as f64;
    let union = area(a) + area(b) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Predicted box as floats (x1, y1, x2, y2).
type FBox = (f64, f64, f64, f64);

fn fiou(a: FBox, b: &PixelBox) -> f64 {
    let (bx1, by1, bx2, by2) = (b.x1 as f64, b.y1 as f64, b.x2 as f64, b.y2 as f64);
    let ix = (a.2.min(bx2) - a.0.max(bx1)).max(0.0);
    let iy = (a.3.min(by2) - a.1.max(by1)).max(0.0);
    let inter = ix * iy;
    let union = (a.2 - a.0) * (a.3 - a.1) + (bx2 - bx1) * (by2 - by1) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

fn centre(b: &PixelBox) -> (f64, f64) {
    ((b.x1 + b.x2) as f64 / 2.0, (b.y1 + b.y2) as f64 / 2.0)
}

pub struct Tracker {
    cfg: TrackerConfig,
    tracks: Vec<Track>,
    next_id: u32,
    /// Tracks confirmed so far.
    pub confirmed: u32,
}

impl Tracker {
    pub fn new(cfg: &TrackerConfig) -> Self {
        Tracker { cfg: cfg.clone(), tracks: Vec::new(), next_id: 1, confirmed: 0 }
    }

    /// Tentative tracks (no id yet) matched at frame `k`: boxes of frame `k` that a later
    /// confirmation may still report.
    pub fn tentatives_at(&self, k: i64) -> u32 {
        self.tracks
            .iter()
            .filter(|t| t.id.is_none() && t.pending.iter().any(|(pk, _)| *pk == k))
            .count() as u32
    }

    /// Associate frame `k`'s detections; appends the boxes reported at this step to `out`
    /// (a confirmation also reports the track's earlier tentative frames).
    pub fn update(&mut self, k: i64, dets: &[Detection], out: &mut Vec<TrackedBox>) {
        let mut pairs: Vec<(f64, f64, usize, usize)> = Vec::new();
        for (ti, t) in self.tracks.iter().enumerate() {
            let steps = (k - t.last_k) as f64;
            let (dx, dy) = (t.vel.0 * steps, t.vel.1 * steps);
            let pred = (
                t.bbox.x1 as f64 + dx,
                t.bbox.y1 as f64 + dy,
                t.bbox.x2 as f64 + dx,
                t.bbox.y2 as f64 + dy,
            );
            let pc = ((pred.0 + pred.2) / 2.0, (pred.1 + pred.3) / 2.0);
            let side = (pred.2 - pred.0).max(pred.3 - pred.1);
            for (di, d) in dets.iter().enumerate() {
                let v = fiou(pred, &d.bbox);
                let c = centre(&d.bbox);
                let dist = ((c.0 - pc.0).powi(2) + (c.1 - pc.1).powi(2)).sqrt();
                if v >= self.cfg.iou_gate.max(f64::MIN_POSITIVE)
                    || dist <= self.cfg.centre_gate * side
                {
                    pairs.push((v, dist, ti, di));
                }
            }
        }
        pairs.sort_by(|a, b| {
            b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)).then(a.3.cmp(&b.3))
        });
        let mut track_det: Vec<Option<usize>> = vec![None; self.tracks.len()];
        let mut det_used = vec![false; dets.len()];
        for &(_, _, ti, di) in &pairs {
            if track_det[ti].is_none() && !det_used[di] {
                track_det[ti] = Some(di);
                det_used[di] = true;
            }
        }
        let g = self.cfg.velocity_gain;
        let mut keep = Vec::with_capacity(self.tracks.len());
        for (mut t, m) in std::mem::take(&mut self.tracks).into_iter().zip(track_det) {
            match m {
                Some(di) => {
                    let d = dets[di];
                    let (c0, c1) = (centre(&t.bbox), centre(&d.bbox));
                    let steps = (k - t.last_k).max(1) as f64;
                    let step = ((c1.0 - c0.0) / steps, (c1.1 - c0.1) / steps);
                    t.vel = if t.hits == 1 && t.id.is_none() {
                        step
                    } else {
                        (t.vel.0 + g * (step.0 - t.vel.0), t.vel.1 + g * (step.1 - t.vel.1))
                    };
                    t.bbox = d.bbox;
                    t.last_k = k;
                    t.hits += 1;
                    t.misses = 0;
                    match t.id {
                        Some(id) => out.push(TrackedBox {
                            k,
                            id,
                            bbox: d.bbox,
                            frequency_hz: d.frequency_hz,
                        }),
                        None => {
                            t.pending.push((k, d));
                            if t.hits >= self.cfg.birth_hits {
                                let id = self.next_id;
                                self.next_id += 1;
                                self.confirmed += 1;
                                t.id = Some(id);
                                for (pk, pd) in t.pending.drain(..) {
                                    out.push(TrackedBox {
                                        k: pk,
                                        id,
                                        bbox: pd.bbox,
                                        frequency_hz: pd.frequency_hz,
                                    });
                                }
                            }
                        }
                    }
                    keep.push(t);
                }
                None => {
                    t.misses += 1;
                    if t.id.is_some() && t.misses < self.cfg.death_misses {
                        keep.push(t);
                    }
                }
            }
        }
        for (di, d) in dets.iter().enumerate() {
            if det_used[di] {
                continue;
            }
            let mut t = Track {
                id: None,
                bbox: d.bbox,
                last_k: k,
                vel: (0.0, 0.0),
                hits: 1,
                misses: 0,
                pending: vec![(k, *d)],
            };
            if self.cfg.birth_hits <= 1 {
                let id = self.next_id;
                self.next_id += 1;
                self.confirmed += 1;
                t.id = Some(id);
                t.pending.clear();
                out.push(TrackedBox { k, id, bbox: d.bbox, frequency_hz: d.frequency_hz });
            }
            keep.push(t);
        }
        self.tracks = keep;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(x: u32, y: u32) -> Detection {
        Detection { bbox: PixelBox { x1: x, y1: y, x2: x + 20, y2: y + 20 }, frequency_hz: 200.0 }
    }

    #[test]
    fn iou_of_pixel_boxes() {
        let a = PixelBox { x1: 0, y1: 0, x2: 10, y2: 10 };
        assert_eq!(iou(&a, &a), 1.0);
        assert_eq!(iou(&a, &PixelBox { x1: 5, y1: 0, x2: 15, y2: 10 }), 50.0 / 150.0);
        assert_eq!(iou(&a, &PixelBox { x1: 10, y1: 0, x2: 20, y2: 10 }), 0.0);
    }

    #[test]
    fn births_need_consecutive_hits_and_report_their_frames_at_confirmation() {
        let mut tr = Tracker::new(&TrackerConfig::default());
        let mut out = Vec::new();
        tr.update(0, &[det(100, 100)], &mut out);
        tr.update(1, &[det(104, 100)], &mut out);
        assert!(out.is_empty());
        tr.update(2, &[det(108, 100)], &mut out);
        assert_eq!(
            out.iter().map(|b| (b.k, b.id, b.bbox.x1)).collect::<Vec<_>>(),
            vec![(0, 1, 100), (1, 1, 104), (2, 1, 108)]
        );
        // A one-frame blip elsewhere never gets an id.
        out.clear();
        tr.update(3, &[det(112, 100), det(500, 300)], &mut out);
        tr.update(4, &[det(116, 100)], &mut out);
        assert_eq!(out.iter().map(|b| (b.k, b.id)).collect::<Vec<_>>(), vec![(3, 1), (4, 1)]);
        assert_eq!(tr.confirmed, 1);
    }

    #[test]
    fn a_fast_track_is_followed_by_its_velocity_and_survives_short_gaps() {
        let mut tr = Tracker::new(&TrackerConfig::default());
        let mut out = Vec::new();
        // 15 px per frame on 20 px boxes: IoU 0.14 from frame to frame; the prediction overlaps.
        for k in 0..5 {
            tr.update(k, &[det(100 + 15 * k as u32, 100)], &mut out);
        }
        // Missed for 3 frames (< 5), then seen where the motion puts it: same id.
        for k in 5..8 {
            tr.update(k, &[], &mut out);
        }
        tr.update(8, &[det(220, 100)], &mut out);
        assert!(out.iter().all(|b| b.id == 1));
        assert_eq!(out.last().map(|b| (b.k, b.id)), Some((8, 1)));
        // After 5 misses the track ends; the drone coming back is a new track.
        for k in 9..14 {
            tr.update(k, &[], &mut out);
        }
        for k in 14..17 {
            tr.update(k, &[det(50, 50)], &mut out);
        }
        assert_eq!(out.last().map(|b| (b.k, b.id)), Some((16, 2)));
    }
}
