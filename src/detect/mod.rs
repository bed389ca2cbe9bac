//! Event-only drone detection (docs/method.md, "Event-only detection"): drones found from
//! their propellers' blade-pass frequency over the whole sensor, without annotations.
//!
//! Stages, one file each, each consuming the previous one's result:
//! 1. [`freq_map`]: per pixel, blade-passage periods over a sliding window of frames (the only
//!    per-event stage: a few array updates per event, integer arithmetic a GPU kernel mirrors);
//! 2. [`candidates`]: pixels with steady, recent periods in the propeller band, hot pixels out;
//! 3. [`flicker`]: phase coherence, which tells a lamp (pixels in phase) from a rotor;
//! 4. [`cluster`]: candidates into rotor discs, discs into drones;
//! 5. [`track`]: drone boxes across frames, with ids.
//!
//! [`snapshot`] keeps one frame's stages for the figure of `detect --plots`, only when asked.
//!
//! [`Detector`] streams events through them and evaluates every frame time `t_k = 33 333·k` µs
//! (docs/method.md §1) whose block `(t_{k−1}, t_k]` the events reach; [`output`] writes the
//! boxes in the `coordinates.txt` format and [`score`] scores them against annotations.

pub mod candidates;
pub mod cluster;
pub mod config;
pub mod flicker;
pub mod freq_map;
pub mod output;
pub mod score;
pub mod snapshot;
pub mod track;

pub use config::{DetectConfig, TrackerConfig};

use crate::error::Result;
use crate::events::{EventBatch, EventSource, Geometry, DEFAULT_BATCH};
use crate::fred::annotations::FRAME_PERIOD_US;
use candidates::{Candidate, CandidateParams};
use cluster::Clusterer;
use freq_map::FrequencyMap;
use snapshot::{Snapshot, Snapshotter};
use track::{Detection, TrackedBox, Tracker};

/// Counters over a whole run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DetectStats {
    pub events: u64,
    pub frames: u64,
    /// Periods recorded by the frequency map.
    pub periods: u64,
    pub candidates: u64,
    pub hot_pixels_rejected: u64,
    pub discs: u64,
    pub flicker_discs_rejected: u64,
    pub small_discs_dropped: u64,
    /// Drones found over all frames (before tracking).
    pub drones: u64,
    pub tracks: u32,
    pub first_t: Option<i64>,
    pub last_t: Option<i64>,
}

/// What one frame's evaluation found (for diagnostics and tests).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FrameResult {
    pub k: i64,
    pub drones: Vec<cluster::Drone>,
    pub discs: Vec<cluster::Disc>,
}

/// The streaming detector. Memory: the frequency map's per-pixel arrays and one frame's
/// candidates; events are never kept.
pub struct Detector {
    cfg: DetectConfig,
    map: FrequencyMap,
    cand_params: CandidateParams,
    clusterer: Clusterer,
    tracker: Tracker,
    /// The frame whose block is being filled (`None` before the first event).
    k: Option<i64>,
    cands: Vec<Candidate>,
    of: Vec<u32>,
    boxes: Vec<TrackedBox>,
    stats: DetectStats,
    keep_frames: bool,
    frames: Vec<FrameResult>,
    /// With [`Detector::with_snapshot`]: the figure's frame.
    snap: Option<Box<Snapshotter>>,
}

/// Frame whose block `(t_{k−1}, t_k]` holds time `t`: `k = ⌈t / 33 333⌉`.
pub fn frame_of(t: i64) -> i64 {
    -((-t).div_euclid(FRAME_PERIOD_US))
}

impl Detector {
    pub fn new(geometry: Geometry, cfg: &DetectConfig) -> Self {
        Detector {
            cfg: cfg.clone(),
            map: FrequencyMap::new(geometry, cfg),
            cand_params: CandidateParams::new(cfg),
            clusterer: Clusterer::new(geometry, cfg),
            tracker: Tracker::new(&cfg.track),
            k: None,
            cands: Vec::new(),
            of: Vec::new(),
            boxes: Vec::new(),
            stats: DetectStats::default(),
            keep_frames: false,
            frames: Vec::new(),
            snap: None,
        }
    }

    /// Keep one frame's stages for a figure ([`snapshot`]: the frame with the most reported
    /// boxes): a counter per pixel for the current block and a copy of a frame when it may
    /// become the chosen one. Off, nothing of it runs.
    pub fn with_snapshot(mut self, on: bool) -> Self {
        self.snap = on.then(|| Box::new(Snapshotter::new(self.map.geometry(), &self.cfg)));
        self
    }

    /// Frames copied for the snapshot so far (0 without [`Detector::with_snapshot`]).
    pub fn snapshot_copies(&self) -> u64 {
        self.snap.as_ref().map_or(0, |s| s.copies)
    }

    /// Keep every frame's drones and discs (for tests and diagnostics; memory grows with the
    /// number of frames).
    pub fn keep_frames(mut self, on: bool) -> Self {
        self.keep_frames = on;
        self
    }

    /// Feed a batch of events in file order. An event later than the current frame time closes
    /// frames up to its own; an event earlier than a closed frame (times step back a few µs in
    /// real files) counts in the current block.
    pub fn push(&mut self, b: &EventBatch) {
        let n = b.len();
        if n == 0 {
            return;
        }
        self.stats.events += n as u64;
        self.stats.first_t.get_or_insert(b.t[0]);
        let mut k = *self.k.get_or_insert_with(|| frame_of(b.t[0]));
        let mut i = 0;
        while i < n {
            let t_k = k.saturating_mul(FRAME_PERIOD_US);
            let j = i + b.t[i..].iter().position(|&t| t > t_k).unwrap_or(n - i);
            self.map.accumulate(&b.t[i..j], &b.x[i..j], &b.y[i..j], &b.p[i..j]);
            if let Some(s) = &mut self.snap {
                s.count(&b.x[i..j], &b.y[i..j]);
            }
            if j == n {
                break;
            }
            self.close_frame(k);
            k += 1;
            i = j;
        }
        self.k = Some(k);
        let last = b.t[n - 1];
        self.stats.last_t = Some(self.stats.last_t.map_or(last, |l| l.max(last)));
    }

    /// Evaluate frame `k` (its block is complete) and open the next block.
    fn close_frame(&mut self, k: i64) {
        let t_k = k.saturating_mul(FRAME_PERIOD_US);
        let c = candidates::find(&self.map, t_k, &self.cand_params, &mut self.cands);
        self.stats.frames += 1;
        self.stats.candidates += self.cands.len() as u64;
        self.stats.hot_pixels_rejected += c.hot as u64;
        let discs = self.clusterer.discs(&self.cands, &mut self.of);
        let (drones, cc) = cluster::drones(&discs, &self.cfg);
        self.stats.discs += cc.discs as u64;
        self.stats.flicker_discs_rejected += cc.flicker_discs as u64;
        self.stats.small_discs_dropped += cc.small_discs as u64;
        self.stats.drones += drones.len() as u64;
        let dets: Vec<Detection> = drones
            .iter()
            .map(|d| Detection { bbox: d.bbox, frequency_hz: d.frequency_hz })
            .collect();
        let reported = self.boxes.len();
        self.tracker.update(k, &dets, &mut self.boxes);
        if let Some(s) = &mut self.snap {
            s.close(
                k,
                &self.map,
                &self.cands,
                &discs,
                &drones,
                &self.boxes[reported..],
                &self.tracker,
            );
        }
        if self.keep_frames {
            self.frames.push(FrameResult { k, drones, discs });
        }
        self.map.advance();
    }

    /// End of the stream: the frame that holds the last event is evaluated when its time is
    /// not after that event (a block the events do not reach to its end is not a frame of the
    /// recording). Returns the reported boxes sorted by (frame, id), the counters and, with
    /// [`Detector::keep_frames`], every frame's result.
    pub fn finish(self) -> (Vec<TrackedBox>, DetectStats, Vec<FrameResult>) {
        let (boxes, stats, frames, _) = self.finish_with_snapshot();
        (boxes, stats, frames)
    }

    /// [`Detector::finish`], with the figure's frame when [`Detector::with_snapshot`] was on
    /// and a frame was evaluated.
    pub fn finish_with_snapshot(
        mut self,
    ) -> (Vec<TrackedBox>, DetectStats, Vec<FrameResult>, Option<Snapshot>) {
        if let (Some(k), Some(last)) = (self.k, self.stats.last_t) {
            if k.saturating_mul(FRAME_PERIOD_US) <= last {
                self.close_frame(k);
            }
        }
        self.stats.periods = self.map.periods_recorded;
        self.stats.tracks = self.tracker.confirmed;
        let mut boxes = self.boxes;
        boxes.sort_by_key(|b| (b.k, b.id));
        let snap = self.snap.and_then(|s| s.finish(&boxes));
        (boxes, self.stats, self.frames, snap)
    }
}

/// Run the detector over a whole source, streaming; `progress` gets the events read so far
/// and the latest event time after every batch.
pub fn detect_source(
    source: &mut dyn EventSource,
    cfg: &DetectConfig,
    progress: &mut dyn FnMut(u64, i64),
) -> Result<(Vec<TrackedBox>, DetectStats)> {
    let (boxes, stats, _) = detect_source_with_snapshot(source, cfg, false, progress)?;
    Ok((boxes, stats))
}

/// [`detect_source`], with the figure's frame when `snapshot` is on ([`Detector::with_snapshot`]).
pub fn detect_source_with_snapshot(
    source: &mut dyn EventSource,
    cfg: &DetectConfig,
    snapshot: bool,
    progress: &mut dyn FnMut(u64, i64),
) -> Result<(Vec<TrackedBox>, DetectStats, Option<Snapshot>)> {
    let mut det = Detector::new(source.geometry(), cfg).with_snapshot(snapshot);
    let mut batch = EventBatch::with_capacity(DEFAULT_BATCH);
    while source.next_batch(&mut batch, DEFAULT_BATCH)? {
        det.push(&batch);
        crate::cancel::check()?;
        if let Some(&t) = batch.t.last() {
            progress(det.stats.events, t);
        }
    }
    let (boxes, stats, _, snap) = det.finish_with_snapshot();
    Ok((boxes, stats, snap))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_hold_the_block_that_ends_at_their_time() {
        assert_eq!((frame_of(0), frame_of(1), frame_of(33_333), frame_of(33_334)), (0, 1, 1, 2));
        assert_eq!((frame_of(-1), frame_of(-33_333), frame_of(-33_334)), (0, -1, -1));
    }

    #[test]
    fn the_last_frame_is_evaluated_only_when_the_events_reach_its_time() {
        let g = Geometry { width: 16, height: 16 };
        let ev = |ts: &[i64]| -> EventBatch {
            ts.iter().map(|&t| crate::events::Event { t, x: 1, y: 1, p: 1 }).collect()
        };
        let mut d = Detector::new(g, &DetectConfig::default()).keep_frames(true);
        d.push(&ev(&[10, 40_000, 66_666]));
        let (_, s, frames) = d.finish();
        assert_eq!(frames.iter().map(|f| f.k).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!((s.events, s.frames), (3, 2));
        let mut d = Detector::new(g, &DetectConfig::default()).keep_frames(true);
        d.push(&ev(&[10, 40_000, 66_665]));
        assert_eq!(d.finish().2.iter().map(|f| f.k).collect::<Vec<_>>(), vec![1]);
    }
}
