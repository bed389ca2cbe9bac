//! A Prophesee-layout HDF5 writer with ECF-compressed chunks, for tests and the synthetic
//! generator. It writes the smallest faithful subset of the format by hand (hdf5-pure's writer
//! cannot store pre-compressed chunks under a custom filter id): superblock v0, v1 object
//! headers, symbol-table groups, `/CD/events` chunked (16 384 events) with filter 36559 and a
//! v1 chunk B-tree, `/CD/indexes` with its `offset` attribute, `/EXT_TRIGGER/events`, and root
//! attributes `version`, `width`, `height`.
//!
//! Events stream to disk chunk by chunk; the index (16 bytes per 2 ms of recording) and the
//! triggers are kept until [`finish`](EventSink::finish). Checked with this crate's reader
//! (hdf5-pure); not checked against libhdf5/h5py here (none installed).

use super::container::{EVENT_RECORD, INDEX_RECORD, INDEX_STEP_US, TRIGGER_RECORD};
use super::ecf::{self, EventSlice};
use super::ECF_FILTER_ID;
use crate::error::{Error, Result};
use crate::events::{EventBatch, EventSink, Geometry, Trigger};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Events per `/CD/events` chunk, as Metavision writes.
pub const CHUNK_EVENTS: usize = 16_384;
const UNDEF: u64 = u64::MAX;
const SUPERBLOCK_BYTES: u64 = 96;
/// v1 B-tree "K" for chunk indexes (superblock v0 default): up to 2K children per node.
const CHUNK_BTREE_K: usize = 32;
const GROUP_LEAF_K: usize = 4;
const GROUP_INTERNAL_K: usize = 16;
/// Bound on `/CD/indexes` entries kept in memory (16 bytes each; 2^26 entries = 37 hours).
const MAX_INDEX_ENTRIES: i64 = 1 << 26;

/// A streaming writer of Prophesee HDF5 event files.
pub struct Hdf5Writer {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    /// Next free file address.
    at: u64,
    geometry: Geometry,
    pending: EventBatch,
    chunks: Vec<Stored>,
    n_events: u64,
    scratch: Vec<u8>,
    t_first: Option<i64>,
    t_max: i64,
    /// `/CD/indexes` entries (event id, time relative to the first event).
    index: Vec<(u64, i64)>,
    triggers: Vec<Trigger>,
}

/// A chunk written to the file: first element, address, stored bytes, filter mask.
#[derive(Clone, Copy)]
struct Stored {
    first: u64,
    address: u64,
    size: u32,
}

/// Create `path` (truncating) for writing events of the given sensor geometry.
pub fn create(path: &Path, geometry: Geometry) -> Result<Hdf5Writer> {
    let file = std::fs::File::create(path).map_err(|e| Error::write(path, e))?;
    let mut out = std::io::BufWriter::with_capacity(1 << 20, file);
    // The superblock is written last, once the root's address is known.
    out.write_all(&[0; SUPERBLOCK_BYTES as usize]).map_err(|e| Error::write(path, e))?;
    Ok(Hdf5Writer {
        path: path.to_path_buf(),
        out,
        at: SUPERBLOCK_BYTES,
        geometry,
        pending: EventBatch::with_capacity(CHUNK_EVENTS),
        chunks: Vec::new(),
        n_events: 0,
        scratch: Vec::new(),
        t_first: None,
        t_max: i64::MIN,
        index: vec![(0, -1)],
        triggers: Vec::new(),
    })
}

impl Hdf5Writer {
    fn put(&mut self, bytes: &[u8]) -> Result<u64> {
        let address = self.at;
        self.out.write_all(bytes).map_err(|e| Error::write(&self.path, e))?;
        self.at += bytes.len() as u64;
        Ok(address)
    }

    fn flush_chunk(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        self.scratch.clear();
        let ev = EventSlice::of(&self.pending, 0..self.pending.len());
        ecf::encode(&ev, None, &mut self.scratch).map_err(|e| {
            Error::unsupported(&self.path, format!("event {} onwards: {e}", self.n_events))
        })?;
        let bytes = std::mem::take(&mut self.scratch);
        let address = self.put(&bytes)?;
        self.scratch = bytes;
        self.chunks.push(Stored { first: self.n_events, address, size: self.scratch.len() as u32 });
        self.n_events += self.pending.len() as u64;
        self.pending.clear();
        Ok(())
    }

    /// Extend the index for the event with dataset id `id` at time `t`.
    fn index_event(&mut self, id: u64, t: i64) -> Result<()> {
        let first = *self.t_first.get_or_insert(t);
        // A running maximum keeps the index monotonic when times step back.
        self.t_max = self.t_max.max(t);
        let rel = self.t_max.saturating_sub(first);
        if rel / INDEX_STEP_US >= MAX_INDEX_ENTRIES {
            return Err(Error::unsupported(
                &self.path,
                format!(
                    "event {id} at t = {t} µs is {rel} µs after the first event: the time index \
                     would exceed {MAX_INDEX_ENTRIES} entries"
                ),
            ));
        }
        while self.index.len() as i64 - 1 <= rel / INDEX_STEP_US {
            self.index.push((id, rel));
        }
        Ok(())
    }
}

impl EventSink for Hdf5Writer {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        let mut i = 0;
        while i < batch.len() {
            let take = (CHUNK_EVENTS - self.pending.len()).min(batch.len() - i);
            for k in i..i + take {
                let id = self.n_events + self.pending.len() as u64 + (k - i) as u64;
                self.index_event(id, batch.t[k])?;
            }
            self.pending.t.extend_from_slice(&batch.t[i..i + take]);
            self.pending.x.extend_from_slice(&batch.x[i..i + take]);
            self.pending.y.extend_from_slice(&batch.y[i..i + take]);
            self.pending.p.extend_from_slice(&batch.p[i..i + take]);
            i += take;
            if self.pending.len() == CHUNK_EVENTS {
                self.flush_chunk()?;
            }
        }
        Ok(())
    }

    fn write_triggers(&mut self, triggers: &[Trigger]) -> Result<()> {
        self.triggers.extend_from_slice(triggers);
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        self.flush_chunk()?;
        let n = self.n_events;
        // /CD/events: ECF chunks already on disk; its B-tree now.
        let ev_chunks: Vec<(u64, u64, u32)> =
            self.chunks.iter().map(|c| (c.first, c.address, c.size)).collect();
        let ev_btree = self.chunk_btree(&ev_chunks, CHUNK_EVENTS as u64)?;
        // /CD/indexes and /EXT_TRIGGER/events: unfiltered, written whole chunks at a time.
        let index_rows: Vec<u8> = if n == 0 {
            vec![]
        } else {
            self.index
                .iter()
                .flat_map(|&(id, ts)| [id.to_le_bytes(), ts.to_le_bytes()].concat())
                .collect()
        };
        let n_index = (index_rows.len() / INDEX_RECORD) as u64;
        let index_btree = self.raw_dataset(&index_rows, INDEX_RECORD)?;
        let trig_rows: Vec<u8> = self
            .triggers
            .iter()
            .flat_map(|t| {
                let mut r = [0u8; TRIGGER_RECORD];
                r[0..2].copy_from_slice(&(t.value as i16).to_le_bytes());
                r[8..16].copy_from_slice(&t.t.to_le_bytes());
                r[16..18].copy_from_slice(&(t.id as i16).to_le_bytes());
                r
            })
            .collect();
        let n_trig = self.triggers.len() as u64;
        let trig_btree = self.raw_dataset(&trig_rows, TRIGGER_RECORD)?;

        let ev_type = compound(
            EVENT_RECORD as u32,
            &[("x", 0, 2, false), ("y", 2, 2, false), ("p", 4, 2, true), ("t", 8, 8, true)],
        );
        let ix_type = compound(INDEX_RECORD as u32, &[("id", 0, 8, false), ("ts", 8, 8, true)]);
        let tr_type = compound(
            TRIGGER_RECORD as u32,
            &[("p", 0, 2, true), ("t", 8, 8, true), ("id", 16, 2, true)],
        );
        let mut ev_msgs =
            dataset_messages(n, &ev_type, CHUNK_EVENTS as u32, EVENT_RECORD, ev_btree);
        ev_msgs.push((0x000B, ecf_pipeline()));
        let ev_oh = self.put(&object_header(&ev_msgs))?;
        let mut ix_msgs =
            dataset_messages(n_index, &ix_type, CHUNK_EVENTS as u32, INDEX_RECORD, index_btree);
        if let Some(first) = self.t_first {
            ix_msgs.push((0x000C, string_attr("offset", &first.saturating_neg().to_string())));
        }
        let ix_oh = self.put(&object_header(&ix_msgs))?;
        let tr_msgs =
            dataset_messages(n_trig, &tr_type, CHUNK_EVENTS as u32, TRIGGER_RECORD, trig_btree);
        let tr_oh = self.put(&object_header(&tr_msgs))?;

        let cd = self.group(&[("events", ev_oh), ("indexes", ix_oh)], vec![])?;
        let ext = self.group(&[("events", tr_oh)], vec![])?;
        let root_attrs = vec![
            (0x000C, string_attr("version", "1.0")),
            (0x000C, int_attr("width", self.geometry.width as i64)),
            (0x000C, int_attr("height", self.geometry.height as i64)),
        ];
        let root = self.group(&[("CD", cd.0), ("EXT_TRIGGER", ext.0)], root_attrs)?;
        let eof = self.at;
        let sb = superblock(eof, root);
        let path = self.path.clone();
        let werr = |e| Error::write(&path, e);
        self.out.seek(SeekFrom::Start(0)).map_err(werr)?;
        self.out.write_all(&sb).map_err(werr)?;
        self.out.flush().map_err(werr)?;
        Ok(())
    }
}

impl Hdf5Writer {
    /// Write unfiltered chunks of `rows` (records of `record` bytes, whole chunks, zero-padded)
    /// and their B-tree; returns the B-tree address (UNDEF when empty).
    fn raw_dataset(&mut self, rows: &[u8], record: usize) -> Result<u64> {
        let chunk_bytes = CHUNK_EVENTS * record;
        let mut chunks = vec![];
        for (k, part) in rows.chunks(chunk_bytes).enumerate() {
            let mut whole = part.to_vec();
            whole.resize(chunk_bytes, 0);
            let address = self.put(&whole)?;
            chunks.push(((k * CHUNK_EVENTS) as u64, address, chunk_bytes as u32));
        }
        self.chunk_btree(&chunks, CHUNK_EVENTS as u64)
    }

    /// A v1 B-tree (type 1) over chunks `(first element, address, stored size)`, built bottom
    /// up with up to 2K children per node; returns the root's address (UNDEF when empty).
    fn chunk_btree(&mut self, chunks: &[(u64, u64, u32)], chunk_len: u64) -> Result<u64> {
        if chunks.is_empty() {
            return Ok(UNDEF);
        }
        // Each entry: (first key: (size, offset), child address); plus the end offset.
        let end = chunks.last().map_or(0, |c| c.0 + chunk_len);
        let mut level: Vec<((u32, u64), u64)> =
            chunks.iter().map(|&(f, a, s)| ((s, f), a)).collect();
        let mut depth = 0u8;
        loop {
            let mut next = vec![];
            let groups: Vec<_> = level.chunks(2 * CHUNK_BTREE_K).map(|g| g.to_vec()).collect();
            let single = groups.len() == 1;
            for (gi, g) in groups.iter().enumerate() {
                let end_key = groups.get(gi + 1).map_or(end, |ng| ng[0].0 .1);
                let node = btree_chunk_node(depth, g, end_key);
                let address = self.put(&node)?;
                next.push((g[0].0, address));
            }
            if single {
                return Ok(next[0].1);
            }
            level = next;
            depth += 1;
        }
    }

    /// A symbol-table group holding `children` (name, object header address); returns its
    /// (object header, B-tree, local heap) addresses.
    fn group(
        &mut self,
        children: &[(&str, u64)],
        mut messages: Vec<(u16, Vec<u8>)>,
    ) -> Result<(u64, u64, u64)> {
        let mut sorted = children.to_vec();
        sorted.sort_by(|a, b| a.0.cmp(b.0));
        // Local heap data: "" at 0, then each name padded to 8, then one free block.
        let mut data = vec![0u8; 8];
        let mut offsets = vec![];
        for (name, _) in &sorted {
            offsets.push(data.len() as u64);
            data.extend_from_slice(name.as_bytes());
            data.push(0);
            pad8(&mut data);
        }
        let free_at = data.len() as u64;
        data.extend_from_slice(&1u64.to_le_bytes()); // next free block: none (libhdf5's 1)
        data.extend_from_slice(&16u64.to_le_bytes());
        let data_addr = self.put(&data)?;
        let mut heap = b"HEAP".to_vec();
        heap.extend_from_slice(&[0, 0, 0, 0]);
        heap.extend_from_slice(&(data.len() as u64).to_le_bytes());
        heap.extend_from_slice(&free_at.to_le_bytes());
        heap.extend_from_slice(&data_addr.to_le_bytes());
        let heap_addr = self.put(&heap)?;
        // One symbol-table node (room for 2·leaf-K entries).
        let mut snod = b"SNOD".to_vec();
        snod.extend_from_slice(&[1, 0]);
        snod.extend_from_slice(&(sorted.len() as u16).to_le_bytes());
        for (k, (_, oh)) in sorted.iter().enumerate() {
            snod.extend_from_slice(&offsets[k].to_le_bytes());
            snod.extend_from_slice(&oh.to_le_bytes());
            snod.extend_from_slice(&[0; 24]); // cache type 0, reserved, scratch pad
        }
        snod.resize(8 + 2 * GROUP_LEAF_K * 40, 0);
        let snod_addr = self.put(&snod)?;
        // A one-leaf group B-tree (type 0): keys are heap offsets of names.
        let mut tree = b"TREE".to_vec();
        tree.extend_from_slice(&[0, 0]);
        tree.extend_from_slice(&1u16.to_le_bytes());
        tree.extend_from_slice(&UNDEF.to_le_bytes());
        tree.extend_from_slice(&UNDEF.to_le_bytes());
        tree.extend_from_slice(&0u64.to_le_bytes());
        tree.extend_from_slice(&snod_addr.to_le_bytes());
        tree.extend_from_slice(&offsets.last().copied().unwrap_or(0).to_le_bytes());
        tree.resize(24 + (2 * GROUP_INTERNAL_K + 1) * 8 + 2 * GROUP_INTERNAL_K * 8, 0);
        let tree_addr = self.put(&tree)?;
        let mut stab = tree_addr.to_le_bytes().to_vec();
        stab.extend_from_slice(&heap_addr.to_le_bytes());
        messages.insert(0, (0x0011, stab));
        let oh = self.put(&object_header(&messages))?;
        Ok((oh, tree_addr, heap_addr))
    }
}

fn pad8(v: &mut Vec<u8>) {
    while !v.len().is_multiple_of(8) {
        v.push(0);
    }
}

/// A v1 B-tree node of chunk keys (size, filter mask 0, offsets [first, 0]) and children.
fn btree_chunk_node(level: u8, entries: &[((u32, u64), u64)], end: u64) -> Vec<u8> {
    let key = |v: &mut Vec<u8>, size: u32, offset: u64| {
        v.extend_from_slice(&size.to_le_bytes());
        v.extend_from_slice(&0u32.to_le_bytes());
        v.extend_from_slice(&offset.to_le_bytes());
        v.extend_from_slice(&0u64.to_le_bytes());
    };
    let mut v = b"TREE".to_vec();
    v.extend_from_slice(&[1, level]);
    v.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    v.extend_from_slice(&UNDEF.to_le_bytes());
    v.extend_from_slice(&UNDEF.to_le_bytes());
    for &((size, offset), child) in entries {
        key(&mut v, size, offset);
        v.extend_from_slice(&child.to_le_bytes());
    }
    key(&mut v, 0, end);
    // Readers read whole nodes: allocate room for 2K children.
    v.resize(24 + (2 * CHUNK_BTREE_K + 1) * 24 + 2 * CHUNK_BTREE_K * 8, 0);
    v
}

/// v1 fixed-point datatype (little-endian).
fn fixed_point(size: u32, signed: bool) -> Vec<u8> {
    let mut v = vec![0x10, if signed { 0x08 } else { 0 }, 0, 0];
    v.extend_from_slice(&size.to_le_bytes());
    v.extend_from_slice(&0u16.to_le_bytes());
    v.extend_from_slice(&((size * 8) as u16).to_le_bytes());
    v
}

/// v1 compound datatype of integer members (name, offset, size, signed).
fn compound(size: u32, members: &[(&str, u32, u32, bool)]) -> Vec<u8> {
    let mut v = vec![0x16, members.len() as u8, 0, 0];
    v.extend_from_slice(&size.to_le_bytes());
    for &(name, offset, msize, signed) in members {
        // The name with its null, padded to a multiple of 8 counted from the name's start.
        let mut padded = name.as_bytes().to_vec();
        padded.push(0);
        pad8(&mut padded);
        v.extend_from_slice(&padded);
        v.extend_from_slice(&offset.to_le_bytes());
        v.extend_from_slice(&[0; 28]); // rank 0, reserved, permutation, reserved, dim sizes
        v.extend_from_slice(&fixed_point(msize, signed));
    }
    v
}

/// Dataspace (v1, rank 1, unlimited max), datatype, fill value (v2), chunked layout (v3).
fn dataset_messages(
    n: u64,
    dtype: &[u8],
    chunk: u32,
    record: usize,
    btree: u64,
) -> Vec<(u16, Vec<u8>)> {
    let mut space = vec![1, 1, 1, 0, 0, 0, 0, 0];
    space.extend_from_slice(&n.to_le_bytes());
    space.extend_from_slice(&UNDEF.to_le_bytes());
    let fill = vec![2, 3, 2, 0]; // v2: incremental allocation, fill never written, undefined
    let mut layout = vec![3, 2, 2];
    layout.extend_from_slice(&btree.to_le_bytes());
    layout.extend_from_slice(&chunk.to_le_bytes());
    layout.extend_from_slice(&(record as u32).to_le_bytes());
    vec![(0x0001, space), (0x0003, dtype.to_vec()), (0x0005, fill), (0x0008, layout)]
}

/// Filter pipeline (v1) with the one optional ECF filter, no client data.
fn ecf_pipeline() -> Vec<u8> {
    let mut v = vec![1, 1, 0, 0, 0, 0, 0, 0];
    v.extend_from_slice(&ECF_FILTER_ID.to_le_bytes());
    v.extend_from_slice(&8u16.to_le_bytes()); // name length, padded
    v.extend_from_slice(&1u16.to_le_bytes()); // optional
    v.extend_from_slice(&0u16.to_le_bytes()); // client data values
    v.extend_from_slice(b"ecf\0\0\0\0\0");
    v
}

/// Attribute message (v1) with a scalar dataspace.
fn attr(name: &str, dtype: &[u8], data: &[u8]) -> Vec<u8> {
    let scalar = [1u8, 0, 0, 0, 0, 0, 0, 0];
    let mut v = vec![1, 0];
    v.extend_from_slice(&(name.len() as u16 + 1).to_le_bytes());
    v.extend_from_slice(&(dtype.len() as u16).to_le_bytes());
    v.extend_from_slice(&(scalar.len() as u16).to_le_bytes());
    v.extend_from_slice(name.as_bytes());
    v.push(0);
    pad8(&mut v);
    v.extend_from_slice(dtype);
    pad8(&mut v);
    v.extend_from_slice(&scalar);
    v.extend_from_slice(data);
    v
}

/// A fixed-length, null-terminated ASCII string attribute.
fn string_attr(name: &str, value: &str) -> Vec<u8> {
    let len = value.len() as u32 + 1;
    let mut dtype = vec![0x13, 0, 0, 0];
    dtype.extend_from_slice(&len.to_le_bytes());
    let mut data = value.as_bytes().to_vec();
    data.push(0);
    attr(name, &dtype, &data)
}

fn int_attr(name: &str, value: i64) -> Vec<u8> {
    attr(name, &fixed_point(8, true), &value.to_le_bytes())
}

/// A v1 object header holding `messages` (type, body), each padded to 8 bytes.
fn object_header(messages: &[(u16, Vec<u8>)]) -> Vec<u8> {
    let mut body = vec![];
    for (kind, data) in messages {
        let mut d = data.clone();
        pad8(&mut d);
        body.extend_from_slice(&kind.to_le_bytes());
        body.extend_from_slice(&(d.len() as u16).to_le_bytes());
        body.extend_from_slice(&[0; 4]); // flags, reserved
        body.extend_from_slice(&d);
    }
    let mut v = vec![1, 0];
    v.extend_from_slice(&(messages.len() as u16).to_le_bytes());
    v.extend_from_slice(&1u32.to_le_bytes());
    v.extend_from_slice(&(body.len() as u32).to_le_bytes());
    v.extend_from_slice(&[0; 4]);
    v.extend_from_slice(&body);
    v
}

/// Superblock v0 with the root group's symbol-table entry (cache type 1: B-tree and heap).
fn superblock(eof: u64, root: (u64, u64, u64)) -> Vec<u8> {
    let mut v = b"\x89HDF\r\n\x1a\n".to_vec();
    v.extend_from_slice(&[0, 0, 0, 0, 0, 8, 8, 0]);
    v.extend_from_slice(&(GROUP_LEAF_K as u16).to_le_bytes());
    v.extend_from_slice(&(GROUP_INTERNAL_K as u16).to_le_bytes());
    v.extend_from_slice(&0u32.to_le_bytes());
    v.extend_from_slice(&0u64.to_le_bytes()); // base address
    v.extend_from_slice(&UNDEF.to_le_bytes()); // free-space info
    v.extend_from_slice(&eof.to_le_bytes());
    v.extend_from_slice(&UNDEF.to_le_bytes()); // driver info
    v.extend_from_slice(&0u64.to_le_bytes()); // root link name offset
    v.extend_from_slice(&root.0.to_le_bytes());
    v.extend_from_slice(&1u32.to_le_bytes());
    v.extend_from_slice(&0u32.to_le_bytes());
    v.extend_from_slice(&root.1.to_le_bytes());
    v.extend_from_slice(&root.2.to_le_bytes());
    debug_assert_eq!(v.len() as u64, SUPERBLOCK_BYTES);
    v
}
