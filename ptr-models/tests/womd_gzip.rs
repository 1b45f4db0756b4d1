//! Gzip-compressed TFRecords: detected by magic bytes whatever the file name, and a truncated gzip
//! stream is an error naming the file and record, not a panic.

use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
use ptr_models::scenario::*;

#[test]
fn gzip_detected_by_magic_and_truncation_reported() {
    let scenarios = generate_dataset(&SynthConfig::default(), 3, 99);
    let dir = std::env::temp_dir().join(format!("ptr-womd-gz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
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
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = read_scenarios(&cut).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("c.tfrecord.gz") && err.loc().is_some(),
        "{msg}"
    );
    // skip_bad keeps the records before the cut.
    let mut r = ScenarioReader::open(&cut).unwrap().skip_bad(true);
    let good = r.by_ref().filter(|s| s.is_ok()).count();
    assert!(
        good < 3 && r.report().skipped == 1,
        "{good} {:?}",
        r.report()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
