//! track (see DESIGN.md).
