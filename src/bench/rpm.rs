//! Throughput of the whole RPM stage (job building + per-job stages + estimator) on a synthetic
//! sequence with FRED-like rates, for `rotorcast bench` and `benches/rpm.rs`.
//!
//! The scene is generated into memory first (not timed); the timed part streams it through a
//! [`VecSource`] (batch copies, as a decoder would hand out) into [`estimate_sequence_with`].

use super::accuracy::{scene_annotations, scene_config};
use crate::error::{Error, Result};
use crate::events::{EventBatch, VecSource};
use crate::fred::annotations::Annotations;
use crate::rpm::{estimate_sequence_with, RpmConfig, RpmMethod};
use crate::synth::{Scene, SceneConfig, SensorConfig};
use std::time::Instant;

/// What to measure.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Simulated seconds.
    pub seconds: f64,
    pub drones: usize,
    /// Uniform background events/s over the sensor (FRED's recordings are dominated by
    /// background activity; with the drones this gives ≈ 2 M events/s, a mid FRED rate).
    pub background_rate: f64,
    pub seed: u64,
    pub threads: Vec<usize>,
    pub methods: Vec<RpmMethod>,
    /// Timed runs per setting; the best is reported.
    pub repeats: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            seconds: 4.0,
            drones: 2,
            background_rate: 1.5e6,
            seed: 11,
            threads: vec![1, 2],
            methods: vec![RpmMethod::Paper, RpmMethod::Refined],
            repeats: 3,
        }
    }
}

/// A generated bench input.
pub struct BenchInput {
    pub scene: Scene,
    pub events: EventBatch,
    pub annotations: Annotations,
    pub config: RpmConfig,
}

impl BenchInput {
    pub fn generate(o: &BenchOptions) -> BenchInput {
        let sensor = SensorConfig { noise_rate: o.background_rate, ..SensorConfig::default() };
        let cfg = SceneConfig {
            duration_s: o.seconds,
            drones: o.drones,
            sensor,
            ..SceneConfig::default()
        };
        let scene = Scene::new(cfg, o.seed);
        let events = scene.events(0, scene.duration_us() + 1);
        let annotations = scene_annotations(&scene);
        let config = scene_config(&scene, &RpmConfig::default());
        BenchInput { scene, events, annotations, config }
    }

    /// One timed pass; returns (seconds, events assigned to jobs).
    pub fn run_once(&self, method: RpmMethod) -> Result<(f64, u64)> {
        let mut src = VecSource::new(self.scene.config.geometry, self.events.clone(), vec![]);
        let t0 = Instant::now();
        let (rows, stats) =
            estimate_sequence_with(&mut src, &self.annotations, &self.config, method, &mut |_| {})?;
        let dt = t0.elapsed().as_secs_f64();
        if rows.len() != self.annotations.frame_count() {
            return Err(Error::Runtime("bench: a job lost its row".into()));
        }
        Ok((dt, stats.events_assigned))
    }
}

/// One measured setting.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchFigure {
    pub method: RpmMethod,
    pub threads: usize,
    pub events: u64,
    pub jobs: usize,
    /// Event copies made into jobs (windows overlap ≈ 3.8×).
    pub assigned: u64,
    /// Best wall time of the repeats.
    pub seconds: f64,
    pub events_per_s: f64,
}

/// Generate the input and time every (method, threads) setting in a local rayon pool.
pub fn run(o: &BenchOptions) -> Result<Vec<BenchFigure>> {
    let input = BenchInput::generate(o);
    let mut out = Vec::new();
    for &method in &o.methods {
        for &threads in &o.threads {
            let pool = crate::bench::thread_pool(threads)?;
            let mut best = f64::INFINITY;
            let mut assigned = 0;
            for _ in 0..o.repeats.max(1) {
                let (dt, a) = pool.install(|| input.run_once(method))?;
                best = best.min(dt);
                assigned = a;
            }
            let events = input.events.len() as u64;
            out.push(BenchFigure {
                method,
                threads,
                events,
                jobs: input.annotations.frame_count(),
                assigned,
                seconds: best,
                events_per_s: events as f64 / best,
            });
        }
    }
    Ok(out)
}

/// Which reader a host-side or whole-stage run decodes the bench input with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Reader {
    /// The sequential EVT 3.0 reader with reading and job building in turn: the code before
    /// parallel decoding (kept callable to compare in one run).
    Evt3Sequential,
    /// The parallel EVT 3.0 reader (`formats::open`), decoding overlapped with job building.
    Evt3Parallel,
    /// The HDF5 (ECF) reader, chunks decompressed in parallel.
    Hdf5,
}

/// The bench input encoded as files: EVT 3.0 bytes in memory and an HDF5 file on disk.
pub struct EncodedInput {
    pub evt3: Vec<u8>,
    _dir: tempfile::TempDir,
    pub hdf5: std::path::PathBuf,
}

impl EncodedInput {
    pub fn new(input: &BenchInput) -> Result<EncodedInput> {
        use crate::formats::{self, Format};
        let g = input.scene.config.geometry;
        let evt3 = formats::encode_to_vec(Format::Evt3, g, &input.events, &[])?;
        let dir = tempfile::tempdir().map_err(|e| Error::write(std::env::temp_dir(), e))?;
        let hdf5 = dir.path().join("bench.hdf5");
        let mut sink = formats::hdf5::create(&hdf5, g)?;
        crate::events::EventSink::write_batch(&mut sink, &input.events)?;
        crate::events::EventSink::finish(Box::new(sink))?;
        Ok(EncodedInput { evt3, _dir: dir, hdf5 })
    }

    pub fn open(&self, reader: Reader) -> Result<Box<dyn crate::events::EventSource>> {
        use crate::formats::{self, OpenOptions};
        let label = std::path::Path::new("<bench>.raw");
        let opts = OpenOptions::default();
        Ok(match reader {
            Reader::Evt3Sequential => {
                Box::new(SeqPlain(formats::open_bytes(label, self.evt3.clone(), &opts)?))
            }
            Reader::Evt3Parallel => formats::open_parallel(
                label,
                std::io::Cursor::new(self.evt3.clone()),
                &opts,
                formats::parallel::CHUNK_BYTES,
                0,
            )?,
            Reader::Hdf5 => formats::open(&self.hdf5, &opts)?,
        })
    }
}

/// A seekable source as a plain one.
struct SeqPlain(Box<dyn crate::formats::SeekableSource>);

impl crate::events::EventSource for SeqPlain {
    fn geometry(&self) -> crate::events::Geometry {
        self.0.geometry()
    }
    fn next_batch(&mut self, b: &mut EventBatch, max: usize) -> Result<bool> {
        self.0.next_batch(b, max)
    }
    fn take_triggers(&mut self) -> Vec<crate::events::Trigger> {
        self.0.take_triggers()
    }
    fn stats(&self) -> crate::events::DecodeStats {
        self.0.stats()
    }
}

/// The host side alone: decode and build every job batch, no stages. `overlap` decodes the next
/// batch while the builder takes the current one (as [`estimate_sequence_with`] does); without
/// it the two run in turn (the loop before parallel decoding). Returns the build counters.
pub fn host_side(
    source: &mut dyn crate::events::EventSource,
    annotations: &Annotations,
    cfg: &RpmConfig,
    overlap: bool,
) -> Result<crate::rpm::BuildStats> {
    crate::rpm::for_each_batch(source, annotations, cfg, overlap, &mut |b| {
        std::hint::black_box(&b);
        Some(b)
    })
}

/// What a host-side figure times.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum HostWork {
    /// Decoding alone (the source drained, nothing built): the ceiling of the host side.
    Decode,
    /// Decode + job building, no stages.
    HostSide,
    /// The whole RPM stage (paper method).
    Stages,
    /// The machine check: `threads` independent copies of 1-thread decoding at once (each on
    /// its own 1-thread pool), against one alone. On a shared or virtual machine the cores
    /// that are really there vary; the ratio of this row to its baseline is how many the
    /// other rows had, and bounds what more threads can show.
    Copies,
}

/// Wall time of `copies` independent 1-thread decodings of the EVT 3.0 input at once, each on
/// its own thread and 1-thread pool (each must see all `n` events); opening them is not timed:
/// all start together after a barrier, and the slowest sets the time.
fn decode_copies(enc: &EncodedInput, copies: usize, n: u64) -> Result<f64> {
    let start = std::sync::Barrier::new(copies);
    let runs: Vec<Result<(f64, u64)>> = std::thread::scope(|s| {
        let runs: Vec<_> = (0..copies)
            .map(|_| {
                s.spawn(|| -> Result<(f64, u64)> {
                    let pool = crate::bench::thread_pool(1)?;
                    pool.install(|| {
                        let src = enc.open(Reader::Evt3Parallel);
                        // Every copy passes the barrier, also one that failed to open.
                        start.wait();
                        let mut src = src?;
                        let t0 = Instant::now();
                        let got = crate::bench::drain(src.as_mut())?;
                        Ok((t0.elapsed().as_secs_f64(), got))
                    })
                })
            })
            .collect();
        runs.into_iter()
            .map(|r| {
                r.join().unwrap_or_else(|_| {
                    Err(Error::Runtime("bench: a decoding copy panicked".into()))
                })
            })
            .collect()
    });
    let mut slowest: f64 = 0.0;
    for r in runs {
        let (dt, got) = r?;
        if got != n {
            return Err(Error::Runtime(format!("bench: a decoding copy read {got} of {n} events")));
        }
        slowest = slowest.max(dt);
    }
    Ok(slowest)
}

/// One host-side or whole-stage figure.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HostFigure {
    pub reader: Reader,
    pub work: HostWork,
    pub threads: usize,
    /// Job building with the scalar loops although the CPU has the vector ones (the baseline of
    /// `rpm::jobs::box_filter`'s loops, measured in the same run).
    pub scalar_loops: bool,
    pub events: u64,
    /// Best wall time of the repeats.
    pub seconds: f64,
}

/// Decoding alone, the host side (decode + job building) and the whole paper-method stage
/// from encoded files, for each reader and thread count, best of `o.repeats`.
pub fn run_host(o: &BenchOptions) -> Result<Vec<HostFigure>> {
    let input = BenchInput::generate(o);
    let enc = EncodedInput::new(&input)?;
    let n = input.events.len() as u64;
    let mut out = Vec::new();
    let vector = crate::rpm::jobs::box_filter::vector_loops();
    // The loops as they were, also when a run below returns early with an error.
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            crate::rpm::jobs::box_filter::set_vector_loops(self.0);
        }
    }
    let _restore = Restore(vector);
    // One copy alone (the baseline), then one per thread of the largest setting.
    let most = o.threads.iter().copied().max().unwrap_or(1);
    for copies in std::iter::once(1).chain((most > 1).then_some(most)) {
        let mut best = f64::INFINITY;
        for _ in 0..o.repeats.max(1) {
            best = best.min(decode_copies(&enc, copies, n)?);
        }
        out.push(HostFigure {
            reader: Reader::Evt3Parallel,
            work: HostWork::Copies,
            threads: copies,
            scalar_loops: false,
            events: n * copies as u64,
            seconds: best,
        });
    }
    for work in [HostWork::Decode, HostWork::HostSide, HostWork::Stages] {
        for reader in [Reader::Evt3Sequential, Reader::Evt3Parallel, Reader::Hdf5] {
            // The host side of the current readers also with the scalar loops, where the
            // vector ones run.
            let loops: &[bool] =
                if vector && work == HostWork::HostSide && reader != Reader::Evt3Sequential {
                    &[false, true]
                } else {
                    &[false]
                };
            for (&threads, &scalar_loops) in
                o.threads.iter().flat_map(|t| loops.iter().map(move |l| (t, l)))
            {
                crate::rpm::jobs::box_filter::set_vector_loops(vector && !scalar_loops);
                let pool = crate::bench::thread_pool(threads)?;
                let mut best = f64::INFINITY;
                for _ in 0..o.repeats.max(1) {
                    let dt = pool.install(|| -> Result<f64> {
                        let mut src = enc.open(reader)?;
                        let t0 = Instant::now();
                        let seen = match work {
                            // (A machine-check copy is this decoding too, run by decode_copies.)
                            HostWork::Decode | HostWork::Copies => {
                                crate::bench::drain(src.as_mut())?
                            }
                            HostWork::HostSide => {
                                host_side(
                                    src.as_mut(),
                                    &input.annotations,
                                    &input.config,
                                    reader != Reader::Evt3Sequential,
                                )?
                                .events_seen
                            }
                            HostWork::Stages => {
                                let (rows, s) = estimate_sequence_with(
                                    src.as_mut(),
                                    &input.annotations,
                                    &input.config,
                                    RpmMethod::Paper,
                                    &mut |_| {},
                                )?;
                                std::hint::black_box(rows);
                                s.events_seen
                            }
                        };
                        let dt = t0.elapsed().as_secs_f64();
                        if seen != n {
                            return Err(Error::Runtime(format!(
                                "bench: {reader:?} read {seen} of {n} events"
                            )));
                        }
                        Ok(dt)
                    })?;
                    best = best.min(dt);
                }
                out.push(HostFigure {
                    reader,
                    work,
                    threads,
                    scalar_loops,
                    events: n,
                    seconds: best,
                });
            }
        }
    }
    Ok(out)
}
