//! EVT 3.0 decoding: rotorcast's streaming reader against the `evt3` crate on the same bytes
//! (with the `bench-baselines` feature), and the HDF5 (ECF) reader on the same events, with a
//! FRED-like synthetic stream.

use super::{best_of, Figure};
use crate::error::{Error, Result};
use crate::events::{Event, EventBatch, EventSource, Geometry, DEFAULT_BATCH};
use crate::formats::{self, Format, OpenOptions};
use std::path::Path;

/// A FRED-like stream: three drones whose propeller edges fire short runs of pixels along rows
/// (written as EVT 3.0 vectors, as cameras do) plus sparse background noise, one time step per
/// µs (≈ 20 events per µs). Deterministic.
pub struct FredLikeStream {
    state: u64,
    t: i64,
}

impl Default for FredLikeStream {
    fn default() -> Self {
        FredLikeStream { state: 0x9E37_79B9_7F4A_7C15, t: 0 }
    }
}

impl FredLikeStream {
    fn rnd(&mut self) -> u64 {
        let mut s = self.state;
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        self.state = s;
        s
    }

    /// Append events until `batch` holds at least `n` (whole time steps; truncate if exact).
    pub fn fill(&mut self, batch: &mut EventBatch, n: usize) {
        while batch.len() < n {
            self.t += 1;
            let t = self.t;
            for drone in 0..3u64 {
                let (cx, cy) = (200 + drone * 350, 200 + drone * 120);
                for _ in 0..1 + (self.rnd() & 1) {
                    let r = self.rnd();
                    let (y, x0) = ((cy + (r & 63)) as u16, (cx + ((r >> 8) & 127)) as u16);
                    let (len, p) = (2 + ((r >> 16) % 10) as u16, ((r >> 32) & 1) as u8);
                    for i in 0..len {
                        if (r >> (40 + i)) & 3 != 0 {
                            batch.push(Event { t, x: x0 + i, y, p });
                        }
                    }
                }
            }
            let r = self.rnd();
            batch.push(Event {
                t,
                x: (r % 1280) as u16,
                y: ((r >> 20) % 720) as u16,
                p: ((r >> 40) & 1) as u8,
            });
        }
    }

    /// The first `n` events of the stream.
    pub fn take(n: usize) -> EventBatch {
        let mut b = EventBatch::with_capacity(n + 64);
        FredLikeStream::default().fill(&mut b, n);
        b.truncate(n);
        b
    }
}

/// Stream a whole in-memory EVT 3.0 file through rotorcast's reader; returns the event count.
pub fn read_evt3(bytes: &[u8]) -> Result<u64> {
    let mut src =
        formats::open_bytes(Path::new("<bench>"), bytes.to_vec(), &OpenOptions::default())?;
    super::drain(src.as_mut())
}

/// Whether this build has the third-party baselines (the `bench-baselines` feature): without
/// it the `evt3` crate's row is left out of [`run`]'s figures.
pub const BASELINES: bool = cfg!(feature = "bench-baselines");

/// The `evt3` crate on the payload (after the header), fed 1 MiB slices into a columnar sink
/// cleared after each slice: the same streaming shape as ours.
#[cfg(feature = "bench-baselines")]
pub fn evt3_crate(payload: &[u8]) -> u64 {
    let mut dec = evt3::Evt3Decoder::new();
    let mut sink = evt3::ColumnarEventSink::with_cd_capacity(1 << 20);
    let mut n = 0u64;
    for chunk in payload.chunks(1 << 20) {
        dec.decode_bytes_into(chunk, &mut sink);
        n += sink.cd.len() as u64;
        std::hint::black_box(&sink);
        sink.clear();
    }
    n
}

/// Decode figures for `n` events: EVT 3.0 (ours vs the `evt3` crate, the baseline, when
/// [`BASELINES`]) and the HDF5/ECF reader on the same events written to a temporary file
/// (1 thread vs all threads).
pub fn run(n: usize, repeats: usize) -> Result<Vec<Figure>> {
    let events = FredLikeStream::take(n);
    let bytes = formats::encode_to_vec(Format::Evt3, Geometry::GEN41, &events, &[])?;
    #[cfg(feature = "bench-baselines")]
    let (t_crate, n_crate) = {
        let h = formats::header::read_header(&mut &bytes[..], Path::new("<bench>"))?;
        best_of(repeats, || Ok(evt3_crate(&bytes[h.len as usize..])))?
    };
    let (t_ours, n_ours) = best_of(repeats, || read_evt3(&bytes))?;
    if n_ours != n as u64 {
        return Err(Error::Runtime(format!(
            "bench: rotorcast decoded {n_ours} of {n} encoded events"
        )));
    }
    #[cfg(feature = "bench-baselines")]
    if n_crate != n_ours {
        return Err(Error::Runtime(format!(
            "bench: decoders disagree: rotorcast {n_ours}, evt3 crate {n_crate}, encoded {n}"
        )));
    }
    let fig = |stage: &str, variant: &str, seconds, baseline| Figure {
        stage: stage.into(),
        variant: variant.into(),
        events: n as u64,
        seconds,
        baseline,
        ..Figure::default()
    };
    let mut out = vec![fig("decode evt3", "rotorcast reader (1 thread)", t_ours, false)];
    #[cfg(feature = "bench-baselines")]
    out.insert(0, fig("decode evt3", "evt3 crate 0.4 (1 thread)", t_crate, true));

    let dir = tempfile::tempdir().map_err(|e| Error::write(std::env::temp_dir(), e))?;
    let path = dir.path().join("bench.hdf5");
    let mut sink = formats::hdf5::create(&path, Geometry::GEN41)?;
    crate::events::EventSink::write_batch(&mut sink, &events)?;
    crate::events::EventSink::finish(Box::new(sink))?;
    let read_hdf5 = || -> Result<u64> {
        let mut src = formats::hdf5::open(&path)?;
        let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
        let mut m = 0u64;
        while src.next_batch(&mut b, DEFAULT_BATCH)? {
            m += b.len() as u64;
        }
        Ok(m)
    };
    let threads = rayon::current_num_threads();
    for (label, k) in [("1 thread", 1), ("all threads", threads)] {
        let pool = crate::bench::thread_pool(k)?;
        let (t, m) = pool.install(|| best_of(repeats, read_hdf5))?;
        if m != n as u64 {
            return Err(Error::Runtime(format!("bench: HDF5 read {m} of {n} events")));
        }
        let variant = format!("rotorcast ECF reader ({label}, {k})");
        out.push(fig("decode hdf5", &variant, t, k == 1));
    }
    Ok(out)
}

/// rotorcast's EVT 3.0 word decoder alone on the payload, fed 1 MiB slices as the `evt3` crate
/// is (no reader, no copy): the decoder's own cost.
pub fn evt3_decoder_only(payload: &[u8]) -> u64 {
    use crate::formats::{evt3::Evt3Decoder, stream::WordDecoder, TimeShift};
    let mut dec = Evt3Decoder::new(Geometry::GEN41, TimeShift::Default);
    let mut b = EventBatch::with_capacity(DEFAULT_BATCH);
    let (mut trig, mut stats) = (Vec::new(), Default::default());
    let mut n = 0u64;
    for chunk in payload.chunks(1 << 20) {
        let mut rest = chunk;
        while !rest.is_empty() {
            let used = dec.decode(rest, &mut b, DEFAULT_BATCH, &mut trig, &mut stats);
            rest = &rest[used..];
            n += b.len() as u64;
            std::hint::black_box(&b);
            b.clear();
        }
    }
    n
}
