//! Prophesee HDF5 event files (FRED's current release, `Event/events.hdf5`): `/CD/events`
//! chunks compressed with ECF (HDF5 filter 36559), decoded natively, with no HDF5 C library and
//! no ECF plugin.
//!
//! - [`ecf`]: the chunk codec (decoder and encoder).
//! - [`container`]: the HDF5 side (chunk table, `/CD/indexes`, `/EXT_TRIGGER/events`,
//!   geometry), through the pure-Rust `hdf5-pure` crate.
//! - [`Hdf5Source`]: the streaming [`EventSource`](crate::events::EventSource), decoding chunks
//!   in parallel, with time seeking.
//! - [`Hdf5Writer`] ([`create`]): an [`EventSink`](crate::events::EventSink) writing the same
//!   layout with ECF chunks.
//!
//! Times are used exactly as stored: no time shift is applied. Geometry comes from root
//! attributes `width`/`height` (or `geometry = "WxH"`) and defaults to 1280×720 (FRED's camera)
//! when the file has none; events outside it are dropped and counted (`DecodeStats::out_of_sensor`),
//! as the `.raw` readers do.

pub mod container;
pub mod ecf;
mod source;
pub mod writer;

pub use container::{Container, DEFAULT_GEOMETRY, ECF_FILTER_ID};
pub use source::Hdf5Source;
pub use writer::{create, Hdf5Writer};

use crate::error::Result;
use std::path::Path;

/// Open a Prophesee HDF5 event file for streaming. Reads the metadata (chunk table, index,
/// triggers); decodes no events yet.
pub fn open(path: &Path) -> Result<Hdf5Source> {
    Ok(Hdf5Source::new(Container::open(path)?))
}
