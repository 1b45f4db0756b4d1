//! Reading and writing WOMD Scenario TFRecord files: a streaming per-file reader (`ScenarioReader`,
//! one record in memory at a time), a reader over a glob of shards with a seeded shuffle buffer
//! (`DatasetReader`), a `skip_bad` mode that skips and counts bad records (DESIGN.md section 9), and the
//! writer (`ScenarioWriter`, `write_scenarios`).

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use super::error::{RecordLoc, ScenarioError};
use super::proto::{decode_scenario, encode_scenario, DecodeFailure};
use super::rng::Rng;
use super::tfrecord::{open_stream, FileSink, TfRecordReader, TfRecordWriter};
use super::types::Scenario;

/// Decodes and validates one record's payload; errors carry `loc`.
pub fn decode_record(bytes: &[u8], loc: &RecordLoc) -> Result<Scenario, ScenarioError> {
    let s = decode_scenario(bytes).map_err(|e| match e {
        DecodeFailure::Wire(source) => ScenarioError::Decode {
            loc: loc.clone(),
            source,
        },
        DecodeFailure::Field(field) => ScenarioError::Invalid {
            loc: loc.clone(),
            field,
        },
    })?;
    s.validate().map_err(|field| ScenarioError::Invalid {
        loc: loc.clone(),
        field,
    })?;
    Ok(s)
}

/// Decodes and validates a serialized Scenario held in memory (reported as `<memory>`, record 0).
pub fn decode(bytes: &[u8]) -> Result<Scenario, ScenarioError> {
    decode_record(
        bytes,
        &RecordLoc {
            path: PathBuf::from("<memory>"),
            record: 0,
            offset: 0,
        },
    )
}

/// What a reader saw: records framed, scenarios returned, bad records skipped (in `skip_bad` mode).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadReport {
    pub scenarios: u64,
    pub skipped: u64,
    /// Messages of the first `MAX_REPORTED` skipped errors.
    pub errors: Vec<String>,
}

const MAX_REPORTED: usize = 32;

impl ReadReport {
    fn skip(&mut self, e: &ScenarioError) {
        self.skipped += 1;
        if self.errors.len() < MAX_REPORTED {
            self.errors.push(e.to_string());
        }
    }

    fn merge(&mut self, other: &ReadReport) {
        self.scenarios += other.scenarios;
        self.skipped += other.skipped;
        for e in &other.errors {
            if self.errors.len() < MAX_REPORTED {
                self.errors.push(e.clone());
            }
        }
    }
}

/// Streams the Scenarios of one TFRecord file (plain or gzip), one record at a time.
///
/// Without `skip_bad`, a bad record yields an `Err`; if its framing was intact (data CRC, protobuf or
/// validation error) the next call goes on with the next record, otherwise the iteration ends.
/// With `skip_bad`, bad records are skipped and counted in `report()`, and after a corrupted length
/// field the reader scans for the next valid record header.
pub struct ScenarioReader {
    records: TfRecordReader<Box<dyn BufRead + Send>>,
    buf: Vec<u8>,
    skip_bad: bool,
    report: ReadReport,
}

impl ScenarioReader {
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        Ok(Self::from_stream(open_stream(path)?, path))
    }

    /// Reads from any byte stream (plain TFRecord); `name` appears in errors.
    pub fn from_reader(r: impl Read + Send + 'static, name: impl Into<PathBuf>) -> Self {
        Self::from_stream(Box::new(BufReader::with_capacity(1 << 18, r)), name)
    }

    /// Reads from a buffered stream as it is (no buffer of its own: bytes in memory, `&[u8]`,
    /// need none); `name` appears in errors.
    pub fn from_bufread(r: impl BufRead + Send + 'static, name: impl Into<PathBuf>) -> Self {
        Self::from_stream(Box::new(r), name)
    }

    fn from_stream(s: Box<dyn BufRead + Send>, name: impl Into<PathBuf>) -> Self {
        Self {
            records: TfRecordReader::new(s, name),
            buf: Vec::new(),
            skip_bad: false,
            report: ReadReport::default(),
        }
    }

    /// Skip (and count) bad records instead of returning them as errors.
    pub fn skip_bad(mut self, on: bool) -> Self {
        self.skip_bad = on;
        self.records = self.records.with_resync(on);
        self
    }

    pub fn report(&self) -> &ReadReport {
        &self.report
    }

    pub fn path(&self) -> &Path {
        self.records.path()
    }
}

impl Iterator for ScenarioReader {
    type Item = Result<Scenario, ScenarioError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let res = match self.records.next_into(&mut self.buf)? {
                Ok(loc) => decode_record(&self.buf, &loc),
                Err(e) => Err(e),
            };
            match res {
                Ok(s) => {
                    self.report.scenarios += 1;
                    return Some(Ok(s));
                }
                Err(e) if self.skip_bad => self.report.skip(&e),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

/// All Scenarios of one file; the first bad record is an error.
pub fn read_scenarios(path: impl AsRef<Path>) -> Result<Vec<Scenario>, ScenarioError> {
    ScenarioReader::open(path)?.collect()
}

/// Writes Scenarios to a TFRecord file (gzip when the path ends in `.gz`).
pub struct ScenarioWriter {
    path: PathBuf,
    out: TfRecordWriter<FileSink>,
    count: usize,
}

impl ScenarioWriter {
    pub fn create(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref().to_owned();
        let sink = FileSink::create(&path).map_err(|source| ScenarioError::Write {
            path: path.clone(),
            source,
        })?;
        Ok(Self {
            path,
            out: TfRecordWriter::new(sink),
            count: 0,
        })
    }

    /// Validates and appends one Scenario.
    pub fn write(&mut self, s: &Scenario) -> Result<(), ScenarioError> {
        s.validate()
            .map_err(|field| ScenarioError::InvalidForWrite {
                path: self.path.clone(),
                index: self.count,
                id: s.scenario_id.clone(),
                field,
            })?;
        self.out
            .write_record(&encode_scenario(s))
            .map_err(|source| ScenarioError::Write {
                path: self.path.clone(),
                source,
            })?;
        self.count += 1;
        Ok(())
    }

    /// Flushes (and finishes gzip); returns the number of scenarios written.
    pub fn finish(self) -> Result<usize, ScenarioError> {
        let path = self.path;
        self.out
            .into_inner()
            .finish()
            .map_err(|source| ScenarioError::Write { path, source })?;
        Ok(self.count)
    }
}

/// Writes `scenarios` to one TFRecord file.
pub fn write_scenarios(
    path: impl AsRef<Path>,
    scenarios: &[Scenario],
) -> Result<(), ScenarioError> {
    let mut w = ScenarioWriter::create(path)?;
    for s in scenarios {
        w.write(s)?;
    }
    w.finish().map(|_| ())
}

/// The files matching a glob pattern, sorted; an error when none match.
pub fn glob_files(pattern: &str) -> Result<Vec<PathBuf>, ScenarioError> {
    let paths = glob::glob(pattern).map_err(|e| ScenarioError::Glob {
        pattern: pattern.to_owned(),
        detail: e.to_string(),
    })?;
    let mut files = Vec::new();
    for p in paths {
        let p = p.map_err(|e| ScenarioError::Glob {
            pattern: pattern.to_owned(),
            detail: e.to_string(),
        })?;
        if p.is_file() {
            files.push(p);
        }
    }
    if files.is_empty() {
        return Err(ScenarioError::Glob {
            pattern: pattern.to_owned(),
            detail: "no files match".into(),
        });
    }
    files.sort();
    Ok(files)
}

/// Streams the Scenarios of many shards (a glob), optionally through a seeded shuffle buffer: the
/// file order is shuffled, and each output is drawn uniformly from a buffer of `buffer` scenarios
/// (as tf.data's `shuffle`). Memory holds at most `buffer` scenarios plus one record.
pub struct DatasetReader {
    files: Vec<PathBuf>,
    next_file: usize,
    current: Option<ScenarioReader>,
    skip_bad: bool,
    shuffle: Option<(usize, Rng)>,
    buffer: Vec<Scenario>,
    report: ReadReport,
}

impl DatasetReader {
    /// All files matching `pattern` (sorted by name).
    pub fn open(pattern: &str) -> Result<Self, ScenarioError> {
        Ok(Self::from_files(glob_files(pattern)?))
    }

    pub fn from_files(files: Vec<PathBuf>) -> Self {
        Self {
            files,
            next_file: 0,
            current: None,
            skip_bad: false,
            shuffle: None,
            buffer: Vec::new(),
            report: ReadReport::default(),
        }
    }

    /// Shuffle with a buffer of `buffer` scenarios (>= 1) and the given seed.
    pub fn shuffle(mut self, buffer: usize, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        rng.shuffle(&mut self.files);
        self.shuffle = Some((buffer.max(1), rng));
        self
    }

    /// Skip and count bad records (and unreadable files) instead of returning errors.
    pub fn skip_bad(mut self, on: bool) -> Self {
        self.skip_bad = on;
        self
    }

    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Totals over the files read so far.
    pub fn report(&self) -> ReadReport {
        let mut r = self.report.clone();
        if let Some(c) = &self.current {
            r.merge(c.report());
        }
        r
    }

    fn next_unshuffled(&mut self) -> Option<Result<Scenario, ScenarioError>> {
        loop {
            if let Some(cur) = &mut self.current {
                match cur.next() {
                    Some(x) => return Some(x),
                    None => {
                        self.report.merge(cur.report());
                        self.current = None;
                    }
                }
            }
            let path = self.files.get(self.next_file)?.clone();
            self.next_file += 1;
            match ScenarioReader::open(&path) {
                Ok(r) => self.current = Some(r.skip_bad(self.skip_bad)),
                Err(e) if self.skip_bad => self.report.skip(&e),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

impl Iterator for DatasetReader {
    type Item = Result<Scenario, ScenarioError>;

    fn next(&mut self) -> Option<Self::Item> {
        let Some((size, _)) = self.shuffle else {
            return self.next_unshuffled();
        };
        while self.buffer.len() < size {
            match self.next_unshuffled() {
                Some(Ok(s)) => self.buffer.push(s),
                Some(Err(e)) => return Some(Err(e)),
                None => break,
            }
        }
        if self.buffer.is_empty() {
            return None;
        }
        let rng = &mut self.shuffle.as_mut().expect("shuffle set above").1;
        let i = rng.below(self.buffer.len());
        Some(Ok(self.buffer.swap_remove(i)))
    }
}
