//! synth (see DESIGN.md).
