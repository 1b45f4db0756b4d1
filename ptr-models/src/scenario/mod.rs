//! Scenarios: the in-memory types, WOMD TFRecord/protobuf IO and the synthetic world.
//!
//! - `types`: the plain Scenario types and their lookups; `validate`: `Scenario::validate`.
//! - `proto`: prost messages of scenario.proto / map.proto and conversions.
//! - `tfrecord`: TFRecord framing with masked CRC32C, gzip detection.
//! - `reader`: streaming file reader, glob reader with shuffle buffer, skip-bad mode, writer.
//! - `summary`: the `ptr inspect` summary.
//! - `rng`: the fixed PRNG used by the shuffle buffer and the synthetic world.
//! - `synth`: the seeded synthetic world (`synth::generate`, `generate_dataset`, `write_dataset`).
//! - `error`: `ScenarioError` (file, record, byte offset, field); `fixtures`: locating `shared/data`.

pub mod error;
pub mod fixtures;
pub mod proto;
pub mod reader;
pub mod rng;
pub mod summary;
pub mod synth;
pub mod tfrecord;
pub mod types;
pub mod validate;

pub use error::{CrcPart, RecordLoc, ScenarioError};
pub use reader::{
    decode, decode_record, glob_files, read_scenarios, write_scenarios, DatasetReader, ReadReport,
    ScenarioReader, ScenarioWriter,
};
pub use types::*;
