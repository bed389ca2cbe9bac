//! The job plan: one job per (track, annotated frame), its pixel box and time, checked up front.

use super::layout::JobMeta;
use crate::events::Geometry;
use crate::fred::annotations::{frame_time_us, Annotations, BBox};
use crate::rpm::config::RpmConfig;

/// A planned job: where and when it collects events.
#[derive(Clone, Debug, PartialEq)]
pub struct JobSpec {
    pub meta: JobMeta,
    /// Pixel box `[x0, x1) × [y0, y1)`, rounded outward and clipped (may be empty).
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// Round a box outward to whole pixels and clip it to the sensor: `[⌊x1⌋, ⌈x2⌉) × [⌊y1⌋, ⌈y2⌉)`
/// intersected with `[0, width) × [0, height)`. Returns `(x0, y0, x1, y1)`, end-exclusive;
/// `x0 == x1` or `y0 == y1` means empty.
pub fn pixel_box(b: &BBox, g: Geometry) -> (u32, u32, u32, u32) {
    let clip = |v: f64, hi: u32| v.clamp(0.0, hi as f64) as u32;
    let x0 = clip(b.x1.floor(), g.width);
    let y0 = clip(b.y1.floor(), g.height);
    let x1 = clip(b.x2.ceil(), g.width).max(x0);
    let y1 = clip(b.y2.ceil(), g.height).max(y0);
    (x0, y0, x1, y1)
}

/// One job per (track, annotated frame), ordered by (t_k, track id).
pub fn plan_jobs(annotations: &Annotations, g: Geometry, cfg: &RpmConfig) -> Vec<JobSpec> {
    let mut jobs = Vec::with_capacity(annotations.frame_count());
    for track in &annotations.tracks {
        let blades = cfg.blades_for(track.class.as_deref());
        for f in &track.frames {
            let (x0, y0, x1, y1) = pixel_box(&f.bbox, g);
            jobs.push(JobSpec {
                meta: JobMeta {
                    track_id: track.id,
                    k: f.k,
                    t_k: frame_time_us(f.k),
                    blades,
                    bbox: f.bbox,
                },
                x0,
                y0,
                x1,
                y1,
            });
        }
    }
    jobs.sort_by_key(|j| (j.meta.t_k, j.meta.track_id));
    jobs
}

/// Largest |t_k| of a planned job, µs (2⁵⁰, ≈ 36 years): with window and look-back under 2³¹
/// µs (`RpmConfig::validate`) every span stays inside what a track buffer stores unclamped.
pub const MAX_PLAN_TIME_US: u64 = 1 << 50;

/// Most pixels a job box may have: its local index `<< 1 | polarity` must fit a `u32`.
pub const MAX_JOB_PIXELS: u64 = 1 << 31;

/// Reject a plan whose job boxes cannot be indexed in a [`JobEvent::pixel`] (a sensor of more
/// than 2³¹ pixels, e.g. `--geometry 65535x65535`, with a box over most of it).
pub fn check_plan(plan: &[JobSpec]) -> crate::error::Result<()> {
    for j in plan {
        // Job spans must lie far inside the ±2⁶¹ µs a kept event stores (the annotation parser
        // already stops at 10⁶ s; this guards annotations built in code).
        if j.meta.t_k.unsigned_abs() > MAX_PLAN_TIME_US {
            return Err(crate::error::Error::Usage(format!(
                "track {} frame {}: frame time {} µs is past the {MAX_PLAN_TIME_US} µs a job may have",
                j.meta.track_id, j.meta.k, j.meta.t_k
            )));
        }
        let pixels = (j.x1 - j.x0) as u64 * (j.y1 - j.y0) as u64;
        if pixels > MAX_JOB_PIXELS {
            return Err(crate::error::Error::Usage(format!(
                "track {} frame {}: box of {}x{} pixels is over the {} pixels a job can index",
                j.meta.track_id,
                j.meta.k,
                j.x1 - j.x0,
                j.y1 - j.y0,
                MAX_JOB_PIXELS
            )));
        }
    }
    Ok(())
}
