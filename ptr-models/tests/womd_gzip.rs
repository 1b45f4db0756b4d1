//! Gzip-compressed TFRecords: detected by magic bytes whatever the file name, and a truncated gzip
//! stream is an error naming the file and record, not a panic; skipping bad records keeps exactly
//! the whole records before the cut.

use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
use ptr_models::scenario::*;

#[test]
fn gzip_detected_by_magic_and_truncation_reported() {
    let scenarios = generate_dataset(&SynthConfig::default(), 3, 99);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let gz = dir.join("a.tfrecord.gz");
    write_scenarios(&gz, &scenarios).unwrap();
    let bytes = std::fs::read(&gz).unwrap();
    assert_eq!(&bytes[..2], &[0x1f, 0x8b], "not gzip");
    // Same content under a name without .gz: detected by the magic bytes.
    let plain_name = dir.join("b.tfrecord");
    std::fs::write(&plain_name, &bytes).unwrap();
    assert_eq!(read_scenarios(&plain_name).unwrap(), scenarios);
    // Truncated compressed stream: an error (never a panic) that names the file and a record.
    let cut = dir.join("c.tfrecord.gz");
    // Three quarters: the first record is ~60 % of the data, so a cut at half left no whole
    // record (and the old `good < 3` check passed with none kept).
    let keep = &bytes[..bytes.len() * 3 / 4];
    std::fs::write(&cut, keep).unwrap();
    let err = read_scenarios(&cut).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("c.tfrecord.gz") && err.loc().is_some(),
        "{msg}"
    );
    // skip_bad keeps exactly the records before the cut: as many as whole TFRecord frames fit in
    // what the cut stream still decompresses to (computed here with flate2 directly), and at
    // least one (else the check would pass for a reader that drops everything).
    let whole = whole_frames(&decodable_prefix(keep));
    assert!(
        (1..3).contains(&whole),
        "the cut leaves {whole} whole records"
    );
    let mut r = ScenarioReader::open(&cut).unwrap().skip_bad(true);
    let good: Vec<Scenario> = r.by_ref().filter_map(Result::ok).collect();
    assert_eq!(r.report().skipped, 1, "{:?}", r.report());
    assert_eq!(good.len(), whole, "{:?}", r.report());
    assert_eq!(good, scenarios[..whole]);
}

/// The bytes a truncated gzip stream still decompresses to (read until the decoder fails).
fn decodable_prefix(gz: &[u8]) -> Vec<u8> {
    use std::io::Read;
    let mut d = flate2::read::MultiGzDecoder::new(gz);
    let (mut out, mut buf) = (Vec::new(), [0u8; 4096]);
    while let Ok(n) = d.read(&mut buf) {
        if n == 0 {
            break;
        }
        out.extend_from_slice(&buf[..n]);
    }
    out
}

/// Whole TFRecord frames (u64 length, u32 CRC, data, u32 CRC) at the start of `b`.
fn whole_frames(b: &[u8]) -> usize {
    let (mut at, mut n) = (0usize, 0);
    while at + 12 <= b.len() {
        let len = u64::from_le_bytes(b[at..at + 8].try_into().unwrap()) as usize;
        if at + 16 + len > b.len() {
            break;
        }
        at += 16 + len;
        n += 1;
    }
    n
}
