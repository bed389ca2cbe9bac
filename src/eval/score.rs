//! Scoring one sequence: run every method over every track and score it on the windows.

use crate::error::{Error, Result};
use crate::eval::metrics::displacement_errors;
use crate::eval::windows::window_range;
use crate::fred::annotations::Annotations;
use crate::track::methods::{centres, RotorRpmSeries, RpmSeries};
use crate::track::{forecast_track, Method, RpmInputs, TrackConfig, Unavailable, HORIZONS};

/// What one sequence brings to the evaluation. `None` series mean "this sequence has no such
/// data": methods that need it are unavailable there (reported, never counted as zero error).
#[derive(Clone, Debug, Default)]
pub struct SequenceInput {
    pub id: String,
    /// The tracks the methods forecast from (and, without `truth`, are scored against).
    pub annotations: Annotations,
    /// With other boxes (e.g. `rotorcast detect`'s) as `annotations`: the annotated boxes the
    /// forecasts are scored against ([`truth_future`]).
    pub truth: Option<Annotations>,
    pub rpm: Option<RpmSeries>,
    pub rotor_rpm: Option<RotorRpmSeries>,
    pub true_rpm: Option<RpmSeries>,
}

impl SequenceInput {
    pub fn inputs(&self) -> RpmInputs<'_> {
        RpmInputs {
            rpm: self.rpm.as_ref(),
            rotor_rpm: self.rotor_rpm.as_ref(),
            true_rpm: self.true_rpm.as_ref(),
        }
    }
}

/// Errors of one window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowScore {
    pub track: u32,
    pub k: i64,
    pub ade: f64,
    pub fde: f64,
}

/// One method at one horizon on one sequence.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HorizonScores {
    pub windows: Vec<WindowScore>,
    /// Σ over windows of the error at step h (index h−1), for error-versus-horizon plots.
    pub step_error_sum: Vec<f64>,
}

impl HorizonScores {
    pub fn ade_sum(&self) -> f64 {
        self.windows.iter().map(|w| w.ade).sum()
    }
    pub fn fde_sum(&self) -> f64 {
        self.windows.iter().map(|w| w.fde).sum()
    }
    pub fn mean(&self) -> Option<(f64, f64)> {
        let n = self.windows.len();
        (n > 0).then(|| (self.ade_sum() / n as f64, self.fde_sum() / n as f64))
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Scores at each of [`HORIZONS`].
    Scored(Vec<HorizonScores>),
    Unavailable(Unavailable),
}

#[derive(Clone, Debug, PartialEq)]
pub struct SequenceResult {
    pub id: String,
    pub tracks: usize,
    pub frames: usize,
    pub replaced: usize,
    pub methods: Vec<(Method, Outcome)>,
}

impl SequenceResult {
    pub fn outcome(&self, m: Method) -> Option<&Outcome> {
        self.methods.iter().find(|(x, _)| *x == m).map(|(_, o)| o)
    }
    pub fn scores(&self, m: Method, horizon_idx: usize) -> Option<&HorizonScores> {
        match self.outcome(m)? {
            Outcome::Scored(h) => h.get(horizon_idx),
            Outcome::Unavailable(_) => None,
        }
    }
}

/// The smallest IoU at which a forecast track's box stands for an annotated one.
pub const MATCH_IOU: f64 = 0.5;

/// The annotated centres at frames `k+1 … k+h` of the annotated track whose box at frame `k`
/// overlaps `bbox` most (IoU ≥ [`MATCH_IOU`], ties to the lower track id); `None` without such
/// a track or when it misses one of those frames. Windows on tracks that are not annotated
/// boxes are scored against the drone they stand for at the frame of the forecast.
pub fn truth_future(
    truth: &Annotations,
    k: i64,
    bbox: &crate::fred::annotations::BBox,
    h: usize,
) -> Option<Vec<[f64; 2]>> {
    let frame_at = |t: &crate::fred::annotations::Track, k: i64| {
        t.frames.binary_search_by_key(&k, |f| f.k).ok().map(|i| t.frames[i])
    };
    let mut best: Option<(&crate::fred::annotations::Track, f64)> = None;
    for t in &truth.tracks {
        if let Some(f) = frame_at(t, k) {
            let iou = f.bbox.iou(bbox);
            if iou >= MATCH_IOU && best.is_none_or(|(_, b)| iou > b) {
                best = Some((t, iou));
            }
        }
    }
    let (t, _) = best?;
    (1..=h as i64)
        .map(|s| {
            frame_at(t, k + s).map(|f| {
                let (x, y) = f.bbox.center();
                [x, y]
            })
        })
        .collect()
}

/// Score `methods` on one sequence, on the windows of docs/method.md §4 at both horizons. With
/// `input.truth`, a window also needs the matched annotated track at all its future frames
/// ([`truth_future`]), and its errors are against that track's centres.
pub fn score_sequence(
    input: &SequenceInput,
    methods: &[Method],
    cfg: &TrackConfig,
) -> Result<SequenceResult> {
    let ann = &input.annotations;
    let inputs = input.inputs();
    let mut out = Vec::with_capacity(methods.len());
    for &method in methods {
        let mut per_h: Vec<HorizonScores> = HORIZONS
            .iter()
            .map(|&h| HorizonScores { windows: Vec::new(), step_error_sum: vec![0.0; h] })
            .collect();
        let mut unavailable = None;
        for track in &ann.tracks {
            let motions = match forecast_track(method, cfg, track, &inputs) {
                Ok(m) => m,
                Err(u) => {
                    unavailable = Some(u);
                    break;
                }
            };
            for (seg, seg_motions) in track.segments().into_iter().zip(&motions) {
                let c = centres(seg);
                for (hi, &h) in HORIZONS.iter().enumerate() {
                    let scores = &mut per_h[hi];
                    let mut steps = vec![0.0; h];
                    for i in window_range(seg.len(), h) {
                        let matched;
                        let future: &[[f64; 2]] = match &input.truth {
                            None => &c[i + 1..=i + h],
                            Some(truth) => match truth_future(truth, seg[i].k, &seg[i].bbox, h) {
                                Some(f) => {
                                    matched = f;
                                    &matched
                                }
                                None => continue,
                            },
                        };
                        let motion = seg_motions[i].ok_or_else(|| {
                            Error::Runtime(format!(
                                "internal: {} has no forecast at window frame {} of track {}",
                                method.name(),
                                seg[i].k,
                                track.id
                            ))
                        })?;
                        let (ade, fde) = displacement_errors(&motion, future, &mut steps);
                        for (s, e) in scores.step_error_sum.iter_mut().zip(&steps) {
                            *s += e;
                        }
                        scores.windows.push(WindowScore { track: track.id, k: seg[i].k, ade, fde });
                    }
                }
            }
        }
        out.push((
            method,
            match unavailable {
                Some(u) => Outcome::Unavailable(u),
                None => Outcome::Scored(per_h),
            },
        ));
    }
    Ok(SequenceResult {
        id: input.id.clone(),
        tracks: ann.tracks.len(),
        frames: ann.frame_count(),
        replaced: ann.replaced,
        methods: out,
    })
}
