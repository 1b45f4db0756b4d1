//! TFRecord framing (`shared/reference/womd_metrics.md` section 6), streamed record by record:
//!
//! ```text
//! repeat: u64 length (LE) | u32 masked_crc32c(length bytes) | data[length] | u32 masked_crc32c(data)
//! masked(c) = ((c >> 15) | (c << 17)) + 0xA282EAD8  (mod 2^32), crc32c = Castagnoli
//! ```
//!
//! Both checksums are verified on read and written on write. Gzip-compressed streams (gzip over the
//! same framing) are detected by their magic bytes on read and chosen by a `.gz` extension on write.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::error::{CrcPart, RecordLoc, ScenarioError};

/// Largest record accepted (a WOMD scenario is about 1 MB); guards against absurd allocations.
pub const MAX_RECORD_LEN: u64 = 1 << 30;

const MASK_DELTA: u32 = 0xA282_EAD8;
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// TFRecord's masked CRC32C of `data`.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let c = crc32c::crc32c(data);
    c.rotate_right(15).wrapping_add(MASK_DELTA)
}

/// Opens a TFRecord file for streaming, transparently decompressing gzip (detected by magic bytes).
pub fn open_stream(path: &Path) -> Result<Box<dyn BufRead + Send>, ScenarioError> {
    let file = File::open(path).map_err(|source| ScenarioError::Open {
        path: path.to_owned(),
        source,
    })?;
    let mut raw = BufReader::with_capacity(1 << 18, file);
    let head = raw.fill_buf().map_err(|source| ScenarioError::Open {
        path: path.to_owned(),
        source,
    })?;
    if head.len() >= 2 && head[..2] == GZIP_MAGIC {
        let gz = flate2::bufread::MultiGzDecoder::new(raw);
        Ok(Box::new(BufReader::with_capacity(1 << 18, gz)))
    } else {
        Ok(Box::new(raw))
    }
}

/// Reads TFRecord records one at a time from a byte stream.
pub struct TfRecordReader<R> {
    inner: R,
    path: PathBuf,
    record: u64,
    offset: u64,
    ended: bool,
    /// After a length-CRC mismatch, scan forward for the next valid header instead of stopping.
    resync: bool,
    /// A header found by a resync scan, with its offset, to be used by the next call.
    pending: Option<([u8; 12], u64)>,
}

impl<R: Read> TfRecordReader<R> {
    /// `path` is used in error messages only.
    pub fn new(inner: R, path: impl Into<PathBuf>) -> Self {
        Self {
            inner,
            path: path.into(),
            record: 0,
            offset: 0,
            ended: false,
            resync: false,
            pending: None,
        }
    }

    /// Enables scanning for the next valid header after a corrupted length field.
    pub fn with_resync(mut self, on: bool) -> Self {
        self.resync = on;
        self
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn loc(&self, offset: u64) -> RecordLoc {
        RecordLoc {
            path: self.path.clone(),
            record: self.record,
            offset,
        }
    }

    /// Reads until `buf` is full or EOF; returns the number of bytes read.
    fn read_full(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let mut n = 0;
        while n < buf.len() {
            match self.inner.read(&mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(n)
    }

    /// Slides a 12-byte window forward one byte at a time from a bad header until the length checksum
    /// matches (a false match has probability 2^-32 per position); `None` at end of stream.
    fn scan_for_header(
        &mut self,
        mut header: [u8; 12],
        mut at: u64,
    ) -> std::io::Result<Option<([u8; 12], u64)>> {
        loop {
            let mut b = [0u8; 1];
            if self.read_full(&mut b)? == 0 {
                return Ok(None);
            }
            header.copy_within(1.., 0);
            header[11] = b[0];
            self.offset += 1;
            at += 1;
            let stored = u32::from_le_bytes(header[8..12].try_into().unwrap());
            if stored == masked_crc32c(&header[..8]) {
                return Ok(Some((header, at)));
            }
        }
    }

    fn fail(&mut self, e: ScenarioError) -> Option<Result<RecordLoc, ScenarioError>> {
        self.ended = true;
        Some(Err(e))
    }

    /// Reads the next record's payload into `buf`. Returns `None` at a clean end of stream, the record's
    /// location on success, or an error. After a data-CRC error the stream is positioned at the next
    /// record and reading may go on; after any other error the reader is finished.
    /// An empty stream (no bytes at all) is reported as `ScenarioError::Empty`.
    pub fn next_into(&mut self, buf: &mut Vec<u8>) -> Option<Result<RecordLoc, ScenarioError>> {
        if self.ended {
            return None;
        }
        let (header, header_start) = match self.pending.take() {
            Some(h) => h,
            None => {
                let start = self.offset;
                let mut header = [0u8; 12];
                let n = match self.read_full(&mut header) {
                    Ok(n) => n,
                    Err(source) => {
                        let loc = self.loc(start);
                        return self.fail(ScenarioError::Io { loc, source });
                    }
                };
                if n == 0 {
                    self.ended = true;
                    if self.record == 0 && start == 0 {
                        return Some(Err(ScenarioError::Empty {
                            path: self.path.clone(),
                        }));
                    }
                    return None;
                }
                if n < 12 {
                    let loc = self.loc(start);
                    let detail = format!("header has {n} of 12 bytes");
                    return self.fail(ScenarioError::Truncated { loc, detail });
                }
                self.offset += 12;
                (header, start)
            }
        };
        let stored = u32::from_le_bytes(header[8..12].try_into().unwrap());
        let computed = masked_crc32c(&header[..8]);
        if stored != computed {
            let err = ScenarioError::Crc {
                loc: self.loc(header_start),
                part: CrcPart::Length,
                stored,
                computed,
            };
            if !self.resync {
                return self.fail(err);
            }
            // Report this record as bad, and position at the next valid header (if any) for the next call.
            self.record += 1;
            match self.scan_for_header(header, header_start) {
                Ok(Some(found)) => self.pending = Some(found),
                Ok(None) => self.ended = true,
                Err(source) => {
                    let loc = self.loc(header_start);
                    return self.fail(ScenarioError::Io { loc, source });
                }
            }
            return Some(Err(err));
        }
        let len = u64::from_le_bytes(header[..8].try_into().unwrap());
        if len > MAX_RECORD_LEN {
            let loc = self.loc(header_start);
            return self.fail(ScenarioError::TooLarge {
                loc,
                len,
                limit: MAX_RECORD_LEN,
            });
        }
        let len = len as usize;
        buf.clear();
        // Read in chunks of at most 8 MiB, so a corrupt-but-checksummed huge length in a short file
        // cannot make us allocate its full size up front.
        let mut got = 0;
        while got < len {
            let want = (len - got).min(8 << 20);
            buf.resize(got + want, 0);
            match self.read_full(&mut buf[got..]) {
                Ok(n) => {
                    got += n;
                    if n < want {
                        buf.truncate(got);
                        break;
                    }
                }
                Err(source) => {
                    let loc = self.loc(header_start);
                    return self.fail(ScenarioError::Io { loc, source });
                }
            }
        }
        let loc = self.loc(header_start);
        if got < len {
            let detail = format!("data has {got} of {len} bytes");
            return self.fail(ScenarioError::Truncated { loc, detail });
        }
        let mut crc = [0u8; 4];
        let got_crc = match self.read_full(&mut crc) {
            Ok(n) => n,
            Err(source) => return self.fail(ScenarioError::Io { loc, source }),
        };
        if got_crc < 4 {
            let detail = format!("data checksum has {got_crc} of 4 bytes");
            return self.fail(ScenarioError::Truncated { loc, detail });
        }
        self.offset += len as u64 + 4;
        self.record += 1;
        let stored = u32::from_le_bytes(crc);
        let computed = masked_crc32c(buf);
        if stored != computed {
            return Some(Err(ScenarioError::Crc {
                loc,
                part: CrcPart::Data,
                stored,
                computed,
            }));
        }
        Some(Ok(loc))
    }
}

/// Writes TFRecord records.
pub struct TfRecordWriter<W: Write> {
    inner: W,
}

impl<W: Write> TfRecordWriter<W> {
    pub fn new(inner: W) -> Self {
        Self { inner }
    }

    pub fn write_record(&mut self, data: &[u8]) -> std::io::Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        self.inner.write_all(&len)?;
        self.inner.write_all(&masked_crc32c(&len).to_le_bytes())?;
        self.inner.write_all(data)?;
        self.inner.write_all(&masked_crc32c(data).to_le_bytes())
    }

    pub fn into_inner(self) -> W {
        self.inner
    }
}

/// A file sink, gzip-compressed when the path ends in `.gz`; `finish` flushes and reports errors that a
/// drop would swallow.
pub enum FileSink {
    Plain(BufWriter<File>),
    Gzip(flate2::write::GzEncoder<BufWriter<File>>),
}

impl FileSink {
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let f = BufWriter::with_capacity(1 << 18, File::create(path)?);
        if path.extension().is_some_and(|e| e == "gz") {
            // Level 6 with no header timestamp: the same input gives byte-identical output.
            Ok(FileSink::Gzip(
                flate2::GzBuilder::new()
                    .mtime(0)
                    .write(f, flate2::Compression::new(6)),
            ))
        } else {
            Ok(FileSink::Plain(f))
        }
    }

    pub fn finish(self) -> std::io::Result<()> {
        match self {
            FileSink::Plain(mut f) => f.flush(),
            FileSink::Gzip(g) => g.finish()?.flush(),
        }
    }
}

impl Write for FileSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            FileSink::Plain(f) => f.write(buf),
            FileSink::Gzip(g) => g.write(buf),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            FileSink::Plain(f) => f.flush(),
            FileSink::Gzip(g) => g.flush(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_check_value() {
        // The standard CRC-32C check value (reference section 6).
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn round_trip_and_crc_errors() {
        let mut w = TfRecordWriter::new(Vec::new());
        w.write_record(b"hello").unwrap();
        w.write_record(b"").unwrap();
        w.write_record(b"world!").unwrap();
        let bytes = w.into_inner();
        assert_eq!(bytes.len(), 3 * 16 + 11);
        let mut r = TfRecordReader::new(&bytes[..], "mem");
        let mut buf = Vec::new();
        let mut got = Vec::new();
        while let Some(x) = r.next_into(&mut buf) {
            let loc = x.unwrap();
            got.push((loc.record, loc.offset, buf.clone()));
        }
        assert_eq!(
            got,
            vec![
                (0, 0, b"hello".to_vec()),
                (1, 21, vec![]),
                (2, 37, b"world!".to_vec())
            ]
        );

        // Flip the first data byte of record 2: data CRC error, then the stream ends cleanly.
        let mut bad = bytes.clone();
        bad[37 + 12] ^= 0x40;
        let mut r = TfRecordReader::new(&bad[..], "mem");
        assert!(r.next_into(&mut buf).unwrap().is_ok());
        assert!(r.next_into(&mut buf).unwrap().is_ok());
        let e = r.next_into(&mut buf).unwrap().unwrap_err();
        assert!(
            matches!(
                e,
                ScenarioError::Crc {
                    part: CrcPart::Data,
                    ..
                }
            ),
            "{e}"
        );
        assert!(r.next_into(&mut buf).is_none());

        // Corrupt record 1's length: stops without resync, skips to record 2 with resync.
        let mut bad = bytes.clone();
        bad[21] ^= 1;
        let mut r = TfRecordReader::new(&bad[..], "mem");
        r.next_into(&mut buf).unwrap().unwrap();
        let e = r.next_into(&mut buf).unwrap().unwrap_err();
        assert!(
            matches!(
                e,
                ScenarioError::Crc {
                    part: CrcPart::Length,
                    ..
                }
            ),
            "{e}"
        );
        assert!(r.next_into(&mut buf).is_none());
        let mut r = TfRecordReader::new(&bad[..], "mem").with_resync(true);
        r.next_into(&mut buf).unwrap().unwrap();
        assert!(r.next_into(&mut buf).unwrap().is_err());
        let loc = r.next_into(&mut buf).unwrap().unwrap();
        assert_eq!((loc.offset, &buf[..]), (37, &b"world!"[..]));
    }
}
