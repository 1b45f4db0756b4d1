//! Scenarios: the in-memory types, WOMD TFRecord/protobuf IO and the synthetic world.

pub mod types;

pub use types::*;
