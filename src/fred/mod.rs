//! The FRED dataset: annotation files, split files and the sequence folder layout.

pub mod align;
pub mod annotations;
pub mod sequence;
pub mod splits;
