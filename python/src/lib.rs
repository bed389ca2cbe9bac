//! `rotorcast._rotorcast`: the native half of the Python module. It wraps the library: event
//! files are decoded by `rotorcast::formats`, RPM by `rotorcast::cli::rpm::estimate` and
//! scores by the `eval` command's own code, so Python and the command line give the same
//! numbers. The Python half (`python/rotorcast/__init__.py`) gives the functions their
//! signatures, builds numpy arrays and turns errors into `rotorcast.Error` subclasses.
//!
//! Every long call runs on a worker thread without the GIL; the calling thread waits and, on
//! the main thread, polls for signals, so Ctrl-C asks the library to stop
//! (`rotorcast::cancel`) and raises `KeyboardInterrupt` once the worker has returned.

use numpy::PyArray1;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::types::PyList;
use rotorcast::cli::{Cli, Command, GlobalOpts};
use rotorcast::events::{EventBatch, EventSource, DEFAULT_BATCH};
use rotorcast::formats::{self, OpenOptions};
use rotorcast::Error;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::Duration;

pyo3::create_exception!(
    _rotorcast,
    NativeError,
    pyo3::exceptions::PyException,
    "An error of the rotorcast library: (message, exit code, path or None, location or None)."
);

/// Bytes per event in the arrays: faery's packed dtype `t` u64, `x` u16, `y` u16, `on` bool.
const EVENT_BYTES: usize = 13;

fn native_error(e: Error) -> PyErr {
    if matches!(e, Error::Cancelled) {
        return PyKeyboardInterrupt::new_err("cancelled");
    }
    let (path, location) = match e.location() {
        Some((p, l)) => (Some(p.display().to_string()), (!l.is_empty()).then_some(l)),
        None => (None, None),
    };
    NativeError::new_err((e.to_string(), e.exit_code(), path, location))
}

/// Calls of `interruptible` in progress: the cancel request is withdrawn when the last returns.
static RUNNING: AtomicUsize = AtomicUsize::new(0);

/// Run `work` on a worker thread (in a pool of `threads` when given) without the GIL. While it
/// runs, a signal handler that raises (Ctrl-C) requests cancellation; its exception is raised
/// once the worker has stopped.
fn interruptible<T: Send>(
    py: Python<'_>,
    threads: Option<usize>,
    work: impl FnOnce() -> rotorcast::Result<T> + Send,
) -> PyResult<T> {
    let pool = match threads {
        Some(0) => {
            return Err(NativeError::new_err((
                "threads must be at least 1".to_string(),
                2,
                None::<String>,
                None::<String>,
            )))
        }
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| PyRuntimeError::new_err(format!("cannot start {n} threads: {e}")))?,
        ),
        None => None,
    };
    RUNNING.fetch_add(1, Ordering::SeqCst);
    let (result, interrupt) = py.detach(|| {
        std::thread::scope(|scope| {
            let (done_tx, done_rx) = mpsc::channel::<()>();
            let worker = scope.spawn(move || {
                let r = match &pool {
                    Some(p) => p.install(work),
                    None => work(),
                };
                let _ = done_tx.send(());
                r
            });
            let mut interrupt = None;
            while let Err(mpsc::RecvTimeoutError::Timeout) =
                done_rx.recv_timeout(Duration::from_millis(50))
            {
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        rotorcast::cancel::request();
                        interrupt = Some(e);
                    }
                }
            }
            (worker.join(), interrupt)
        })
    });
    if RUNNING.fetch_sub(1, Ordering::SeqCst) == 1 {
        rotorcast::cancel::clear();
    }
    if let Some(e) = interrupt {
        return Err(e);
    }
    match result {
        Ok(r) => r.map_err(native_error),
        Err(_) => {
            Err(PyRuntimeError::new_err("rotorcast: internal error (a worker thread panicked)"))
        }
    }
}

/// How files are opened, from the keyword arguments the Python functions share.
fn open_options(
    geometry: Option<&str>,
    time_shift: bool,
    event_time_offset_us: Option<i64>,
    strict: bool,
) -> PyResult<OpenOptions> {
    let usage = |msg: String| NativeError::new_err((msg, 2, None::<String>, None::<String>));
    let geometry = geometry
        .map(|g| rotorcast::cli::info::geometry_arg(g).map_err(|e| usage(format!("geometry: {e}"))))
        .transpose()?;
    let bound = rotorcast::cli::MAX_TIME_OFFSET_US;
    if let Some(us) = event_time_offset_us.filter(|us| !(-bound..=bound).contains(us)) {
        return Err(usage(format!("event_time_offset_us {us}: at most ±{bound} µs (12.7 days)")));
    }
    Ok(OpenOptions { time_shift, geometry, ts_shift_us: event_time_offset_us, strict })
}

/// Append the events of `b` with `t0 <= t < t1` to `out` as packed records. A time below 0
/// cannot be stored in the unsigned `t` column: an error naming the file, not a wrapped value.
fn pack(b: &EventBatch, t0: i64, t1: i64, out: &mut Vec<u8>, path: &Path) -> rotorcast::Result<()> {
    let negative = |t: i64| {
        Error::Usage(format!(
            "{}: an event has time {t} µs after the time shift; the array's `t` is unsigned (faery's dtype): \
             pass time_shift=False or a smaller event_time_offset_us",
            path.display()
        ))
    };
    let start = out.len();
    let (lo, hi) = b.t.iter().fold((i64::MAX, i64::MIN), |(lo, hi), &t| (lo.min(t), hi.max(t)));
    if lo >= t0 && hi < t1 {
        // Every event is kept (the common case): one branch-free pass.
        if lo < 0 {
            return Err(negative(lo));
        }
        out.resize(start + b.len() * EVENT_BYTES, 0);
        let records = out[start..].chunks_exact_mut(EVENT_BYTES);
        for ((((r, &t), &x), &y), &p) in records.zip(&b.t).zip(&b.x).zip(&b.y).zip(&b.p) {
            write_record(r, t, x, y, p);
        }
        return Ok(());
    }
    for i in 0..b.len() {
        let t = b.t[i];
        if t < t0 || t >= t1 {
            continue;
        }
        if t < 0 {
            return Err(negative(t));
        }
        let at = out.len();
        out.resize(at + EVENT_BYTES, 0);
        write_record(&mut out[at..], t, b.x[i], b.y[i], b.p[i]);
    }
    Ok(())
}

#[inline(always)]
fn write_record(r: &mut [u8], t: i64, x: u16, y: u16, p: u8) {
    r[0..8].copy_from_slice(&(t as u64).to_le_bytes());
    r[8..10].copy_from_slice(&x.to_le_bytes());
    r[10..12].copy_from_slice(&y.to_le_bytes());
    r[12] = p;
}

/// The one damage line of a source whose data looked damaged.
fn damage_line(src: &dyn EventSource, path: &Path) -> Option<String> {
    src.damage().filter(|r| r.is_damaged()).map(|r| r.warning(path))
}

fn range(t0: Option<i64>, t1: Option<i64>) -> (i64, i64) {
    (t0.unwrap_or(i64::MIN), t1.unwrap_or(i64::MAX))
}

/// `info --json` of one file, as a JSON string.
#[pyfunction]
#[pyo3(signature = (path, geometry, time_shift, event_time_offset_us, strict))]
fn info(
    py: Python<'_>,
    path: PathBuf,
    geometry: Option<&str>,
    time_shift: bool,
    event_time_offset_us: Option<i64>,
    strict: bool,
) -> PyResult<(String, Option<String>)> {
    let opts = open_options(geometry, time_shift, event_time_offset_us, strict)?;
    interruptible(py, None, || {
        let info = rotorcast::cli::info::gather(&path, &opts)?;
        let warning = info.damage.filter(|r| r.is_damaged()).map(|r| r.warning(&path));
        let json = serde_json::to_string(&info)
            .map_err(|e| Error::Runtime(format!("cannot serialise info: {e}")))?;
        Ok((json, warning))
    })
}

/// Every event of the file with `t0 <= t < t1`, as packed records (a `u8` array the Python
/// half views with the events dtype), and the damage line if any.
#[pyfunction]
#[pyo3(signature = (path, t0, t1, geometry, time_shift, event_time_offset_us, strict))]
#[allow(clippy::too_many_arguments)]
fn read<'py>(
    py: Python<'py>,
    path: PathBuf,
    t0: Option<i64>,
    t1: Option<i64>,
    geometry: Option<&str>,
    time_shift: bool,
    event_time_offset_us: Option<i64>,
    strict: bool,
) -> PyResult<(Bound<'py, PyArray1<u8>>, Option<String>)> {
    let opts = open_options(geometry, time_shift, event_time_offset_us, strict)?;
    let (t0, t1) = range(t0, t1);
    let (bytes, warning) = interruptible(py, None, || {
        let mut src = formats::open(&path, &opts)?;
        let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
        let mut out = Vec::new();
        while src.next_batch(&mut b, DEFAULT_BATCH)? {
            rotorcast::cancel::check()?;
            pack(&b, t0, t1, &mut out, &path)?;
        }
        out.shrink_to_fit();
        Ok((out, damage_line(&*src, &path)))
    })?;
    // The vector becomes the array's memory: no copy.
    Ok((PyArray1::from_vec(py, bytes), warning))
}

struct StreamState {
    path: PathBuf,
    source: Box<dyn EventSource>,
    batch: EventBatch,
    chunk: usize,
    t0: i64,
    t1: i64,
    finished: bool,
}

/// An iterator over a file's events in chunks of at most `chunk_events` (after the time-range
/// filter), holding one chunk in memory at a time.
#[pyclass(module = "rotorcast._rotorcast")]
struct Stream {
    state: Mutex<StreamState>,
}

#[pymethods]
impl Stream {
    #[new]
    #[pyo3(signature = (path, chunk_events, t0, t1, geometry, time_shift, event_time_offset_us, strict))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        path: PathBuf,
        chunk_events: usize,
        t0: Option<i64>,
        t1: Option<i64>,
        geometry: Option<&str>,
        time_shift: bool,
        event_time_offset_us: Option<i64>,
        strict: bool,
    ) -> PyResult<Self> {
        if chunk_events == 0 {
            return Err(NativeError::new_err((
                "chunk_events must be at least 1".to_string(),
                2,
                None::<String>,
                None::<String>,
            )));
        }
        let opts = open_options(geometry, time_shift, event_time_offset_us, strict)?;
        let source = formats::open(&path, &opts).map_err(native_error)?;
        let (t0, t1) = range(t0, t1);
        let state = StreamState {
            path,
            source,
            batch: EventBatch::default(),
            chunk: chunk_events,
            t0,
            t1,
            finished: false,
        };
        Ok(Stream { state: Mutex::new(state) })
    }

    /// The next chunk's packed records, or `None` at the end of the file.
    fn next_chunk<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray1<u8>>>> {
        let mut guard = self.state.lock().map_err(|_| {
            PyRuntimeError::new_err("stream used after a failure in another thread")
        })?;
        let st = &mut *guard;
        if st.finished {
            return Ok(None);
        }
        let out = py.detach(|| -> rotorcast::Result<Vec<u8>> {
            let mut out = Vec::with_capacity(st.chunk * EVENT_BYTES);
            // A filtered batch may keep fewer events than asked: read on until the chunk is
            // full or the file ends, never past one chunk.
            while out.len() < st.chunk * EVENT_BYTES {
                let want = st.chunk - out.len() / EVENT_BYTES;
                if !st.source.next_batch(&mut st.batch, want)? {
                    st.finished = true;
                    break;
                }
                drop(st.source.take_triggers());
                pack(&st.batch, st.t0, st.t1, &mut out, &st.path)?;
            }
            Ok(out)
        });
        let out = out.map_err(|e| {
            st.finished = true;
            native_error(e)
        })?;
        if out.is_empty() && st.finished {
            return Ok(None);
        }
        Ok(Some(PyArray1::from_vec(py, out)))
    }

    /// The damage line of what was read so far, if the data looked damaged.
    fn damage(&self) -> PyResult<Option<String>> {
        let st = self.state.lock().map_err(|_| {
            PyRuntimeError::new_err("stream used after a failure in another thread")
        })?;
        Ok(damage_line(&*st.source, &st.path))
    }
}

fn parse(argv: Vec<String>) -> PyResult<Cli> {
    use clap::Parser;
    Cli::try_parse_from(argv).map_err(|e| {
        NativeError::new_err((
            e.render().to_string().trim_end().to_string(),
            2,
            None::<String>,
            None::<String>,
        ))
    })
}

fn columns<'py>(
    py: Python<'py>,
    est: &rotorcast::cli::rpm::Estimated,
) -> PyResult<Bound<'py, PyList>> {
    let rows = &est.rows;
    let list = PyList::empty(py);
    let f64s = |v: Vec<f64>| PyArray1::from_vec(py, v).into_any();
    let u32s = |v: Vec<u32>| PyArray1::from_vec(py, v).into_any();
    let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
    list.append((
        "k",
        PyArray1::from_vec(py, rows.iter().map(|r| r.k).collect::<Vec<i64>>()).into_any(),
    ))?;
    list.append(("time_s", f64s(rows.iter().map(|r| r.time_s).collect())))?;
    list.append(("track_id", u32s(rows.iter().map(|r| r.track_id).collect())))?;
    list.append(("rpm", f64s(rows.iter().map(|r| nan(r.rpm)).collect())))?;
    list.append(("samples", u32s(rows.iter().map(|r| r.samples).collect())))?;
    if est.columns.method == rotorcast::rpm::RpmMethod::Refined {
        list.append(("confidence", f64s(rows.iter().map(|r| nan(r.confidence)).collect())))?;
    }
    if let Some(k) = est.columns.rotors {
        list.append(("rotors", u32s(rows.iter().map(|r| r.rotors.len() as u32).collect())))?;
        for i in 0..k as usize {
            let q = |r: &rotorcast::rpm::RpmEstimate| r.rotors.get(i).cloned();
            list.append((
                format!("rotor{}_x", i + 1),
                f64s(rows.iter().map(|r| q(r).map_or(f64::NAN, |q| q.cx)).collect()),
            ))?;
            list.append((
                format!("rotor{}_y", i + 1),
                f64s(rows.iter().map(|r| q(r).map_or(f64::NAN, |q| q.cy)).collect()),
            ))?;
            list.append((
                format!("rotor{}_rpm", i + 1),
                f64s(rows.iter().map(|r| q(r).and_then(|q| q.rpm).unwrap_or(f64::NAN)).collect()),
            ))?;
            list.append((
                format!("rotor{}_samples", i + 1),
                u32s(rows.iter().map(|r| q(r).map_or(0, |q| q.samples)).collect()),
            ))?;
        }
    }
    Ok(list)
}

/// `rotorcast rpm` from its command line (`argv`, which must name the `rpm` command): the
/// columns as `(name, array)` pairs, the stages line and the warning lines.
#[pyfunction]
#[pyo3(signature = (argv, threads))]
fn rpm<'py>(
    py: Python<'py>,
    argv: Vec<String>,
    threads: Option<usize>,
) -> PyResult<(Bound<'py, PyList>, String, Vec<String>)> {
    let cli = parse(argv)?;
    let Command::Rpm(args) = cli.command else {
        return Err(PyRuntimeError::new_err("internal: rpm() was given another command"));
    };
    let g = cli.global;
    let est = interruptible(py, threads, || rotorcast::cli::rpm::estimate(&args, &g))?;
    Ok((columns(py, &est)?, est.stages.clone(), est.warnings.clone()))
}

/// `rotorcast eval` from its command line: the JSON it writes, and the summary line when some
/// sequences failed (they are listed in the JSON).
#[pyfunction]
#[pyo3(signature = (argv, threads))]
fn eval(
    py: Python<'_>,
    argv: Vec<String>,
    threads: Option<usize>,
) -> PyResult<(String, Option<String>)> {
    let cli = parse(argv)?;
    let Command::Eval(mut args) = cli.command else {
        return Err(PyRuntimeError::new_err("internal: eval() was given another command"));
    };
    let g: GlobalOpts = cli.global;
    let dir = tempfile::tempdir()
        .map_err(|e| PyRuntimeError::new_err(format!("cannot create a temporary folder: {e}")))?;
    let json_path = dir.path().join("eval.json");
    args.outputs.json = Some(json_path.clone());
    args.outputs.no_table = true;
    interruptible(py, threads, || {
        let failed = match rotorcast::cli::eval::run(args, &g) {
            Ok(()) => None,
            Err(e @ Error::SomeFailed { .. }) => Some(e.to_string()),
            Err(e) => return Err(e),
        };
        let json = std::fs::read_to_string(&json_path).map_err(|e| Error::read(&json_path, e))?;
        Ok((json, failed))
    })
}

/// Any other command from its command line (used for `synth`).
#[pyfunction]
#[pyo3(signature = (argv, threads))]
fn run(py: Python<'_>, argv: Vec<String>, threads: Option<usize>) -> PyResult<()> {
    let cli = parse(argv)?;
    interruptible(py, threads, || rotorcast::cli::run(cli))
}

#[pymodule(gil_used = false)]
fn _rotorcast(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("NativeError", m.py().get_type::<NativeError>())?;
    m.add("EVENT_BYTES", EVENT_BYTES)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<Stream>()?;
    m.add_function(wrap_pyfunction!(info, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(rpm, m)?)?;
    m.add_function(wrap_pyfunction!(eval, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    Ok(())
}
