//! viz (see DESIGN.md).
