//! eval (see DESIGN.md).
