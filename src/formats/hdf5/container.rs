//! The Prophesee HDF5 container: `/CD/events` chunk table, `/CD/indexes`, `/EXT_TRIGGER/events`
//! and geometry, read through the pure-Rust `hdf5-pure` crate (metadata only). Stored chunks are
//! read by address with positional reads and decoded here, never through an HDF5 filter pipeline,
//! so no ECF plugin and no system libhdf5 are needed.

use super::ecf::{self, OutColumns};
use crate::error::{Error, Result};
use crate::events::{EventBatch, Geometry, Trigger};
use hdf5_pure::{AttrValue, Datatype};
use std::path::{Path, PathBuf};

/// HDF5 filter id of ECF (0x8ECF). Keyed on the id, never on the filter's name.
pub const ECF_FILTER_ID: u16 = 36559;
/// Bytes per stored `/CD/events` record `{x:u16@0, y:u16@2, p:i16@4, t:i64@8}`.
pub const EVENT_RECORD: usize = 16;
/// Bytes per `/EXT_TRIGGER/events` record `{p:i16@0, t:i64@8, id:i16@16}`.
pub const TRIGGER_RECORD: usize = 24;
/// Bytes per `/CD/indexes` record `{id:u64@0, ts:i64@8}`.
pub const INDEX_RECORD: usize = 16;
/// Time step of `/CD/indexes` entries (µs).
pub const INDEX_STEP_US: i64 = 2000;
/// Geometry used when the file does not say (FRED's camera, a Prophesee EVK4 / IMX636).
pub const DEFAULT_GEOMETRY: Geometry = Geometry::GEN41;

/// One stored chunk of `/CD/events`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkInfo {
    /// Index of the chunk's first event in the dataset.
    pub first_event: u64,
    /// Events of the dataset this chunk provides: `min(chunk_len, len − first_event)`.
    pub events: usize,
    /// Absolute file offset of the stored bytes.
    pub address: u64,
    pub stored_size: usize,
    /// True when the chunk is an ECF stream; false for raw 16-byte records (unfiltered dataset,
    /// or filter-mask bit 0 set).
    pub ecf: bool,
}

/// The time index: entry k ≥ 1 is a safe seek point (event index) for times ≥ `t_first +
/// 2000·(k−1)`.
#[derive(Clone, Debug, Default)]
pub struct TimeIndex {
    /// Absolute time of the first event (the negated `offset` attribute).
    pub t_first: i64,
    /// Event index per entry (entry 0 included), clipped to the dataset length.
    pub ids: Vec<u64>,
}

impl TimeIndex {
    /// An event index at or before the first event with time ≥ `t` (0 when `t` precedes
    /// the recording).
    pub fn seek_point(&self, t: i64) -> u64 {
        if self.ids.len() < 2 || t <= self.t_first {
            return 0;
        }
        let k = (t.saturating_sub(self.t_first) / INDEX_STEP_US) as usize + 1;
        self.ids[k.min(self.ids.len() - 1)]
    }
}

/// A Prophesee HDF5 event file opened for chunk-wise decoding. Cheap to share across threads.
#[derive(Debug)]
pub struct Container {
    pub path: PathBuf,
    file: std::fs::File,
    /// Events in `/CD/events`.
    pub len: u64,
    /// Events per chunk (the dataset's chunk shape).
    pub chunk_len: usize,
    pub chunks: Vec<ChunkInfo>,
    /// `None` when `/CD/indexes` is absent, empty or lacks its `offset` attribute.
    pub index: Option<TimeIndex>,
    /// `/EXT_TRIGGER/events` in file order.
    pub triggers: Vec<Trigger>,
    pub geometry: Geometry,
    /// False when the geometry is [`DEFAULT_GEOMETRY`] because the file names none.
    pub geometry_from_file: bool,
    /// The file ends inside (or before) an event chunk: `len` and `chunks` stop at the chunks
    /// wholly in the file, and the stream reports the cut at its end.
    pub cut: Option<Cut>,
}

/// Where a truncated file loses its first event chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cut {
    /// Chunk index (in event order) of the first chunk not wholly in the file.
    pub chunk: usize,
    /// Its address, or the file's length when it lies wholly beyond the end.
    pub offset: u64,
    /// Bytes of it present in the file.
    pub stray: u64,
}

fn h5err(path: &Path, what: &str, e: impl std::fmt::Display) -> Error {
    Error::header(path, format!("HDF5 {what}: {e}"))
}

impl Container {
    /// Read the container's metadata (chunk table, index, triggers, geometry); decodes no
    /// events. Any malformed structure is an error naming the file.
    pub fn open(path: &Path) -> Result<Container> {
        let file = std::fs::File::open(path).map_err(|e| Error::read(path, e))?;
        let file_len = file.metadata().map_err(|e| Error::read(path, e))?.len();
        // hdf5-pure parses untrusted metadata; keep a parser panic from taking the caller down.
        let meta = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            read_metadata(path, &file, file_len)
        }))
        .unwrap_or_else(|_| {
            Err(Error::header(path, "HDF5 metadata parser failed (malformed file)"))
        })?;
        Ok(Container {
            path: path.to_path_buf(),
            file,
            len: meta.len,
            chunk_len: meta.chunk_len,
            chunks: meta.chunks,
            index: meta.index,
            triggers: meta.triggers,
            geometry: meta.geometry.unwrap_or(DEFAULT_GEOMETRY),
            geometry_from_file: meta.geometry.is_some(),
            cut: meta.cut,
        })
    }

    /// The chunk holding event `event` (must be < `len`).
    pub fn chunk_of(&self, event: u64) -> usize {
        (event / self.chunk_len as u64) as usize
    }

    /// Read chunk `i`'s stored bytes into `buf` (resized to the stored size).
    pub fn read_stored(&self, i: usize, buf: &mut Vec<u8>) -> Result<()> {
        let c = &self.chunks[i];
        buf.resize(c.stored_size, 0);
        read_exact_at(&self.file, buf, c.address).map_err(|e| Error::read(&self.path, e))
    }

    /// Decode chunk `i` into columns of exactly `chunks[i].events` events. `buf` is scratch.
    pub fn decode_chunk(&self, i: usize, buf: &mut Vec<u8>, out: OutColumns<'_>) -> Result<()> {
        self.read_stored(i, buf)?;
        let c = self.chunks[i];
        if c.ecf {
            self.decode_ecf(i, &c, buf, out)
        } else {
            self.decode_raw(i, &c, buf, out)
        }
    }

    /// Decode chunk `i` appending its events to `out`.
    pub fn decode_chunk_append(
        &self,
        i: usize,
        buf: &mut Vec<u8>,
        out: &mut EventBatch,
    ) -> Result<()> {
        let m = self.chunks[i].events;
        super::ecf::append_with(out, m, |cols| self.decode_chunk(i, buf, cols))
    }

    fn corrupt(&self, i: usize, c: &ChunkInfo, at: usize, msg: impl std::fmt::Display) -> Error {
        Error::corrupt(
            &self.path,
            c.address + at as u64,
            format!(
                "/CD/events chunk {i} (events {}..{}): {msg}",
                c.first_event,
                c.first_event + c.events as u64
            ),
        )
    }

    fn decode_ecf(&self, i: usize, c: &ChunkInfo, s: &[u8], out: OutColumns<'_>) -> Result<()> {
        let h = ecf::header(s).map_err(|e| self.corrupt(i, c, e.offset, &e.msg))?;
        if h.n > self.chunk_len || h.n < c.events {
            return Err(self.corrupt(
                i,
                c,
                0,
                format!(
                    "ECF stream holds {} events, the dataset expects {} (chunk size {})",
                    h.n, c.events, self.chunk_len
                ),
            ));
        }
        let ecf_err = |e: ecf::EcfError| self.corrupt(i, c, e.offset, &e.msg);
        if h.n == c.events {
            ecf::decode_into(s, out).map_err(ecf_err)?;
        } else {
            // The stream holds more events than the dataset has left: keep the first ones.
            let mut tmp = EventBatch::with_capacity(h.n);
            ecf::decode(s, &mut tmp).map_err(ecf_err)?;
            let m = c.events;
            out.t.copy_from_slice(&tmp.t[..m]);
            out.x.copy_from_slice(&tmp.x[..m]);
            out.y.copy_from_slice(&tmp.y[..m]);
            out.p.copy_from_slice(&tmp.p[..m]);
        }
        Ok(())
    }

    fn decode_raw(&self, i: usize, c: &ChunkInfo, s: &[u8], out: OutColumns<'_>) -> Result<()> {
        if s.len() < c.events * EVENT_RECORD {
            return Err(self.corrupt(
                i,
                c,
                s.len(),
                format!(
                    "unfiltered chunk of {} bytes holds fewer than {} records",
                    s.len(),
                    c.events
                ),
            ));
        }
        for (k, r) in s.chunks_exact(EVENT_RECORD).take(c.events).enumerate() {
            let p = i16::from_le_bytes([r[4], r[5]]);
            if !(0..=1).contains(&p) {
                return Err(self.corrupt(
                    i,
                    c,
                    k * EVENT_RECORD + 4,
                    format!("event {k}: polarity {p} is neither 0 nor 1"),
                ));
            }
            out.x[k] = u16::from_le_bytes([r[0], r[1]]);
            out.y[k] = u16::from_le_bytes([r[2], r[3]]);
            out.p[k] = p as u8;
            out.t[k] = i64::from_le_bytes([r[8], r[9], r[10], r[11], r[12], r[13], r[14], r[15]]);
        }
        Ok(())
    }

    /// Time of the first event in chunk `i`, read from its first stored bytes (ECF `t0` or the
    /// first raw record), for binary search when there is no index.
    pub fn chunk_first_time(&self, i: usize) -> Result<i64> {
        let c = self.chunks[i];
        let mut b = [0u8; 16];
        let need = if c.ecf { 12 } else { 16 };
        if c.stored_size < need {
            return Err(self.corrupt(i, &c, 0, "stored chunk too short for its first time"));
        }
        read_exact_at(&self.file, &mut b[..need], c.address)
            .map_err(|e| Error::read(&self.path, e))?;
        let at = if c.ecf { 4 } else { 8 };
        Ok(i64::from_le_bytes(b[at..at + 8].try_into().unwrap_or([0; 8])))
    }
}

#[cfg(unix)]
fn read_exact_at(f: &std::fs::File, buf: &mut [u8], at: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(f, buf, at)
}

#[cfg(windows)]
fn read_exact_at(f: &std::fs::File, mut buf: &mut [u8], mut at: u64) -> std::io::Result<()> {
    use std::os::windows::fs::FileExt;
    while !buf.is_empty() {
        match f.seek_read(buf, at)? {
            0 => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            k => {
                buf = &mut buf[k..];
                at += k as u64;
            }
        }
    }
    Ok(())
}

struct Metadata {
    len: u64,
    chunk_len: usize,
    chunks: Vec<ChunkInfo>,
    index: Option<TimeIndex>,
    triggers: Vec<Trigger>,
    geometry: Option<Geometry>,
    cut: Option<Cut>,
}

/// One integer member of a compound record: (byte offset, size, signed).
type Member = (u64, u32, bool);

fn compound_members(dt: &Datatype) -> Option<(u32, Vec<(String, Member)>)> {
    match dt {
        Datatype::Compound { size, members } => Some((
            *size,
            members
                .iter()
                .filter_map(|m| match &m.datatype {
                    Datatype::FixedPoint { size, byte_order, layout }
                        if *byte_order == hdf5_pure::DatatypeByteOrder::LittleEndian =>
                    {
                        Some((m.name.clone(), (m.byte_offset, *size, layout.signed)))
                    }
                    _ => None,
                })
                .collect(),
        )),
        _ => None,
    }
}

/// Check a compound record type against the expected little-endian integer members.
fn check_record(
    path: &Path,
    name: &str,
    ds: &hdf5_pure::Dataset,
    size: u32,
    want: &[(&str, Member)],
) -> Result<()> {
    let dt = ds.datatype().map_err(|e| h5err(path, name, e))?;
    let ok = compound_members(&dt).is_some_and(|(s, members)| {
        s as usize == size as usize
            && want.iter().all(|(n, m)| members.iter().any(|(mn, mm)| mn == n && mm == m))
    });
    if ok {
        Ok(())
    } else {
        Err(Error::unsupported(
            path,
            format!("{name}: record type {dt:?} is not the Prophesee layout"),
        ))
    }
}

fn dataset_len(path: &Path, name: &str, ds: &hdf5_pure::Dataset) -> Result<u64> {
    let shape = ds.shape().map_err(|e| h5err(path, name, e))?;
    match shape.as_slice() {
        [n] => Ok(*n),
        _ => {
            Err(Error::unsupported(path, format!("{name}: shape {shape:?} is not one-dimensional")))
        }
    }
}

/// Read a small unfiltered 1-D dataset's records (`/CD/indexes`, `/EXT_TRIGGER/events`)
/// ourselves, by chunk address like the events: a forged length or chunk size is an error
/// before any allocation it would imply (hdf5-pure's `read_raw` trusts stored chunk sizes).
fn read_records(
    path: &Path,
    name: &str,
    ds: &hdf5_pure::Dataset,
    record: usize,
    file: &std::fs::File,
    file_len: u64,
) -> Result<Vec<u8>> {
    let n = dataset_len(path, name, ds)?;
    if n.saturating_mul(record as u64) > file_len {
        return Err(Error::corrupt(
            path,
            0,
            format!("{name}: {n} records cannot fit in a file of {file_len} bytes"),
        ));
    }
    if n == 0 {
        return Ok(vec![]);
    }
    if !ds.filters().is_empty() {
        return Err(Error::unsupported(
            path,
            format!("{name}: filtered ({:?}); only unfiltered is supported", ds.filters()),
        ));
    }
    let mut out = vec![0u8; n as usize * record];
    let read = |buf: &mut [u8], at: u64| -> Result<()> {
        if at.saturating_add(buf.len() as u64) > file_len {
            return Err(Error::corrupt(
                path,
                at,
                format!("{name}: {} bytes at {at} run past the end of the file", buf.len()),
            ));
        }
        read_exact_at(file, buf, at).map_err(|e| Error::read(path, e))
    };
    match ds.layout().map_err(|e| h5err(path, name, e))? {
        hdf5_pure::Layout::Contiguous { address, .. } => match address {
            Some(at) => read(&mut out, at)?,
            None => {
                return Err(Error::corrupt(
                    path,
                    0,
                    format!("{name}: {n} records but no storage allocated"),
                ))
            }
        },
        hdf5_pure::Layout::Chunked { chunk_shape, .. } => {
            let per = match chunk_shape.as_slice() {
                [c] if *c > 0 => *c,
                other => {
                    return Err(Error::unsupported(path, format!("{name}: chunk shape {other:?}")))
                }
            };
            let chunks = ds.chunks().map_err(|e| h5err(path, name, e))?;
            let mut covered = 0u64;
            for c in chunks {
                let first = c.offset.first().copied().unwrap_or(u64::MAX);
                if first >= n {
                    continue;
                }
                let count = (n - first).min(per);
                if first % per != 0 || c.storage_size < count * record as u64 {
                    return Err(Error::corrupt(
                        path,
                        c.address,
                        format!(
                            "{name}: chunk at record {first} stores {} bytes for {count} records",
                            c.storage_size
                        ),
                    ));
                }
                let at = (first as usize) * record;
                read(&mut out[at..at + count as usize * record], c.address)?;
                covered += count;
            }
            if covered != n {
                return Err(Error::corrupt(
                    path,
                    0,
                    format!("{name}: chunks cover {covered} of {n} records"),
                ));
            }
        }
        _ => {
            // Compact (data inside the object header, so bounded by it) and anything else.
            let raw = ds.read_raw().map_err(|e| h5err(path, name, e))?;
            if raw.len() != out.len() {
                return Err(Error::corrupt(
                    path,
                    0,
                    format!("{name}: read {} bytes for {n} records", raw.len()),
                ));
            }
            out = raw;
        }
    }
    Ok(out)
}

fn read_metadata(path: &Path, file: &std::fs::File, file_len: u64) -> Result<Metadata> {
    let h5 = hdf5_pure::File::open_streaming(path).map_err(|e| h5err(path, "open", e))?;
    let ev = h5.dataset("/CD/events").map_err(|e| h5err(path, "/CD/events", e))?;
    check_record(
        path,
        "/CD/events",
        &ev,
        EVENT_RECORD as u32,
        &[("x", (0, 2, false)), ("y", (2, 2, false)), ("p", (4, 2, true)), ("t", (8, 8, true))],
    )?;
    let len = dataset_len(path, "/CD/events", &ev)?;
    let chunk_len = match ev.chunk_shape().map_err(|e| h5err(path, "/CD/events", e))? {
        Some(s) if s.len() == 1 && (1..=ecf::MAX_EVENTS as u64).contains(&s[0]) => s[0] as usize,
        other => {
            return Err(Error::unsupported(
                path,
                format!(
                    "/CD/events: chunk shape {other:?} (need 1-D chunks of 1..={} events)",
                    ecf::MAX_EVENTS
                ),
            ))
        }
    };
    let filters = ev.filter_pipeline();
    let filtered = match filters.as_slice() {
        [] => false,
        [f] if f.id == ECF_FILTER_ID => true,
        _ => {
            return Err(Error::unsupported(
                path,
                format!(
                    "/CD/events: filter pipeline {:?} (only ECF, id {ECF_FILTER_ID}, is supported)",
                    filters.iter().map(|f| f.id).collect::<Vec<_>>()
                ),
            ))
        }
    };
    let (chunks, cut) = chunk_table(path, &ev, len, chunk_len, filtered, file_len)?;
    // A truncated file streams the events of its whole chunks (the cut is reported as damage
    // at the end); its index and triggers may reach past the cut, so they are used only
    // when they read back whole.
    let len = if cut.is_some() { chunks.iter().map(|c| c.events as u64).sum() } else { len };
    let index = match (h5.dataset("/CD/indexes"), cut) {
        (Ok(ds), None) => read_index(path, &ds, len, file, file_len)?,
        (Ok(ds), Some(_)) => read_index(path, &ds, len, file, file_len).ok().flatten(),
        (Err(_), _) => None,
    };
    let triggers = match (h5.dataset("/EXT_TRIGGER/events"), cut) {
        (Ok(ds), None) => read_triggers(path, &ds, file, file_len)?,
        (Ok(ds), Some(_)) => read_triggers(path, &ds, file, file_len).unwrap_or_default(),
        (Err(_), _) => vec![],
    };
    let attrs = h5.root().attrs().unwrap_or_default();
    Ok(Metadata {
        len,
        chunk_len,
        chunks,
        index,
        triggers,
        geometry: geometry_from_attrs(&attrs),
        cut,
    })
}

fn chunk_table(
    path: &Path,
    ev: &hdf5_pure::Dataset,
    len: u64,
    chunk_len: usize,
    filtered: bool,
    file_len: u64,
) -> Result<(Vec<ChunkInfo>, Option<Cut>)> {
    let mut raw = ev.chunks().map_err(|e| h5err(path, "/CD/events chunk index", e))?;
    raw.sort_by_key(|c| c.offset.first().copied().unwrap_or(u64::MAX));
    let needed = len.div_ceil(chunk_len as u64);
    let mut chunks = Vec::with_capacity(needed.min(raw.len() as u64) as usize);
    for c in raw {
        let first = c.offset.first().copied().unwrap_or(u64::MAX);
        if first >= len {
            continue; // allocated past the dataset's end (e.g. after a shrink): not data
        }
        let i = chunks.len() as u64;
        if first != i * chunk_len as u64 {
            return Err(Error::corrupt(
                path,
                0,
                format!(
                    "/CD/events: chunk {i} (events {}..) is missing from the chunk index (next stored chunk starts at event {first})",
                    i * chunk_len as u64
                ),
            ));
        }
        let events = (len - first).min(chunk_len as u64) as usize;
        let ecf = filtered && c.filter_mask & 1 == 0;
        let limit =
            if ecf { ecf::MAX_STREAM_BYTES as u64 } else { (chunk_len * EVENT_RECORD) as u64 };
        if c.storage_size <= limit && c.address.saturating_add(c.storage_size) > file_len {
            // A plausible chunk that the file ends inside or before: a truncated file.
            let cut = Cut {
                chunk: chunks.len(),
                offset: c.address.min(file_len),
                stray: file_len.saturating_sub(c.address),
            };
            return Ok((chunks, Some(cut)));
        }
        if c.storage_size > limit {
            return Err(Error::corrupt(
                path,
                c.address,
                format!(
                    "/CD/events chunk {i} (events {first}..): stored size {} at address {} does not fit (limit {limit}, file {file_len} bytes)",
                    c.storage_size, c.address
                ),
            ));
        }
        chunks.push(ChunkInfo {
            first_event: first,
            events,
            address: c.address,
            stored_size: c.storage_size as usize,
            ecf,
        });
    }
    if (chunks.len() as u64) < needed {
        return Err(Error::corrupt(
            path,
            0,
            format!(
                "/CD/events: {len} events need {needed} chunks, the chunk index has {}",
                chunks.len()
            ),
        ));
    }
    Ok((chunks, None))
}

fn read_index(
    path: &Path,
    ds: &hdf5_pure::Dataset,
    len: u64,
    file: &std::fs::File,
    file_len: u64,
) -> Result<Option<TimeIndex>> {
    let name = "/CD/indexes";
    check_record(
        path,
        name,
        ds,
        INDEX_RECORD as u32,
        &[("id", (0, 8, false)), ("ts", (8, 8, true))],
    )?;
    let attrs = ds.attrs().unwrap_or_default();
    let Some(offset) = attrs.get("offset").and_then(attr_i64) else {
        return Ok(None);
    };
    let raw = read_records(path, name, ds, INDEX_RECORD, file, file_len)?;
    if raw.len() < 2 * INDEX_RECORD {
        return Ok(None);
    }
    let ids: Vec<u64> = raw
        .chunks_exact(INDEX_RECORD)
        .map(|r| u64::from_le_bytes(r[..8].try_into().unwrap_or([0; 8])).min(len))
        .collect();
    if ids.windows(2).any(|w| w[1] < w[0]) {
        return Ok(None); // not a usable seek index; seeking falls back to chunk start times
    }
    Ok(Some(TimeIndex { t_first: offset.checked_neg().unwrap_or(i64::MAX), ids }))
}

fn read_triggers(
    path: &Path,
    ds: &hdf5_pure::Dataset,
    file: &std::fs::File,
    file_len: u64,
) -> Result<Vec<Trigger>> {
    let name = "/EXT_TRIGGER/events";
    check_record(
        path,
        name,
        ds,
        TRIGGER_RECORD as u32,
        &[("p", (0, 2, true)), ("t", (8, 8, true)), ("id", (16, 2, true))],
    )?;
    let raw = read_records(path, name, ds, TRIGGER_RECORD, file, file_len)?;
    raw.chunks_exact(TRIGGER_RECORD)
        .enumerate()
        .map(|(k, r)| {
            let p = i16::from_le_bytes([r[0], r[1]]);
            let id = i16::from_le_bytes([r[16], r[17]]);
            let t = i64::from_le_bytes(r[8..16].try_into().unwrap_or([0; 8]));
            if !(0..=1).contains(&p) || !(0..=255).contains(&id) {
                return Err(Error::corrupt(
                    path,
                    0,
                    format!("{name}: trigger {k} has value {p} / id {id} (need 0..=1 / 0..=255)"),
                ));
            }
            Ok(Trigger { t, id: id as u8, value: p as u8 })
        })
        .collect()
}

fn attr_i64(v: &AttrValue) -> Option<i64> {
    v.as_i64().or_else(|| v.as_str().and_then(|s| s.trim().parse().ok()))
}

/// Geometry from root attributes `width` + `height` (numbers or strings) or `geometry`
/// (`"1280x720"`), when present and sane.
fn geometry_from_attrs(attrs: &std::collections::HashMap<String, AttrValue>) -> Option<Geometry> {
    let dim = |k: &str| attrs.get(k).and_then(attr_i64).filter(|v| (1..=1 << 16).contains(v));
    if let (Some(w), Some(h)) = (dim("width"), dim("height")) {
        return Some(Geometry { width: w as u32, height: h as u32 });
    }
    let g = attrs.get("geometry")?.as_str()?;
    let (w, h) = g.trim().split_once(['x', 'X'])?;
    let (w, h): (u32, u32) = (w.trim().parse().ok()?, h.trim().parse().ok()?);
    (w > 0 && h > 0 && w <= 1 << 16 && h <= 1 << 16).then_some(Geometry { width: w, height: h })
}
