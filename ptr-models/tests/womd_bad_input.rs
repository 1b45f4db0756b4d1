//! Bad input never panics: truncated files, flipped bytes (CRC mismatch), a record that is not a
//! Scenario, an empty file and a state list of the wrong length each give an error naming the file and
//! the record's offset (and the field where there is one); a shard with one bad record among good ones
//! reads with the bad one skipped and counted.

use std::path::Path;

use ptr_models::scenario::tfrecord::TfRecordWriter;
use ptr_models::scenario::*;

/// A small valid scenario: 2 tracks x 91 states.
fn small(id: &str) -> Scenario {
    let n = NUM_STEPS;
    let track = |tid: i32| Track {
        id: tid,
        object_type: ObjectType::Vehicle,
        states: (0..n)
            .map(|i| ObjectState {
                center_x: i as f64 * 0.5 + tid as f64,
                center_y: 1.0,
                length: 4.5,
                width: 1.9,
                height: 1.5,
                velocity_x: 5.0,
                valid: true,
                ..Default::default()
            })
            .collect(),
    };
    Scenario {
        scenario_id: id.into(),
        timestamps_seconds: (0..n).map(|i| i as f64 * 0.1).collect(),
        current_time_index: CURRENT_TIME_INDEX as i32,
        tracks: vec![track(1), track(2)],
        sdc_track_index: 0,
        tracks_to_predict: vec![RequiredPrediction {
            track_index: 1,
            difficulty: Difficulty::Level1,
        }],
        ..Default::default()
    }
}

fn framed(records: &[Vec<u8>]) -> Vec<u8> {
    let mut w = TfRecordWriter::new(Vec::new());
    for r in records {
        w.write_record(r).unwrap();
    }
    w.into_inner()
}

fn read_err(path: &Path) -> ScenarioError {
    match read_scenarios(path) {
        Err(e) => e,
        Ok(v) => panic!(
            "expected an error for {}, got {} scenarios",
            path.display(),
            v.len()
        ),
    }
}

fn assert_names(e: &ScenarioError, path: &Path, record: u64, offset: u64) {
    let msg = e.to_string();
    assert!(
        msg.contains(&path.display().to_string()),
        "no file name in: {msg}"
    );
    let loc = e
        .loc()
        .unwrap_or_else(|| panic!("no record location in: {msg}"));
    assert_eq!((loc.record, loc.offset), (record, offset), "{msg}");
    assert!(
        msg.contains(&format!("record {record} at byte {offset}")),
        "{msg}"
    );
}

#[test]
fn truncated_file() {
    // This test's own directory (removed on drop).
    let dir = tempfile::tempdir().expect("temporary directory");
    let tmp = |name: &str| dir.path().join(name);
    let rec = proto::encode_scenario(&small("a"));
    let bytes = framed(&[rec.clone(), rec.clone()]);
    let first_len = 16 + rec.len() as u64;
    for cut in [
        bytes.len() - 1,
        bytes.len() - 4,
        first_len as usize + 5,
        first_len as usize + 20,
    ] {
        let p = tmp(&format!("trunc{cut}.tfrecord"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let e = read_err(&p);
        assert!(matches!(e, ScenarioError::Truncated { .. }), "{e}");
        assert_names(&e, &p, 1, first_len);
    }
    // Truncated inside the first record's header.
    let p = tmp("trunc_header.tfrecord");
    std::fs::write(&p, &bytes[..7]).unwrap();
    let e = read_err(&p);
    assert_names(&e, &p, 0, 0);
    assert!(e.to_string().contains("header has 7 of 12 bytes"), "{e}");
}

#[test]
fn flipped_bytes_give_crc_errors() {
    // This test's own directory (removed on drop).
    let dir = tempfile::tempdir().expect("temporary directory");
    let tmp = |name: &str| dir.path().join(name);
    let rec = proto::encode_scenario(&small("a"));
    let bytes = framed(&[rec.clone(), rec.clone()]);
    let second = 16 + rec.len();
    // A data byte of the second record.
    let mut b = bytes.clone();
    b[second + 12 + 30] ^= 0x10;
    let p = tmp("flip_data.tfrecord");
    std::fs::write(&p, &b).unwrap();
    let e = read_err(&p);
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
    assert_names(&e, &p, 1, second as u64);
    // A length byte of the first record.
    let mut b = bytes.clone();
    b[2] ^= 0x01;
    let p = tmp("flip_len.tfrecord");
    std::fs::write(&p, &b).unwrap();
    let e = read_err(&p);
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
    assert_names(&e, &p, 0, 0);
}

#[test]
fn record_that_is_not_a_scenario() {
    // This test's own directory (removed on drop).
    let dir = tempfile::tempdir().expect("temporary directory");
    let tmp = |name: &str| dir.path().join(name);
    // Field 2 (tracks) with wire type 2 and a length running past the end: malformed protobuf.
    let p = tmp("not_scenario.tfrecord");
    std::fs::write(&p, framed(&[vec![0x12, 0x7f, 0x01, 0x02]])).unwrap();
    let e = read_err(&p);
    assert!(matches!(e, ScenarioError::Decode { .. }), "{e}");
    assert_names(&e, &p, 0, 0);
    // Plain text is not a protobuf either (or decodes to garbage that fails validation).
    let p = tmp("text.tfrecord");
    std::fs::write(
        &p,
        framed(&[b"hello, this is not a protobuf message at all".to_vec()]),
    )
    .unwrap();
    let e = read_err(&p);
    assert!(
        matches!(
            e,
            ScenarioError::Decode { .. } | ScenarioError::Invalid { .. }
        ),
        "{e}"
    );
    assert_names(&e, &p, 0, 0);
    // Not a TFRecord at all.
    let p = tmp("garbage.tfrecord");
    std::fs::write(&p, b"this is not a tfrecord file, just some text").unwrap();
    let e = read_err(&p);
    assert_names(&e, &p, 0, 0);
}

#[test]
fn empty_file() {
    // This test's own directory (removed on drop).
    let dir = tempfile::tempdir().expect("temporary directory");
    let tmp = |name: &str| dir.path().join(name);
    let p = tmp("empty.tfrecord");
    std::fs::write(&p, b"").unwrap();
    let e = read_err(&p);
    assert!(matches!(e, ScenarioError::Empty { .. }), "{e}");
    assert!(
        e.to_string().contains(&p.display().to_string()) && e.to_string().contains("empty"),
        "{e}"
    );
    // A missing file names the file too.
    let e = read_err(&tmp("does_not_exist.tfrecord"));
    assert!(
        matches!(e, ScenarioError::Open { .. }) && e.to_string().contains("does_not_exist"),
        "{e}"
    );
}

#[test]
fn wrong_state_count_names_the_track() {
    // This test's own directory (removed on drop).
    let dir = tempfile::tempdir().expect("temporary directory");
    let tmp = |name: &str| dir.path().join(name);
    let mut s = small("a");
    s.tracks[1].states.pop();
    // The writer refuses it ...
    let e = write_scenarios(tmp("never.tfrecord"), std::slice::from_ref(&s)).unwrap_err();
    assert!(
        e.to_string()
            .contains("tracks[1] (id 2): 90 states, expected 91"),
        "{e}"
    );
    // ... and the reader reports it with the record location.
    let good = proto::encode_scenario(&small("g"));
    let p = tmp("short_track.tfrecord");
    std::fs::write(&p, framed(&[good.clone(), proto::encode_scenario(&s)])).unwrap();
    let e = read_err(&p);
    assert!(matches!(e, ScenarioError::Invalid { .. }), "{e}");
    assert_names(&e, &p, 1, 16 + good.len() as u64);
    assert!(
        e.to_string()
            .contains("tracks[1] (id 2): 90 states, expected 91"),
        "{e}"
    );
    // A NaN in a valid state names the track and state.
    let mut nan = small("n");
    nan.tracks[0].states[5].center_x = f64::NAN;
    let e = decode(&proto::encode_scenario(&nan)).unwrap_err();
    assert!(
        e.to_string()
            .contains("tracks[0] (id 1).states[5]: valid state with a non-finite value"),
        "{e}"
    );
    // An undefined enum value names its field.
    let mut p_msg = proto::to_proto(&small("b"));
    p_msg.tracks[0].object_type = 9;
    let e = decode(&prost::Message::encode_to_vec(&p_msg)).unwrap_err();
    assert!(
        e.to_string()
            .contains("tracks[0] (id 1).object_type: undefined enum value 9"),
        "{e}"
    );
}

#[test]
fn skip_bad_skips_and_counts() {
    // This test's own directory (removed on drop).
    let dir = tempfile::tempdir().expect("temporary directory");
    let tmp = |name: &str| dir.path().join(name);
    let recs: Vec<Vec<u8>> = (0..4)
        .map(|i| proto::encode_scenario(&small(&format!("s{i}"))))
        .collect();
    let junk = vec![0x12, 0x7f, 0x01];
    let bytes = framed(&[
        recs[0].clone(),
        junk,
        recs[1].clone(),
        recs[2].clone(),
        recs[3].clone(),
    ]);
    let p = tmp("one_bad.tfrecord");
    std::fs::write(&p, &bytes).unwrap();
    // Without skip_bad: the bad record is an error, and reading goes on after it.
    let all: Vec<_> = ScenarioReader::open(&p).unwrap().collect();
    assert_eq!(all.len(), 5);
    assert!(all[1].is_err() && all.iter().filter(|r| r.is_ok()).count() == 4);
    // With skip_bad: 4 scenarios, 1 skipped.
    let mut r = ScenarioReader::open(&p).unwrap().skip_bad(true);
    let ids: Vec<String> = r.by_ref().map(|s| s.unwrap().scenario_id).collect();
    assert_eq!(ids, ["s0", "s1", "s2", "s3"]);
    assert_eq!((r.report().scenarios, r.report().skipped), (4, 1));
    assert!(
        r.report().errors[0].contains("record 1 at byte"),
        "{:?}",
        r.report().errors
    );

    // A corrupted length field in the middle: skip_bad resyncs to the next record.
    let mut b = bytes.clone();
    let third = 2 * 16 + recs[0].len() + 3;
    b[third + 1] ^= 0xff;
    let p2 = tmp("bad_len.tfrecord");
    std::fs::write(&p2, &b).unwrap();
    let mut r = ScenarioReader::open(&p2).unwrap().skip_bad(true);
    let ids: Vec<String> = r.by_ref().map(|s| s.unwrap().scenario_id).collect();
    assert_eq!(ids, ["s0", "s2", "s3"]);
    assert_eq!(r.report().skipped, 2);

    // A truncated tail after good records: the good ones are kept, the tail counted.
    let p3 = tmp("trunc_tail.tfrecord");
    std::fs::write(&p3, &bytes[..bytes.len() - 10]).unwrap();
    let mut r = ScenarioReader::open(&p3).unwrap().skip_bad(true);
    assert_eq!(r.by_ref().filter(|s| s.is_ok()).count(), 3);
    assert_eq!(r.report().skipped, 2);

    // Over a glob with an empty shard among them.
    std::fs::write(tmp("glob-empty.tfrecord"), b"").unwrap();
    std::fs::copy(&p, tmp("glob-one_bad.tfrecord")).unwrap();
    let pattern = tmp("glob-*.tfrecord").display().to_string();
    let mut d = DatasetReader::open(&pattern).unwrap().skip_bad(true);
    assert_eq!(d.by_ref().count(), 4);
    let rep = d.report();
    assert_eq!((rep.scenarios, rep.skipped), (4, 2));
    let e = DatasetReader::open(&pattern)
        .unwrap()
        .find_map(|r| r.err())
        .unwrap();
    assert!(matches!(e, ScenarioError::Empty { .. }), "{e}");
}
