//! Every parameter of event-only detection (docs/method.md, "Event-only detection"), in one
//! JSON-serialisable struct that `rotorcast detect --config FILE` reads. Missing fields take
//! the defaults below; unknown fields are an error (a typo must not be silently ignored).

use crate::error::{Error, Result};
use std::path::Path;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectConfig {
    /// Frames (33 333 µs blocks) in the sliding window that ends at `t_k`. 3 = 100 ms, the
    /// window of the RPM method: at a 2-blade 4000 RPM hover (133 Hz) a pixel sees 13 blade
    /// passages, enough to call its period steady.
    pub window_frames: u32,
    /// Blade-pass band, Hz. 60 Hz: a 2-blade propeller at 1800 RPM, below every multirotor in
    /// flight (FRED's DJI Minis hover near 190 Hz). 2000 Hz: a 3-blade propeller at 40 000
    /// RPM, above the fastest small FPV drones (≤ 1500 Hz). Mains flicker (100/120 Hz) lies
    /// inside the band on purpose: it is told apart by its phase, not its frequency.
    pub min_hz: f64,
    pub max_hz: f64,
    /// Two successive periods of a pixel agree ("steady pair") when they differ by at most this
    /// fraction of the earlier one. 0.15: a rotor's speed changes far less from one blade to the
    /// next; burst-start jitter of ±τ/6 (τ ≤ 200 µs the edge crossing time) is < 7 % at 1.5 kHz.
    pub steady_tolerance: f64,
    /// A candidate pixel has at least this many in-band periods in the window. 2 (three blade
    /// passages, of which the second period must agree with the first to be steady) keeps
    /// pixels that a fast drone's disc reached only ~10 ms ago (a 190 Hz rotor, 300 px/s), so
    /// the box's leading edge lags by about 3 px; random events rarely give two agreeing
    /// periods at one pixel, and hot pixels that do are rejected by their neighbours.
    pub min_periods: u32,
    /// ... and at least this fraction of them steady. Random events (noise, hot pixels, moving
    /// edges) give steady pairs at a rate of about 2·tolerance; blade passages nearly always.
    pub min_steady_fraction: f64,
    /// ... and its last period ended at most this many of its own mean periods before `t_k`:
    /// the disc covers it now, not only earlier in the window (a moving drone leaves a trail of
    /// pixels with good statistics behind it; 3 periods allow two missed passages).
    pub recent_periods: f64,
    /// Hot-pixel rejection: a candidate is kept only when its 8 neighbours together have at
    /// least this share of its own period count. A rotor pixel's neighbours are rotor pixels
    /// with similar counts; a hot pixel's neighbours are quiet.
    pub hot_neighbour_share: f64,
    /// Side of the activity tiles, px, a power of two: per window slot, the tiles where a period
    /// was recorded, so that a frame's evaluation visits only the active part of the sensor.
    pub tile_px: u32,
    /// Side of the clustering cells, px: candidate pixels are joined into discs by 8-connected
    /// components of the cells that hold one. 4 bridges the holes of a disc (hub, the arm's
    /// shadow, pixels with noise) without joining drones drawn ≥ 8 px apart.
    pub cell_px: u32,
    /// A disc (component) needs this many candidate pixels; smaller ones are dropped (isolated
    /// hot pixels, speckle). A rotor of a 24 px drone seen at 45° has ~40.
    pub min_disc_pixels: u32,
    /// Flicker rejection: a disc whose phase coherence (resultant length of the pixels' blade
    /// phases at its mean period, 0…1) is at least this is a lamp, not a rotor. A lamp's pixels
    /// switch together (≈ 0.9–1); a rotor's phase turns with the angle around its hub (≈ 0–0.3).
    pub coherence_max: f64,
    /// The disc-level flicker test needs this many pixels; smaller discs are tested with their
    /// drone. 40: `N` random phases have `R ≈ 1/√N`, which is 0.16 at 40 but can reach 0.6 at
    /// 8–15 pixels (a fast drone's partly steady disc), while the smallest lamp worth a
    /// detection covers a disc of 3–4 px radius (~40 px).
    pub coherence_min_pixels: u32,
    /// Discs are grouped into one drone when the gap between their boxes is at most this many
    /// times the longer side of the larger disc (a drone's rotors sit less than half a disc
    /// apart; separate drones are usually much further) ...
    pub group_gap: f64,
    /// ... and their mean frequencies differ by at most this fraction of the higher one (the
    /// rotors of one drone turn within ±30 % of each other, even in a manoeuvre).
    pub group_freq_tolerance: f64,
    /// A drone needs this many candidate pixels over its discs.
    pub min_drone_pixels: u32,
    /// Frame-to-frame association of drone boxes.
    pub track: TrackerConfig,
}

/// Tracking parameters (the detection's tracker, not the forecasting filters).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// A detection may continue a track when the IoU with the track's predicted box is at
    /// least this ...
    pub iou_gate: f64,
    /// ... or its centre lies within this many times the predicted box's longer side of the
    /// predicted centre (small, fast drones move more than their size between frames rarely,
    /// but their boxes then do not overlap).
    pub centre_gate: f64,
    /// A track is reported (gets an id) after this many consecutive matched frames; the frames
    /// before are then reported too. 3 frames (100 ms): a flash of coherent-looking speckle
    /// rarely survives three independent windows.
    pub birth_hits: u32,
    /// A confirmed track ends after this many consecutive frames without a match (a drone
    /// hidden briefly keeps its id).
    pub death_misses: u32,
    /// Weight of a new velocity measurement (centre step per frame) in the track's velocity,
    /// 0…1 (an exponential average: one noisy box does not throw the prediction off).
    pub velocity_gain: f64,
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            window_frames: 3,
            min_hz: 60.0,
            max_hz: 2000.0,
            steady_tolerance: 0.15,
            min_periods: 2,
            min_steady_fraction: 0.5,
            recent_periods: 3.0,
            hot_neighbour_share: 0.5,
            tile_px: 8,
            cell_px: 4,
            min_disc_pixels: 12,
            coherence_max: 0.6,
            coherence_min_pixels: 40,
            group_gap: 0.5,
            group_freq_tolerance: 0.3,
            min_drone_pixels: 24,
            track: TrackerConfig::default(),
        }
    }
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            iou_gate: 0.1,
            centre_gate: 1.0,
            birth_hits: 3,
            death_misses: 5,
            velocity_gain: 0.5,
        }
    }
}

/// Longest window accepted, frames (1 s): the per-pixel statistics keep one slot per frame.
pub const MAX_WINDOW_FRAMES: u32 = 30;

impl DetectConfig {
    /// Read a configuration file (JSON); missing fields take the defaults.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
        let cfg: DetectConfig =
            serde_json::from_str(&text).map_err(|e| Error::parse(path, e.line(), e.to_string()))?;
        cfg.validate().map_err(|msg| Error::parse(path, 1, msg))?;
        Ok(cfg)
    }

    /// Check every parameter; the message names the bad one.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        if !(1..=MAX_WINDOW_FRAMES).contains(&self.window_frames) {
            return Err(format!(
                "window_frames must be 1…{MAX_WINDOW_FRAMES}, got {}",
                self.window_frames
            ));
        }
        // Periods are whole µs below 2^16 (they are kept in 16 bits per pixel).
        if !(self.min_hz >= 16.0 && self.min_hz < self.max_hz && self.max_hz <= 100_000.0) {
            return Err(format!(
                "need 16 ≤ min_hz < max_hz ≤ 100000, got {} and {}",
                self.min_hz, self.max_hz
            ));
        }
        if !(self.steady_tolerance > 0.0 && self.steady_tolerance <= 1.0) {
            return Err(format!(
                "steady_tolerance must be in (0, 1], got {}",
                self.steady_tolerance
            ));
        }
        if !(1..=1000).contains(&self.min_periods) {
            return Err(format!("min_periods must be 1…1000, got {}", self.min_periods));
        }
        if !unit(self.min_steady_fraction)
            || !unit(self.coherence_max)
            || !unit(self.group_freq_tolerance)
        {
            return Err(
                "min_steady_fraction, coherence_max and group_freq_tolerance must be in [0, 1]"
                    .into(),
            );
        }
        // ≤ 50 keeps `mean period · recent_permille` below 2^32 (16-bit periods, 32-bit products).
        if !(self.recent_periods > 0.0 && self.recent_periods <= 50.0) {
            return Err(format!("recent_periods must be in (0, 50], got {}", self.recent_periods));
        }
        if !(self.hot_neighbour_share >= 0.0 && self.hot_neighbour_share <= 8.0) {
            return Err(format!(
                "hot_neighbour_share must be in [0, 8], got {}",
                self.hot_neighbour_share
            ));
        }
        if !(self.tile_px.is_power_of_two()
            && self.tile_px <= 256
            && (1..=64).contains(&self.cell_px))
        {
            return Err(format!(
                "tile_px must be a power of two ≤ 256 and cell_px 1…64, got {} and {}",
                self.tile_px, self.cell_px
            ));
        }
        if !(self.group_gap >= 0.0 && self.group_gap <= 10.0) {
            return Err(format!("group_gap must be in [0, 10], got {}", self.group_gap));
        }
        let t = &self.track;
        if !(unit(t.iou_gate) && (0.0..=10.0).contains(&t.centre_gate) && unit(t.velocity_gain)) {
            return Err("track.iou_gate and track.velocity_gain must be in [0, 1], track.centre_gate in [0, 10]".into());
        }
        if !(1..=100).contains(&t.birth_hits) || !(1..=1000).contains(&t.death_misses) {
            return Err(format!(
                "track.birth_hits must be 1…100 and track.death_misses 1…1000, got {} and {}",
                t.birth_hits, t.death_misses
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_json() {
        let c = DetectConfig::default();
        c.validate().unwrap();
        let text = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<DetectConfig>(&text).unwrap(), c);
    }

    #[test]
    fn missing_fields_take_defaults_and_unknown_ones_are_refused() {
        let c: DetectConfig =
            serde_json::from_str(r#"{"min_hz": 80, "track": {"birth_hits": 2}}"#).unwrap();
        assert_eq!(
            (c.min_hz, c.max_hz, c.track.birth_hits, c.track.death_misses),
            (80.0, 2000.0, 2, 5)
        );
        assert!(serde_json::from_str::<DetectConfig>(r#"{"min_hz_typo": 80}"#).is_err());
        let bad = DetectConfig { min_hz: 3000.0, ..DetectConfig::default() };
        assert!(bad.validate().unwrap_err().contains("min_hz"));
    }
}
