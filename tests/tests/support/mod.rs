//! Helpers shared by integration tests.
pub mod mtr;
pub mod official;
