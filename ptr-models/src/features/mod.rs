//! features (see DESIGN.md).
