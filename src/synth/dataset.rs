//! Writing synthetic sequences in FRED's layout, with ground truth.
//!
//! ```text
//! <out>/<id>/Event/events.raw     EVT 3.0 (header geometry as configured, default 1280×720)
//! <out>/<id>/coordinates.txt      time: x1, y1, x2, y2, id, class   (FRED's formatting, CRLF)
//! <out>/<id>/truth_rpm.csv        k,time_s,track_id,rotor,blades,rpm,mean_rpm
//! <out>/<id>/truth_track.csv      k,time_s,track_id,cx,cy
//! <out>/<id>/scene.json           the drawn scene (drones, paths, RPM models, sensor) and seed
//! <out>/<id>/distractors.csv      kind,id,k,time_s,frequency_hz,x1,y1,x2,y2  (only with lamps or movers)
//! <out>/train_split.txt, test_split.txt   ids written `N/`
//! ```
//! Sequences run in parallel (rayon), each from its own seed `hash(dataset seed, id)`, so the
//! files are the same for any thread count.

use super::limits::{MAX_DRONES, MAX_LAMPS, MAX_MOVERS};
use super::render::GenStats;
use super::rng::hash;
use super::scene::{Scene, SceneConfig};
use super::truth;
use crate::csvio;
use crate::error::{Error, Result};
use crate::events::DEFAULT_BATCH;
use crate::formats::{self, Format};
use crate::fred::annotations::FRAME_PERIOD_US;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// What a dataset holds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DatasetConfig {
    pub sequences: usize,
    pub seed: u64,
    /// Drones per sequence, drawn uniformly from this inclusive range.
    pub drones: (usize, usize),
    /// Scene template (its `drones` field is replaced per sequence).
    pub scene: SceneConfig,
    /// Fraction of sequences in the test split (at least one when there are sequences).
    pub test_fraction: f64,
    /// Lamps and movers per sequence, each drawn uniformly from its inclusive range (the
    /// template's counts are replaced per sequence).
    #[serde(skip_serializing_if = "is_none")]
    pub lamps: (usize, usize),
    #[serde(skip_serializing_if = "is_none")]
    pub movers: (usize, usize),
}

fn is_none(r: &(usize, usize)) -> bool {
    *r == (0, 0)
}

impl Default for DatasetConfig {
    fn default() -> Self {
        DatasetConfig {
            sequences: 4,
            seed: 0,
            drones: (1, 2),
            scene: SceneConfig::default(),
            test_fraction: 0.25,
            lamps: (0, 0),
            movers: (0, 0),
        }
    }
}

/// Most sequences one dataset may hold (FRED has 231).
pub const MAX_SEQUENCES: usize = 10_000;
/// Upper estimate of one drone's event rate at the default spans (measured 1.1–1.3 M ev/s
/// per drone over 10 and 100 drones, 1 s, no noise).
pub const PER_DRONE_RATE: f64 = 2e6;
/// Upper estimate of one lamp's event rate: the largest disc (≈ 5 200 pixels) at 120 Hz,
/// ≈ 5 events per rise and per fall at the default threshold.
pub const PER_LAMP_RATE: f64 = 6e6;
/// Upper estimate of one mover's event rate (a long branch's outline).
pub const PER_MOVER_RATE: f64 = 2e5;
/// Most events per second a dataset's scenes may produce: Prophesee's IMX636 reads out about
/// 1 G ev/s at most; more is not a camera.
pub const MAX_CAMERA_RATE: f64 = 1e9;
/// Most events a whole dataset may hold (≈ 8.6 GB of EVT 3.0 at ~2 bytes per event).
pub const MAX_DATASET_EVENTS: f64 = 4_294_967_296.0;

impl DatasetConfig {
    /// Upper estimate of a sequence's event rate: noise, the hottest hot pixels and the most
    /// drones at [`PER_DRONE_RATE`], capped by the event-rate controller when one is set.
    pub fn peak_rate(&self) -> f64 {
        let se = &self.scene.sensor;
        let r = se.noise_rate
            + se.hot_pixels as f64 * se.hot_rate.1
            + self.drones.1 as f64 * PER_DRONE_RATE
            + self.lamps.1 as f64 * PER_LAMP_RATE
            + self.movers.1 as f64 * PER_MOVER_RATE;
        se.max_rate.map_or(r, |m| r.min(m))
    }

    /// The dataset `rotorcast demo` generates: 4 sequences of 8 s with 1–2 drones of the
    /// 2-blade classes (so `rpm`'s default `--blades 2` applies), drawn small (24–40 px boxes,
    /// as FRED's distant drones) so the whole set is ~30 M events (seed 0: 30.1 M), FRED's
    /// sensor size.
    pub fn demo(seed: u64) -> DatasetConfig {
        use super::scene::DroneClass::*;
        let scene = SceneConfig {
            duration_s: 8.0,
            classes: vec![DjiMini2, DjiMini3, DjiTelloEdu, BetafpvAir75],
            span_px: Some((24.0, 40.0)),
            ..SceneConfig::default()
        };
        DatasetConfig {
            sequences: 4,
            seed,
            drones: (1, 2),
            scene,
            test_fraction: 0.25,
            ..DatasetConfig::default()
        }
    }

    /// Check the scene template (see [`SceneConfig::validate`]), drone range and split.
    pub fn validate(&self) -> Result<()> {
        self.scene.validate()?;
        if self.drones.0 > self.drones.1 || self.drones.1 > MAX_DRONES {
            return Err(Error::Usage(format!(
                "drones {}-{}: need min ≤ max ≤ {MAX_DRONES}",
                self.drones.0, self.drones.1
            )));
        }
        if self.lamps.0 > self.lamps.1 || self.lamps.1 > MAX_LAMPS {
            return Err(Error::Usage(format!(
                "lamps {}-{}: need min ≤ max ≤ {MAX_LAMPS}",
                self.lamps.0, self.lamps.1
            )));
        }
        if self.movers.0 > self.movers.1 || self.movers.1 > MAX_MOVERS {
            return Err(Error::Usage(format!(
                "movers {}-{}: need min ≤ max ≤ {MAX_MOVERS}",
                self.movers.0, self.movers.1
            )));
        }
        if self.scene.sensor.hot_rate.0 > self.scene.sensor.hot_rate.1 {
            let (lo, hi) = self.scene.sensor.hot_rate;
            return Err(Error::Usage(format!("hot-pixel rate {lo}-{hi}: need min ≤ max")));
        }
        if self.sequences > MAX_SEQUENCES {
            return Err(Error::Usage(format!(
                "{} sequences: at most {MAX_SEQUENCES}",
                self.sequences
            )));
        }
        let se = &self.scene.sensor;
        let pixels = self.scene.geometry.width as u64 * self.scene.geometry.height as u64;
        if se.hot_pixels as u64 > pixels / 100 {
            return Err(Error::Usage(format!(
                "{} hot pixels: at most 1 % of the {} sensor's {pixels} pixels ({}); real sensors have far fewer",
                se.hot_pixels,
                self.scene.geometry,
                pixels / 100
            )));
        }
        let rate = self.peak_rate();
        if rate > MAX_CAMERA_RATE {
            return Err(Error::Usage(format!(
                "an estimated {:.2} G events/s ({} drones × ~{:.0} M ev/s, noise, hot pixels) is more than a \
                 camera reads out (≤ {:.0} G ev/s): use fewer drones, less noise or --max-rate",
                rate / 1e9,
                self.drones.1,
                PER_DRONE_RATE / 1e6,
                MAX_CAMERA_RATE / 1e9
            )));
        }
        let events = rate * self.scene.duration_s * self.sequences as f64;
        if events > MAX_DATASET_EVENTS {
            return Err(Error::Usage(format!(
                "an estimated {:.2} G events ({:.1} GB of EVT 3.0) in all: at most {:.1} G events; \
                 use fewer or shorter sequences",
                events / 1e9,
                events * 2.0 / 1e9,
                MAX_DATASET_EVENTS / 1e9
            )));
        }
        if !(0.0..=1.0).contains(&self.test_fraction) {
            return Err(Error::Usage("test fraction must be in [0, 1]".into()));
        }
        Ok(())
    }

    /// The scene of sequence `id`.
    pub fn scene(&self, id: u32) -> Scene {
        let seed = hash(&[self.seed, 0xDA7A, id as u64]);
        let (lo, hi) = self.drones;
        let drones = lo + (hash(&[seed, 0xD2]) % (hi - lo + 1) as u64) as usize;
        let count = |(lo, hi): (usize, usize), key: u64| {
            lo + (hash(&[seed, key]) % (hi - lo + 1) as u64) as usize
        };
        let (lamps, movers) = (count(self.lamps, 0x1A), count(self.movers, 0x30));
        Scene::new(SceneConfig { drones, lamps, movers, ..self.scene.clone() }, seed)
    }

    /// Test ids are the last `max(1, round(n·fraction))` ids; the rest train.
    pub fn split(&self) -> (Vec<u32>, Vec<u32>) {
        let n = self.sequences;
        let n_test =
            if n == 0 { 0 } else { ((n as f64 * self.test_fraction).round() as usize).clamp(1, n) };
        let ids: Vec<u32> = (0..n as u32).collect();
        (ids[..n - n_test].to_vec(), ids[n - n_test..].to_vec())
    }
}

/// What one written sequence holds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SequenceSummary {
    pub id: u32,
    pub dir: PathBuf,
    pub duration_s: f64,
    pub drones: usize,
    /// Class names of the drones, by track id.
    pub classes: Vec<String>,
    pub frames: i64,
    pub boxes: usize,
    pub lamps: usize,
    pub movers: usize,
    pub stats: GenStats,
    /// Events per second over the sequence.
    pub rate: f64,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct DatasetSummary {
    pub root: PathBuf,
    pub sequences: Vec<SequenceSummary>,
    pub train: Vec<u32>,
    pub test: Vec<u32>,
}

impl DatasetSummary {
    pub fn events(&self) -> u64 {
        self.sequences.iter().map(|s| s.stats.events).sum()
    }
}

/// Annotation time of frame k as FRED writes it: `round(k·0.033333, 6)` printed like Python's
/// `repr` (`0.0`, `0.033333`, `0.33333`, `0.299997`).
pub fn fred_time(k: i64) -> String {
    let s = format!("{:.6}", k as f64 * 0.033333);
    let s = s.trim_end_matches('0');
    if s.ends_with('.') {
        format!("{s}0")
    } else {
        s.to_string()
    }
}

/// A coordinate as FRED's files print whole-pixel floats (`511.0`).
fn fred_float(v: f64) -> String {
    let s = format!("{v}");
    if s.contains('.') {
        s
    } else {
        format!("{s}.0")
    }
}

fn write_text(path: &Path, text: &[u8]) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::write(path, e))
}

/// A row of `truth_rpm.csv`: one rotor of a drone at frame `k`.
#[derive(serde::Serialize)]
struct RpmRow<'a> {
    k: i64,
    time_s: &'a str,
    track_id: u32,
    rotor: usize,
    blades: u32,
    #[serde(serialize_with = "csvio::fixed::<3, _>")]
    rpm: f64,
    #[serde(serialize_with = "csvio::fixed::<3, _>")]
    mean_rpm: f64,
}

/// A row of `truth_track.csv`: a drone's centre at frame `k`.
#[derive(serde::Serialize)]
struct TrackRow<'a> {
    k: i64,
    time_s: &'a str,
    track_id: u32,
    #[serde(serialize_with = "csvio::fixed::<4, _>")]
    cx: f64,
    #[serde(serialize_with = "csvio::fixed::<4, _>")]
    cy: f64,
}

/// `coordinates.txt`, `truth_rpm.csv` and `truth_track.csv` of a scene, and `distractors.csv`
/// when it has lamps or movers. Returns the number of annotated boxes: a drone out of view
/// at a frame has no line in any of the files (as in FRED's annotations).
pub fn write_truth(dir: &Path, scene: &Scene) -> Result<usize> {
    let (rpm_path, track_path) = (dir.join("truth_rpm.csv"), dir.join("truth_track.csv"));
    let mut coords = String::new();
    let mut rpm = csvio::writer();
    let mut track = csvio::writer();
    rpm.write_record(truth::RPM_COLUMNS).map_err(csvio::write_err(&rpm_path))?;
    track.write_record(truth::TRACK_COLUMNS).map_err(csvio::write_err(&track_path))?;
    let mut boxes = 0;
    for k in 0..scene.frames() {
        let time = fred_time(k);
        for d in scene.truth_at(k) {
            let Some(b) = d.bbox else { continue };
            boxes += 1;
            let _ = write!(
                coords,
                "{time}: {}, {}, {}, {}, {}, {}\r\n",
                fred_float(b.x1),
                fred_float(b.y1),
                fred_float(b.x2),
                fred_float(b.y2),
                fred_float(d.track_id as f64),
                d.class.name()
            );
            let mean_rpm = d.mean_rpm();
            for (rotor, &v) in d.rotor_rpm.iter().enumerate() {
                let row = RpmRow {
                    k,
                    time_s: &time,
                    track_id: d.track_id,
                    rotor,
                    blades: d.blades,
                    rpm: v,
                    mean_rpm,
                };
                rpm.serialize(row).map_err(csvio::write_err(&rpm_path))?;
            }
            let row =
                TrackRow { k, time_s: &time, track_id: d.track_id, cx: d.center.0, cy: d.center.1 };
            track.serialize(row).map_err(csvio::write_err(&track_path))?;
        }
    }
    write_text(&dir.join("coordinates.txt"), coords.as_bytes())?;
    write_text(&rpm_path, &csvio::finish(rpm, &rpm_path)?)?;
    write_text(&track_path, &csvio::finish(track, &track_path)?)?;
    if !scene.lamps.is_empty() || !scene.movers.is_empty() {
        let path = dir.join("distractors.csv");
        write_text(&path, &distractors_csv(scene, &path)?)?;
    }
    Ok(boxes)
}

/// A row of `distractors.csv`.
#[derive(serde::Serialize)]
struct DistractorRow<'a> {
    kind: &'a str,
    id: u32,
    k: Option<i64>,
    time_s: Option<String>,
    #[serde(serialize_with = "csvio::display_opt")]
    frequency_hz: Option<f64>,
    #[serde(serialize_with = "fred_float_cell")]
    x1: f64,
    #[serde(serialize_with = "fred_float_cell")]
    y1: f64,
    #[serde(serialize_with = "fred_float_cell")]
    x2: f64,
    #[serde(serialize_with = "fred_float_cell")]
    y2: f64,
}

fn fred_float_cell<S: serde::Serializer>(v: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&fred_float(*v))
}

/// `distractors.csv`: one row per lamp (static: `k` and `time_s` empty, `frequency_hz` its
/// flicker frequency), one row per mover per frame where it is in view (`frequency_hz`
/// empty). Boxes are whole pixels `[x1, x2) × [y1, y2)`, clipped to the sensor, covering every
/// pixel the distractor can fire.
/// `path` only names the file in errors.
pub fn distractors_csv(scene: &Scene, path: &Path) -> Result<Vec<u8>> {
    let g = scene.config.geometry;
    let mut w = csvio::writer();
    w.write_record(truth::DISTRACTOR_COLUMNS).map_err(csvio::write_err(path))?;
    let mut row = |kind: &str,
                   id: u32,
                   k: Option<i64>,
                   frequency_hz: Option<f64>,
                   b: crate::fred::annotations::BBox| {
        let time_s = k.map(fred_time);
        w.serialize(DistractorRow {
            kind,
            id,
            k,
            time_s,
            frequency_hz,
            x1: b.x1,
            y1: b.y1,
            x2: b.x2,
            y2: b.y2,
        })
        .map_err(csvio::write_err(path))
    };
    for l in &scene.lamps {
        if let Some(b) = l.bbox(g) {
            row("lamp", l.id, None, Some(l.flicker_hz()), b)?;
        }
    }
    for k in 0..scene.frames() {
        let t = (k * FRAME_PERIOD_US) as f64 * 1e-6;
        for m in &scene.movers {
            if let Some(b) = m.bbox(t, g) {
                row(m.kind(), m.id, Some(k), None, b)?;
            }
        }
    }
    csvio::finish(w, path)
}

/// Write one sequence folder `<root>/<id>/`; `progress` gets simulated µs as they are done.
pub fn write_sequence(
    root: &Path,
    id: u32,
    scene: &Scene,
    progress: &mut dyn FnMut(i64),
) -> Result<SequenceSummary> {
    let dir = root.join(id.to_string());
    let ev_dir = dir.join("Event");
    std::fs::create_dir_all(&ev_dir).map_err(|e| Error::write(&ev_dir, e))?;
    let boxes = write_truth(&dir, scene)?;
    let json = serde_json::to_string_pretty(scene)
        .map_err(|e| Error::Runtime(format!("scene.json: {e}")))?;
    write_text(&dir.join("scene.json"), json.as_bytes())?;
    let raw = ev_dir.join("events.raw");
    let mut sink = formats::create(&raw, Format::Evt3, scene.config.geometry)?;
    let stats = scene.write_events(&mut *sink, DEFAULT_BATCH, progress)?;
    sink.finish()?;
    let duration_s = scene.duration_us() as f64 * 1e-6;
    Ok(SequenceSummary {
        id,
        dir,
        duration_s,
        drones: scene.drones.len(),
        classes: scene.drones.iter().map(|d| d.class.name().to_string()).collect(),
        frames: scene.frames(),
        boxes,
        lamps: scene.lamps.len(),
        movers: scene.movers.len(),
        stats,
        rate: stats.events as f64 / duration_s,
    })
}

/// Write a whole dataset (sequences in parallel) plus its split files.
pub fn write_dataset(root: &Path, cfg: &DatasetConfig) -> Result<DatasetSummary> {
    write_dataset_with_progress(root, cfg, &|_| {})
}

/// As [`write_dataset`]; `progress` gets simulated µs from all sequences as they are done
/// (total: `sequences · duration`).
///
/// Everything is written into a temporary folder beside `root`, renamed to `root` at the end
/// (`root` must then be absent or empty): a failed or interrupted run leaves no partial dataset.
pub fn write_dataset_with_progress(
    root: &Path,
    cfg: &DatasetConfig,
    progress: &(dyn Fn(i64) + Sync),
) -> Result<DatasetSummary> {
    cfg.validate()?;
    let parent = match root.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(parent).map_err(|e| Error::write(parent, e))?;
    // Dropped (and removed) on any error below.
    let tmp = tempfile::Builder::new()
        .prefix(".rotorcast-synth-")
        .tempdir_in(parent)
        .map_err(|e| Error::write(parent, e))?;
    let work = tmp.path().to_path_buf();
    let mut sequences = (0..cfg.sequences as u32)
        .into_par_iter()
        .map(|id| write_sequence(&work, id, &cfg.scene(id), &mut |us| progress(us)))
        .collect::<Result<Vec<_>>>()?;
    let (train, test) = cfg.split();
    for (name, ids) in [("train_split.txt", &train), ("test_split.txt", &test)] {
        let path = work.join(name);
        let mut f = std::fs::File::create(&path).map_err(|e| Error::write(&path, e))?;
        for id in ids.iter() {
            writeln!(f, "{id}/").map_err(|e| Error::write(&path, e))?;
        }
    }
    // rename(2) replaces an empty folder; a non-empty one is an error and the work is removed.
    std::fs::rename(&work, root).map_err(|e| Error::write(root, e))?;
    // Renamed away: nothing left for the guard to remove.
    let _ = tmp.keep();
    for s in &mut sequences {
        if let Ok(rel) = s.dir.strip_prefix(&work) {
            s.dir = root.join(rel);
        }
    }
    Ok(DatasetSummary { root: root.to_path_buf(), sequences, train, test })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_print_like_freds_files() {
        assert_eq!(fred_time(0), "0.0");
        assert_eq!(fred_time(1), "0.033333");
        assert_eq!(fred_time(9), "0.299997");
        assert_eq!(fred_time(10), "0.33333");
        assert_eq!(fred_time(300), "9.9999");
        assert_eq!(fred_time(406), "13.533198");
        assert_eq!(fred_float(511.0), "511.0");
        assert_eq!(fred_float(1280.0), "1280.0");
    }
}
