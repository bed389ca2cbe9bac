//! One frame's stages kept for the figure of `rotorcast detect --plots` (docs/method.md §8):
//! the frame's event counts, the frequency image, the candidate pixels, the discs, the drones
//! and the reported boxes.
//!
//! **Which frame.** The frame with the most reported boxes, ties to the earliest, among the
//! frames whose window is whole (`k ≥ k₀ + window_frames`, `k₀` the first frame, whose block
//! the events may start inside); when no box is ever reported, the frame with the most events
//! (ties to the earliest), so that the maps can still be seen. A frame's count is final only
//! when no tentative track covers it (a confirmation reports a track's earlier frames), so a
//! frame that may still win is kept until then: the choice is exactly the one the detections
//! file shows.
//!
//! **Cost.** Only when enabled ([`super::Detector::with_snapshot`]): one counter per pixel for
//! the current block, incremented per event and cleared per frame, and a copy of a frame's
//! images only when it may become the chosen one (it beats the best frame so far). Memory: the
//! counters and, per kept frame, two `u16` images of the sensor; the frames kept are the best
//! one, those still covered by a tentative track that could beat it (fewer than `birth_hits`),
//! and, until a box is reported, the frame with the most events. Events are never kept.

use super::candidates::{self, Candidate, CandidateParams};
use super::cluster::{Disc, Drone};
use super::freq_map::FrequencyMap;
use super::track::{TrackedBox, Tracker};
use crate::events::Geometry;
use crate::fred::annotations::FRAME_PERIOD_US;
use std::collections::VecDeque;

/// Why the snapshot's frame was chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum ChosenBy {
    /// The most reported boxes.
    Boxes,
    /// No box was reported: the most events.
    Events,
}

/// One frame's stages, as the figure draws them. Images are row-major over the sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    pub k: i64,
    pub chosen_by: ChosenBy,
    pub geometry: Geometry,
    /// Events of the frame's block `(t_{k−1}, t_k]` (inside the sensor).
    pub block_events: u64,
    /// Per pixel, the events of the block (saturating at 65 535).
    pub events: Vec<u16>,
    /// Per pixel, the window's mean period `⌊Σ/n⌋` µs where the pixel has steady periods (the
    /// candidate stage's tests 1–2: `n ≥ min_periods`, `s ≥ min_steady_fraction · n`), else 0.
    pub mean_period_us: Vec<u16>,
    /// The candidate pixels (x, y), in the candidate stage's order.
    pub candidates: Vec<(u16, u16)>,
    /// Every disc of the frame, before the size and flicker filters.
    pub discs: Vec<Disc>,
    /// The drones found (before tracking).
    pub drones: Vec<Drone>,
    /// The boxes reported at frame `k`, by id.
    pub boxes: Vec<TrackedBox>,
}

impl Snapshot {
    /// The frame time `t_k`, µs.
    pub fn t_us(&self) -> i64 {
        self.k.saturating_mul(FRAME_PERIOD_US)
    }

    /// The blade-pass frequency of pixel (x, y), Hz (`10⁶ / mean period`), where it has steady
    /// periods.
    pub fn frequency_hz(&self, x: u32, y: u32) -> Option<f64> {
        if x >= self.geometry.width || y >= self.geometry.height {
            return None;
        }
        let p = self.mean_period_us[(y * self.geometry.width + x) as usize];
        (p > 0).then(|| 1e6 / p as f64)
    }
}

/// A frame's copy while it may be chosen.
#[derive(Clone)]
struct Capture {
    k: i64,
    block_events: u64,
    events: Vec<u16>,
    mean_period_us: Vec<u16>,
    candidates: Vec<(u16, u16)>,
    discs: Vec<Disc>,
    drones: Vec<Drone>,
}

/// A frame whose box count is not final yet: `lower` boxes reported so far, at most `upper`.
struct Pending {
    capture: Capture,
    lower: u32,
    upper: u32,
}

/// The snapshot's state inside the detector.
pub(crate) struct Snapshotter {
    geometry: Geometry,
    params: CandidateParams,
    window: i64,
    /// Events of the current block per pixel, row-major.
    counts: Vec<u16>,
    /// The pixels with events in the current block (cleared with it: a block's events cover a
    /// small part of the sensor).
    touched: Vec<u32>,
    block_events: u64,
    first_k: Option<i64>,
    /// The best frame whose count is final, with that count.
    best: Option<(u32, Capture)>,
    pending: VecDeque<Pending>,
    /// Until a box is reported: the frame with the most events.
    by_events: Option<Capture>,
    /// Frames copied (for tests: copies are rare).
    pub copies: u64,
}

impl Snapshotter {
    pub fn new(geometry: Geometry, cfg: &super::DetectConfig) -> Self {
        Snapshotter {
            geometry,
            params: CandidateParams::new(cfg),
            window: cfg.window_frames.max(1) as i64,
            counts: vec![0; geometry.width as usize * geometry.height as usize],
            touched: Vec::new(),
            block_events: 0,
            first_k: None,
            best: None,
            pending: VecDeque::new(),
            by_events: None,
            copies: 0,
        }
    }

    /// Count events (columns of a batch) in the current block.
    pub fn count(&mut self, x: &[u16], y: &[u16]) {
        let (w, h) = (self.geometry.width, self.geometry.height);
        let (counts, touched) = (&mut self.counts[..], &mut self.touched);
        let mut n = 0u64;
        for (&x, &y) in x.iter().zip(y) {
            let (x, y) = (x as u32, y as u32);
            if x < w && y < h {
                let i = y * w + x;
                let c = &mut counts[i as usize];
                if *c == 0 {
                    touched.push(i);
                }
                *c = c.saturating_add(1);
                n += 1;
            }
        }
        self.block_events += n;
    }

    fn best_count(&self) -> u32 {
        self.best.as_ref().map_or(0, |b| b.0)
    }

    fn capture(
        &mut self,
        k: i64,
        map: &FrequencyMap,
        cands: &[Candidate],
        discs: &[Disc],
        drones: &[Drone],
    ) -> Capture {
        self.copies += 1;
        let w = self.geometry.width;
        let mut mean_period_us = vec![0u16; self.counts.len()];
        for tile in map.active_tiles() {
            let (x0, y0, x1, y1) = map.tile_rect(tile);
            for y in y0..y1 {
                for x in x0..x1 {
                    let s = map.window_stats(map.index(x, y));
                    if s.periods > 0 && candidates::is_steady(&s, &self.params) {
                        mean_period_us[(y * w + x) as usize] =
                            (s.sum / s.periods).min(0xFFFF) as u16;
                    }
                }
            }
        }
        Capture {
            k,
            block_events: self.block_events,
            events: self.counts.clone(),
            mean_period_us,
            candidates: cands.iter().map(|c| (c.x as u16, c.y as u16)).collect(),
            discs: discs.to_vec(),
            drones: drones.to_vec(),
        }
    }

    /// Frame `k` was evaluated: `new_boxes` are the boxes the tracker reported at this step
    /// (of frame `k` and, at a confirmation, of earlier frames). Opens the next block.
    #[allow(clippy::too_many_arguments)]
    pub fn close(
        &mut self,
        k: i64,
        map: &FrequencyMap,
        cands: &[Candidate],
        discs: &[Disc],
        drones: &[Drone],
        new_boxes: &[TrackedBox],
        tracker: &Tracker,
    ) {
        let first = *self.first_k.get_or_insert(k);
        let mut lower = 0u32;
        for b in new_boxes {
            if b.k == k {
                lower += 1;
            } else if let Some(p) = self.pending.iter_mut().find(|p| p.capture.k == b.k) {
                p.lower += 1;
            }
        }
        for p in &mut self.pending {
            p.upper = p.lower + tracker.tentatives_at(p.capture.k);
        }
        if k >= first.saturating_add(self.window) {
            let upper = lower + tracker.tentatives_at(k);
            // An earlier frame with as many boxes wins the tie.
            let bar = self.pending.iter().map(|p| p.lower).fold(self.best_count(), u32::max);
            if upper > bar {
                let capture = self.capture(k, map, cands, discs, drones);
                self.pending.push_back(Pending { capture, lower, upper });
            }
        }
        // A frame is final when no tentative track covers it; tentative tracks cover the
        // latest frames, so the final ones are at the front.
        while let Some(p) = self.pending.pop_front() {
            if p.upper != p.lower {
                self.pending.push_front(p);
                break;
            }
            if p.lower > self.best_count() {
                self.best = Some((p.lower, p.capture));
            }
        }
        let mut earlier = self.best_count();
        self.pending.retain(|p| {
            let keep = p.upper > earlier;
            earlier = earlier.max(p.lower);
            keep
        });
        if self.best.is_some() {
            self.by_events = None;
        } else if self.by_events.as_ref().is_none_or(|c| self.block_events > c.block_events) {
            let c = match self.pending.back().filter(|p| p.capture.k == k) {
                Some(p) => {
                    self.copies += 1;
                    p.capture.clone()
                }
                None => self.capture(k, map, cands, discs, drones),
            };
            self.by_events = Some(c);
        }
        if self.touched.len() > self.counts.len() / 16 {
            self.counts.fill(0);
        } else {
            for &i in &self.touched {
                self.counts[i as usize] = 0;
            }
        }
        self.touched.clear();
        self.block_events = 0;
    }

    /// The chosen frame at the end of the stream; `boxes` are every reported box.
    pub fn finish(mut self, boxes: &[TrackedBox]) -> Option<Snapshot> {
        // Tentative tracks left at the end are never confirmed: the counts are final.
        for p in std::mem::take(&mut self.pending) {
            if p.lower > self.best_count() {
                self.best = Some((p.lower, p.capture));
            }
        }
        let (chosen_by, c) = match (self.best, self.by_events) {
            (Some((_, c)), _) => (ChosenBy::Boxes, c),
            (None, Some(c)) => (ChosenBy::Events, c),
            (None, None) => return None,
        };
        let mut at: Vec<TrackedBox> = boxes.iter().filter(|b| b.k == c.k).copied().collect();
        at.sort_by_key(|b| b.id);
        Some(Snapshot {
            k: c.k,
            chosen_by,
            geometry: self.geometry,
            block_events: c.block_events,
            events: c.events,
            mean_period_us: c.mean_period_us,
            candidates: c.candidates,
            discs: c.discs,
            drones: c.drones,
            boxes: at,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::cluster::PixelBox;
    use crate::detect::track::Detection;
    use crate::detect::DetectConfig;

    fn det(x: u32, y: u32) -> Detection {
        Detection { bbox: PixelBox { x1: x, y1: y, x2: x + 20, y2: y + 20 }, frequency_hz: 200.0 }
    }

    /// Frames of detections and event counts through the tracker and the snapshot; returns the
    /// snapshot, the copies made and every reported box.
    fn run(frames: &[(Vec<Detection>, usize)]) -> (Option<Snapshot>, u64, Vec<TrackedBox>) {
        let g = Geometry { width: 64, height: 48 };
        let cfg = DetectConfig::default();
        let map = FrequencyMap::new(g, &cfg);
        let mut tracker = Tracker::new(&cfg.track);
        let mut snap = Snapshotter::new(g, &cfg);
        let mut boxes = Vec::new();
        for (k, (dets, events)) in frames.iter().enumerate() {
            snap.count(&vec![3; *events], &vec![2; *events]);
            let n = boxes.len();
            tracker.update(k as i64, dets, &mut boxes);
            snap.close(k as i64, &map, &[], &[], &[], &boxes[n..], &tracker);
        }
        let copies = snap.copies;
        boxes.sort_by_key(|b| (b.k, b.id));
        (snap.finish(&boxes), copies, boxes)
    }

    /// The frame with the most boxes from `from` on, ties to the earliest.
    fn most_boxes(boxes: &[TrackedBox], from: i64) -> Option<(i64, usize)> {
        let mut best: Option<(i64, usize)> = None;
        for k in boxes.iter().map(|b| b.k).filter(|&k| k >= from) {
            let n = boxes.iter().filter(|b| b.k == k).count();
            if best.is_none_or(|(_, m)| n > m) {
                best = Some((k, n));
            }
        }
        best
    }

    #[test]
    fn the_chosen_frame_has_the_most_boxes_even_when_a_confirmation_adds_them_later() {
        // A and B from frame 0; C from frame 8 (confirmed at 10, which reports 8 and 9 too);
        // B gone from frame 10. Frames 8 and 9 end with 3 boxes, though at their own
        // evaluation only 2 were reported (as at frames 3–7, earlier).
        let frames: Vec<(Vec<Detection>, usize)> = (0..16)
            .map(|k| {
                let mut d = vec![det(100, 100)];
                if k < 10 {
                    d.push(det(300, 100));
                }
                if k >= 8 {
                    d.push(det(500, 300));
                }
                (d, 10)
            })
            .collect();
        let (snap, copies, boxes) = run(&frames);
        let snap = snap.unwrap();
        assert_eq!(most_boxes(&boxes, 3), Some((8, 3)));
        assert_eq!((snap.k, snap.chosen_by, snap.boxes.len()), (8, ChosenBy::Boxes, 3));
        assert_eq!(snap.boxes.iter().map(|b| b.id).collect::<Vec<_>>(), vec![1, 2, 3]);
        assert_eq!(snap.boxes, boxes.iter().filter(|b| b.k == 8).copied().collect::<Vec<_>>());
        // Copies only where the choice may change: frame 0 (the most events so far, no box
        // yet; frames 1 and 2 only tie it), 3 (the first frame with boxes), 8 and 9 (C still
        // tentative).
        assert_eq!(copies, 4);
        // The frame's events are the frame's block only.
        assert_eq!(
            (snap.block_events, snap.events.iter().map(|&c| c as u64).sum::<u64>()),
            (10, 10)
        );
        assert_eq!(snap.events[2 * 64 + 3], 10);
    }

    #[test]
    fn a_tentative_track_that_dies_adds_nothing_and_ties_go_to_the_earliest_frame() {
        // One drone throughout; a blip at frames 6–7 (two hits, dropped at 8).
        let frames: Vec<(Vec<Detection>, usize)> = (0..12)
            .map(|k| {
                let mut d = vec![det(100, 100)];
                if (6..8).contains(&k) {
                    d.push(det(500, 300));
                }
                (d, 5)
            })
            .collect();
        let (snap, _, boxes) = run(&frames);
        assert_eq!(most_boxes(&boxes, 3), Some((3, 1)));
        assert_eq!(snap.unwrap().k, 3);
    }

    #[test]
    fn without_boxes_the_frame_with_the_most_events_is_chosen() {
        let events = [5, 9, 3, 9, 2];
        let frames: Vec<(Vec<Detection>, usize)> =
            events.iter().map(|&n| (Vec::new(), n)).collect();
        let (snap, copies, boxes) = run(&frames);
        let snap = snap.unwrap();
        assert!(boxes.is_empty());
        assert_eq!((snap.k, snap.chosen_by, snap.block_events), (1, ChosenBy::Events, 9));
        assert_eq!(copies, 2);
        // No frame evaluated: nothing to show.
        assert!(run(&[]).0.is_none());
    }

    #[test]
    fn the_frequency_image_holds_the_mean_period_of_steady_pixels() {
        let g = Geometry { width: 40, height: 20 };
        let cfg = DetectConfig::default();
        let mut map = FrequencyMap::new(g, &cfg);
        // Pixel (5, 6): periods of 2000 µs (steady); pixel (30, 10): one period (too few).
        let (t, p) = (vec![0i64, 10, 2000, 2010, 4000, 4010, 6000], vec![1u8, 0, 1, 0, 1, 0, 1]);
        map.accumulate(&t, &[5; 7], &[6; 7], &p);
        map.accumulate(&[0, 10, 2000], &[30; 3], &[10; 3], &[1, 0, 1]);
        let tracker = Tracker::new(&cfg.track);
        let mut snap = Snapshotter::new(g, &cfg);
        snap.close(0, &map, &[], &[], &[], &[], &tracker);
        let s = snap.finish(&[]).unwrap();
        assert_eq!(s.mean_period_us.iter().filter(|&&p| p > 0).count(), 1);
        assert_eq!(s.frequency_hz(5, 6), Some(500.0));
        assert_eq!((s.frequency_hz(30, 10), s.frequency_hz(99, 0)), (None, None));
    }
}
