//! Errors of the WOMD readers and writers (DESIGN.md section 9): every error names the file, and where
//! it concerns a record, the record's index and byte offset (in the decompressed stream for gzip files)
//! and the field at fault, e.g. `a.tfrecord: record 0 at byte 0: tracks[3] (id 17): 90 states, expected 91`.

use std::fmt;
use std::path::PathBuf;

/// Where in a TFRecord stream something went wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordLoc {
    pub path: PathBuf,
    /// 0-based index of the record in its file.
    pub record: u64,
    /// Byte offset of the record's header in the (decompressed) stream.
    pub offset: u64,
}

impl fmt::Display for RecordLoc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: record {} at byte {}",
            self.path.display(),
            self.record,
            self.offset
        )
    }
}

/// Which checksum of a record failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CrcPart {
    Length,
    Data,
}

impl fmt::Display for CrcPart {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CrcPart::Length => "length",
            CrcPart::Data => "data",
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{}: cannot open: {source}", path.display())]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{loc}: read error: {source}")]
    Io {
        loc: RecordLoc,
        source: std::io::Error,
    },
    #[error("{}: empty file (no TFRecord records)", path.display())]
    Empty { path: PathBuf },
    #[error("{loc}: truncated record: {detail}")]
    Truncated { loc: RecordLoc, detail: String },
    #[error("{loc}: {part} CRC mismatch (stored {stored:#010x}, computed {computed:#010x})")]
    Crc {
        loc: RecordLoc,
        part: CrcPart,
        stored: u32,
        computed: u32,
    },
    #[error("{loc}: record length {len} exceeds the limit of {limit} bytes")]
    TooLarge {
        loc: RecordLoc,
        len: u64,
        limit: u64,
    },
    #[error("{loc}: not a Scenario protobuf: {source}")]
    Decode {
        loc: RecordLoc,
        source: prost::DecodeError,
    },
    #[error("{loc}: {field}")]
    Invalid { loc: RecordLoc, field: String },
    #[error("glob pattern {pattern:?}: {detail}")]
    Glob { pattern: String, detail: String },
    #[error("{}: write error: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: scenario {index} ({id:?}) is invalid, not written: {field}", path.display())]
    InvalidForWrite {
        path: PathBuf,
        index: usize,
        id: String,
        field: String,
    },
}

impl ScenarioError {
    /// The record location, where the error concerns one record.
    pub fn loc(&self) -> Option<&RecordLoc> {
        match self {
            ScenarioError::Io { loc, .. }
            | ScenarioError::Truncated { loc, .. }
            | ScenarioError::Crc { loc, .. }
            | ScenarioError::TooLarge { loc, .. }
            | ScenarioError::Decode { loc, .. }
            | ScenarioError::Invalid { loc, .. } => Some(loc),
            _ => None,
        }
    }

    /// True for errors confined to one record's payload: the framing is intact, so a reader can
    /// go on with the next record.
    pub fn is_record_local(&self) -> bool {
        matches!(
            self,
            ScenarioError::Decode { .. }
                | ScenarioError::Invalid { .. }
                | ScenarioError::Crc {
                    part: CrcPart::Data,
                    ..
                }
        )
    }
}
