//! Scoring RPM estimates against a synthetic scene's ground truth, and the glue that turns a
//! scene into annotations and a config (boxes from the truth, blades from each drone).

use crate::fred::annotations::{Annotations, Frame, Track};
use crate::rpm::{RpmConfig, RpmEstimate};
use crate::synth::Scene;

/// FRED-style annotations of a scene: one track per drone, a frame wherever it is in view.
pub fn scene_annotations(scene: &Scene) -> Annotations {
    let mut tracks: Vec<Track> = scene
        .drones
        .iter()
        .map(|d| Track {
            id: d.track_id,
            class: Some(d.class.name().to_string()),
            frames: Vec::new(),
        })
        .collect();
    for k in 0..scene.frames() {
        for (track, truth) in tracks.iter_mut().zip(scene.truth_at(k)) {
            if let Some(bbox) = truth.bbox {
                track.frames.push(Frame { k, bbox });
            }
        }
    }
    let lines = tracks.iter().map(|t| t.frames.len()).sum();
    Annotations { tracks, lines, ..Annotations::default() }
}

/// `base` with the blades per class of the scene's drones.
pub fn scene_config(scene: &Scene, base: &RpmConfig) -> RpmConfig {
    let mut cfg = base.clone();
    for d in &scene.drones {
        let name = d.class.name().to_string();
        if !cfg.blades_by_class.iter().any(|(n, _)| *n == name) {
            cfg.blades_by_class.push((name, d.blades));
        }
    }
    cfg
}

/// Error summary of a set of estimates.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Accuracy {
    /// Jobs scored (drone in view).
    pub frames: usize,
    /// Jobs with an estimate.
    pub estimated: usize,
    /// Median and 90th percentile of |estimate − truth| / truth over the estimated jobs.
    pub median: f64,
    pub p90: f64,
}

impl Accuracy {
    pub fn coverage(&self) -> f64 {
        if self.frames == 0 {
            0.0
        } else {
            self.estimated as f64 / self.frames as f64
        }
    }

    /// From relative errors (one per estimate) and the number of scored jobs.
    pub fn from_errors(mut errors: Vec<f64>, frames: usize) -> Accuracy {
        errors.sort_by(f64::total_cmp);
        Accuracy {
            frames,
            estimated: errors.len(),
            median: quantile(&errors, 0.5),
            p90: quantile(&errors, 0.9),
        }
    }
}

/// Quantile `q ∈ [0, 1]` of sorted values (NaN when empty), by the crate's one rule:
/// [`crate::track::rpm_norm::percentile`] (linear interpolation between order statistics, as
/// numpy's default; RPM normalisation, quartiles and bootstrap intervals use it too).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    crate::track::rpm_norm::percentile(sorted, 100.0 * q).unwrap_or(f64::NAN)
}

/// Relative errors of the job estimates (rows of tracks the scene lacks are not scored) against the truth's mean rotor RPM at the job's frame.
pub fn mean_rpm_errors(scene: &Scene, rows: &[RpmEstimate]) -> (Vec<f64>, usize) {
    let (mut errors, mut frames) = (Vec::new(), 0);
    for r in rows {
        let Some(truth) = truth_of(scene, r) else { continue };
        frames += 1;
        if let Some(rpm) = r.rpm {
            errors.push((rpm - truth.mean_rpm()).abs() / truth.mean_rpm());
        }
    }
    (errors, frames)
}

/// Per-rotor scores: (a) the mean of a job's rotor estimates against the mean rotor RPM, and
/// (b) each rotor estimate against the true RPM of the nearest true rotor centre.
pub fn per_rotor_errors(scene: &Scene, rows: &[RpmEstimate]) -> (Accuracy, Accuracy) {
    let ((a, fa), (b, fb)) = per_rotor_error_lists(scene, rows);
    (Accuracy::from_errors(a, fa), Accuracy::from_errors(b, fb))
}

/// The relative errors behind [`per_rotor_errors`] with their denominators (scored jobs, true
/// rotors of scored jobs), for pooling over scenes.
pub fn per_rotor_error_lists(
    scene: &Scene,
    rows: &[RpmEstimate],
) -> ((Vec<f64>, usize), (Vec<f64>, usize)) {
    let (mut mean_err, mut each_err, mut rotors_total, mut frames) = (Vec::new(), Vec::new(), 0, 0);
    for r in rows {
        let Some(truth) = truth_of(scene, r) else { continue };
        frames += 1;
        let drone = scene.drones.iter().find(|d| d.track_id == r.track_id);
        let est: Vec<f64> = r.rotors.iter().filter_map(|q| q.rpm).collect();
        if !est.is_empty() {
            let m = est.iter().sum::<f64>() / est.len() as f64;
            mean_err.push((m - truth.mean_rpm()).abs() / truth.mean_rpm());
        }
        let Some(drone) = drone else { continue };
        let pose = drone.pose(r.time_s);
        rotors_total += truth.rotor_rpm.len();
        for q in &r.rotors {
            let Some(rpm) = q.rpm else { continue };
            let nearest = (0..truth.rotor_rpm.len())
                .min_by(|&a, &b| {
                    let d = |i| {
                        let (x, y) = drone.rotor_center(&pose, i);
                        (x - q.cx).powi(2) + (y - q.cy).powi(2)
                    };
                    d(a).total_cmp(&d(b))
                })
                .unwrap_or(0);
            let t = truth.rotor_rpm[nearest];
            each_err.push((rpm - t).abs() / t);
        }
    }
    ((mean_err, frames), (each_err, rotors_total))
}

fn truth_of(scene: &Scene, r: &RpmEstimate) -> Option<crate::synth::DroneTruth> {
    scene.truth_at(r.k).into_iter().find(|t| t.track_id == r.track_id)
}
