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
    pub annotations: Annotations,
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

/// Score `methods` on one sequence, on the windows of docs/method.md §4 at both horizons.
pub fn score_sequence(input: &SequenceInput, methods: &[Method], cfg: &TrackConfig) -> Result<SequenceResult> {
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
                        let motion = seg_motions[i].ok_or_else(|| {
                            Error::Runtime(format!(
                                "internal: {} has no forecast at window frame {} of track {}",
                                method.name(),
                                seg[i].k,
                                track.id
                            ))
                        })?;
                        let (ade, fde) = displacement_errors(&motion, &c[i + 1..=i + h], &mut steps);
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
