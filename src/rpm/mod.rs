//! rpm (see DESIGN.md).
