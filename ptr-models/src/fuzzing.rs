//! What must hold when a reader is given arbitrary bytes (issue 20, DESIGN.md section 9): the
//! checks that the `fuzz/` targets run on every input libFuzzer makes, and that the regression
//! suite replays on every input that once broke one (`tests/data/fuzz_regressions/<target>/`).
//!
//! Each check hands the bytes to one reader the way a run would (a TFRecord shard, a serialized
//! Scenario, a submission, a safetensors weights / optimiser file, a JSON config or intention-point
//! file) and then uses what it returned the way a run would (featurise the scenario, score the
//! submission, load the weights into a module). It panics only when a property fails: the reader
//! or a later stage panicked, an error does not name the source it came from, a reader yields more
//! items than its bytes can hold (a loop), a value a reader accepted is unusable (a non-finite
//! intention point, a config that cannot be built), or decode -> encode -> decode changes a
//! Scenario. Bounded allocation is the harness's part: libFuzzer's `-malloc_limit_mb` and
//! `-rss_limit_mb` (`fuzz/run.sh`) turn any allocation a corrupt length asks for into a crash.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use ptr_core::autodiff::AutodiffBackend;
use ptr_core::backend::Backend;
use ptr_core::nn::polyline::{PolylineEncoder, PolylineEncoderConfig};
use ptr_core::nn::Module;
use ptr_core::optim::AdamW;
use ptr_core::record::host::parse_safetensors;
use ptr_core::record::{load_tensors, parse_config, LoadOptions};

use crate::features::intention_points::IntentionPoints;
use crate::features::sample::{build_sample, SampleConfig};
use crate::metrics::config::MotionMetricsConfig;
use crate::metrics::evaluate::SubmissionEvaluator;
use crate::metrics::submission::decode_submission;
use crate::models::gameformer::config::GameFormerConfig;
use crate::models::mtr::MtrConfig;
use crate::scenario::proto::encode_scenario;
use crate::scenario::reader::{decode, ScenarioReader};
use crate::scenario::summary::summarize;
use crate::scenario::{CrcPart, Scenario, ScenarioError};
use crate::train::stream::count_records;
use crate::train::{Recipe, TrainerState};

/// The name every check gives its source, which errors must repeat.
pub const SOURCE: &str = "fuzz-input";

/// The targets, by the name of their `fuzz/fuzz_targets/<name>.rs` and regression directory,
/// with the checks that need no state of their own (`record` and `submission` take a module and
/// scenarios; see [`record`], [`submission`]).
pub const STATELESS: &[(&str, fn(&[u8]))] = &[
    ("tfrecord", tfrecord),
    ("scenario", scenario),
    ("roundtrip", roundtrip),
    ("intention_points", intention_points),
    ("config_json", config_json),
];

#[track_caller]
fn assert_named(msg: &str, name: &str) {
    assert!(
        msg.contains(name),
        "error does not name its source `{name}`: {msg}"
    );
}

/// A TFRecord shard: framed through the streaming reader (stopping at the first bad record, and
/// in `skip_bad` mode skipping and counting), and its records counted by the shard index that
/// `--stream` training uses (`count_records`), which must agree with the reader on how many
/// records are framed. Gzip input (magic `1f 8b`) goes through the decompressing path.
pub fn tfrecord(data: &[u8]) {
    // Every record, good or bad, consumes at least one byte (a resync scan moves on by one).
    let bound = data.len() + 2;
    let mut framed = 0u64;
    for item in ScenarioReader::from_bufread(Cursor::new(data.to_vec()), SOURCE) {
        framed += 1;
        assert!(
            framed as usize <= bound,
            "reader yields more records than bytes"
        );
        if let Err(e) = &item {
            assert_named(&e.to_string(), SOURCE);
            if !is_record_level(e) {
                framed -= 1; // the error that ended the stream frames no record
            }
        }
    }
    let mut skipping =
        ScenarioReader::from_bufread(Cursor::new(data.to_vec()), SOURCE).skip_bad(true);
    let mut n = 0usize;
    for item in skipping.by_ref() {
        n += 1;
        assert!(n <= bound, "skip_bad reader yields more records than bytes");
        if let Err(e) = item {
            // Only the I/O-level errors a skipping reader cannot step over come through.
            assert_named(&e.to_string(), SOURCE);
        }
    }
    let report = skipping.report();
    assert!(
        report.errors.iter().all(|m| m.contains(SOURCE)),
        "{report:?}"
    );

    let gz = data.starts_with(&[0x1f, 0x8b]);
    let file = scratch_file("tfrecord");
    std::fs::write(&file, data).expect("scratch file");
    let counted = count_records(&file);
    let read: Result<Vec<_>, _> = match ScenarioReader::open(&file) {
        Ok(r) => r.skip_bad(true).map(|i| i.map(|_| ())).collect(),
        Err(e) => Err(e),
    };
    let _ = std::fs::remove_file(&file);
    if let Err(e) = &read {
        assert_named(&e.to_string(), &file.display().to_string());
    }
    match counted {
        Ok(c) if !gz => {
            assert_eq!(
                c, framed,
                "count_records and the reader disagree on the framed records"
            );
        }
        Ok(_) => {}
        Err(e) => assert_named(&e.to_string(), &file.display().to_string()),
    }
}

/// An error about one framed record (its data checksum or its payload), after which the
/// reader goes on; any other error ends the stream.
fn is_record_level(e: &ScenarioError) -> bool {
    matches!(
        e,
        ScenarioError::Crc {
            part: CrcPart::Data,
            ..
        } | ScenarioError::Decode { .. }
            | ScenarioError::Invalid { .. }
    )
}

/// A per-process scratch path in the temporary directory (fuzzers run one input at a time).
fn scratch_file(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("ptr-fuzz-{tag}-{}.bin", std::process::id()))
}

/// One serialized Scenario: decoded and validated, and if accepted, summarised and featurised
/// as training featurises it (MTR's sample with commands and reachable lanes, PTR's features),
/// where a failure must be an error naming the scenario.
pub fn scenario(data: &[u8]) {
    let s = match decode(data) {
        Ok(s) => s,
        Err(e) => return assert_named(&e.to_string(), "<memory>"),
    };
    use_scenario(&s);
}

fn use_scenario(s: &Scenario) {
    let _ = summarize(s);
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0);
    for cfg in [SampleConfig::default(), SampleConfig::ptr()] {
        if let Err(e) = build_sample(s, &cfg, &mut rng) {
            assert_named(&e.to_string(), &s.scenario_id);
        }
    }
}

/// decode -> encode -> decode gives the same Scenario, and encoding is then a fixed point.
pub fn roundtrip(data: &[u8]) {
    let Ok(s) = decode(data) else { return };
    let bytes = encode_scenario(&s);
    let again =
        decode(&bytes).unwrap_or_else(|e| panic!("re-encoded scenario does not decode: {e}"));
    // Debug text compares NaN fields (allowed where WOMD marks a state invalid) as equal.
    if s != again {
        // Compared as text: NaN (allowed where WOMD marks a state invalid) then equals NaN, and
        // the sign of a zero is dropped, since the encoder, like prost and proto3, leaves out a
        // scalar equal to its default and -0.0 == 0.0 (a fuzz find: a -0.0 coordinate reads back
        // as +0.0, the same number).
        let (a, b) = (
            unsigned_zeros(&format!("{s:?}")),
            unsigned_zeros(&format!("{again:?}")),
        );
        if let Some(at) = a.bytes().zip(b.bytes()).position(|(x, y)| x != y) {
            let from = a[..at].char_indices().rev().nth(300).map_or(0, |(i, _)| i);
            panic!(
                "round trip changed the scenario at ...{}: {:?} became {:?}",
                &a[from..at],
                &a[at..(at + 60).min(a.len())],
                &b[at..(at + 60).min(b.len())]
            );
        }
        assert_eq!(a.len(), b.len(), "round trip changed the scenario");
    }
    assert_eq!(
        encode_scenario(&again),
        bytes,
        "encoding is not a fixed point"
    );
}

/// Debug text with every `-0.0` written `0.0` (a number that is exactly minus zero: not `-0.05`).
fn unsigned_zeros(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find("-0.0") {
        let after = rest[i + 4..].chars().next();
        let exact = !after.is_some_and(|c| c.is_ascii_digit() || c == 'e');
        out.push_str(&rest[..i]);
        out.push_str(if exact { "0.0" } else { "-0.0" });
        rest = &rest[i + 4..];
    }
    out.push_str(rest);
    out
}

/// A submission: decoded, converted, and scored against `scenarios` (the shared real scenario in
/// the fuzz target, for which the seed submission was made) with the challenge's metrics config.
pub fn submission(data: &[u8], scenarios: &[Scenario]) {
    let sub = match decode_submission(data, Path::new(SOURCE)) {
        Ok(s) => s,
        Err(e) => return assert_named(&e.to_string(), SOURCE),
    };
    let mut eval = match SubmissionEvaluator::new(MotionMetricsConfig::challenge(), &sub) {
        Ok(e) => e,
        Err(e) => return assert!(!e.to_string().is_empty()),
    };
    for s in scenarios {
        if let Err(e) = eval.add_scenario(s) {
            assert!(!e.to_string().is_empty());
            return;
        }
    }
    if let Ok(report) = eval.finish(true) {
        let _ = serde_json::to_string(&report);
    }
}

/// A safetensors file: parsed, loaded into `module` strictly and leniently (keys, shapes, dtypes,
/// finite values), and read as an AdamW state file.
pub fn record<B: AutodiffBackend, M: Module<B>>(data: &[u8], module: &mut M, device: &B::Device) {
    let path = Path::new(SOURCE);
    let file = match parse_safetensors(data, path) {
        Ok(f) => f,
        Err(e) => return assert_named(&e.to_string(), SOURCE),
    };
    for options in [LoadOptions::strict(), LoadOptions::lenient()] {
        if let Err(e) = load_tensors(module, &file.tensors, options, path) {
            assert_named(&e.to_string(), SOURCE);
        }
    }
    if let Err(e) = AdamW::<B>::from_file(&file, path, device) {
        assert_named(&e.to_string(), SOURCE);
    }
}

/// The module the `record` target loads into: a PointNet polyline encoder (linear layers,
/// batch norms with their running buffers), the building block of every model here.
pub fn record_module<B: Backend>(device: &B::Device) -> PolylineEncoder<B> {
    use rand::SeedableRng;
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    PolylineEncoderConfig::new(4, 8, 3, 1).init(device, &mut rng)
}

/// An intention-point JSON file: parsed and checked; every point it accepts is finite.
pub fn intention_points(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match IntentionPoints::from_json(text, SOURCE) {
        Ok(ip) => {
            let all = ip.per_type.values().chain(ip.per_vehicle_command.values());
            for p in all.flatten() {
                assert!(
                    p[0].is_finite() && p[1].is_finite(),
                    "accepted a non-finite point {p:?}"
                );
            }
        }
        Err(e) => assert_named(&e.to_string(), SOURCE),
    }
}

/// A JSON config as each reader of one takes it: the MTR (and PTR) model config, the GameFormer
/// config, a training recipe and a checkpoint's trainer state. An accepted MTR config must pass
/// its own check (so `try_init` cannot panic on it) and survive a save / load cycle.
pub fn config_json(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new(SOURCE);
    match MtrConfig::parse(text, path) {
        Ok(c) => {
            c.check()
                .expect("parse returned a config that fails its check");
            let back = serde_json::to_string(&c).expect("a config serialises");
            let again = MtrConfig::parse(&back, path).expect("a saved config loads back");
            assert_eq!(again, c);
        }
        Err(e) => assert_named(&e.to_string(), SOURCE),
    }
    match parse_config::<GameFormerConfig>(text, path) {
        Ok(c) => {
            let _ = c.validate();
        }
        Err(e) => assert_named(&e.to_string(), SOURCE),
    }
    match parse_config::<Recipe>(text, path) {
        Ok(r) => {
            let _ = r.check();
        }
        Err(e) => assert_named(&e.to_string(), SOURCE),
    }
    if let Err(e) = parse_config::<TrainerState>(text, path) {
        assert_named(&e.to_string(), SOURCE);
    }
}

#[cfg(test)]
mod tests {
    //! Replays every regression input of every target (CI runs these; it does not run the
    //! fuzzer), and pins the properties on hand-made inputs.

    use super::*;
    use crate::scenario::tfrecord::TfRecordWriter;
    use ptr_backend_cpu::CpuAutodiff;

    type B = CpuAutodiff<f32>;

    /// The files of `tests/data/fuzz_regressions/<target>/` (none yet is fine).
    fn regressions(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/data/fuzz_regressions")
            .join(target);
        let Ok(rd) = std::fs::read_dir(&dir) else {
            return Vec::new();
        };
        let mut files: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
        files.sort();
        files
            .into_iter()
            .map(|p| {
                let b = std::fs::read(&p).unwrap();
                (p, b)
            })
            .collect()
    }

    #[test]
    fn regression_inputs_replay() {
        let mut replayed = 0;
        for (name, check) in STATELESS {
            for (p, bytes) in regressions(name) {
                eprintln!("{name}: {}", p.display());
                check(&bytes);
                replayed += 1;
            }
        }
        let mut m = record_module::<B>(&Default::default());
        for (p, bytes) in regressions("record") {
            eprintln!("record: {}", p.display());
            record::<B, _>(&bytes, &mut m, &Default::default());
            replayed += 1;
        }
        let scenes: Vec<Scenario> =
            crate::scenario::fixtures::require_fixture("womd/motion_data_one_scenario.tfrecord")
                .map(|p| crate::scenario::read_scenarios(p).unwrap())
                .unwrap_or_default();
        for (p, bytes) in regressions("submission") {
            eprintln!("submission: {}", p.display());
            submission(&bytes, &scenes);
            replayed += 1;
        }
        eprintln!("{replayed} regression inputs replayed");
    }

    #[test]
    fn signed_zeros_are_dropped_from_the_compared_text() {
        assert_eq!(
            unsigned_zeros("x: -0.0, y: -0.05, z: -0.0 }, w: [-0.0], v: -0.0e-5"),
            "x: 0.0, y: -0.05, z: 0.0 }, w: [0.0], v: -0.0e-5"
        );
    }

    #[test]
    fn hand_made_inputs_hold_the_properties() {
        for (_, check) in STATELESS {
            check(&[]);
            check(&[0x1f, 0x8b]);
            check(b"{}");
            check(&[0xff; 64]);
        }
        // A header that checksums correctly and claims a 4 GiB record: an error, no allocation.
        let mut header = (4u64 << 30).to_le_bytes().to_vec();
        let crc = crate::scenario::tfrecord::masked_crc32c(&header);
        header.extend_from_slice(&crc.to_le_bytes());
        header.extend_from_slice(&[0; 20]);
        tfrecord(&header);
        // Two good framings of garbage payloads, then a truncated one.
        let mut w = TfRecordWriter::new(Vec::new());
        w.write_record(b"not a scenario").unwrap();
        w.write_record(&[8, 1]).unwrap();
        let mut bytes = w.into_inner();
        bytes.extend_from_slice(&[3, 0, 0]);
        tfrecord(&bytes);
        // Intention points past f32's range parse to infinity and must be refused.
        let ip = br#"{"k":1,"per_type":{"TYPE_VEHICLE":[[1e39,0]]},"per_vehicle_command":{}}"#;
        intention_points(ip);
        let mut m = record_module::<B>(&Default::default());
        record::<B, _>(
            b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ",
            &mut m,
            &Default::default(),
        );
    }

    /// A small copy of `s`: its SDC and predicted tracks (re-indexed) and its first `features`
    /// map features with at most `points` points each (the fuzzer mutates KBs, not MBs).
    fn trimmed(s: &Scenario, features: usize, points: usize) -> Scenario {
        use crate::scenario::{MapFeatureKind, RequiredPrediction};
        let mut keep: Vec<usize> = vec![s.sdc_track_index as usize];
        for rp in &s.tracks_to_predict {
            if !keep.contains(&(rp.track_index as usize)) {
                keep.push(rp.track_index as usize);
            }
        }
        let mut t = s.clone();
        t.scenario_id = format!("{}-trimmed", s.scenario_id);
        t.tracks = keep.iter().map(|&i| s.tracks[i].clone()).collect();
        t.sdc_track_index = 0;
        t.objects_of_interest.clear();
        t.tracks_to_predict = s
            .tracks_to_predict
            .iter()
            .map(|rp| RequiredPrediction {
                track_index: keep
                    .iter()
                    .position(|&k| k == rp.track_index as usize)
                    .unwrap() as i32,
                ..*rp
            })
            .collect();
        t.map_features.truncate(features);
        let ids: Vec<i64> = t.map_features.iter().map(|f| f.id).collect();
        for f in &mut t.map_features {
            match &mut f.kind {
                Some(MapFeatureKind::Lane(l)) => {
                    l.polyline.truncate(points);
                    for v in [&mut l.entry_lanes, &mut l.exit_lanes] {
                        v.retain(|id| ids.contains(id));
                    }
                    l.left_boundaries.clear();
                    l.right_boundaries.clear();
                    l.left_neighbors.clear();
                    l.right_neighbors.clear();
                }
                Some(MapFeatureKind::RoadLine { polyline, .. })
                | Some(MapFeatureKind::RoadEdge { polyline, .. })
                | Some(MapFeatureKind::Crosswalk { polygon: polyline })
                | Some(MapFeatureKind::SpeedBump { polygon: polyline })
                | Some(MapFeatureKind::Driveway { polygon: polyline }) => polyline.truncate(points),
                Some(MapFeatureKind::StopSign { lanes, .. }) => lanes.retain(|id| ids.contains(id)),
                None => {}
            }
        }
        for d in &mut t.dynamic_map_states {
            d.lane_states.retain(|ls| ids.contains(&ls.lane));
        }
        t
    }

    /// Writes the seed corpora of every target to `$PTR_FUZZ_SEEDS` (default `fuzz/seeds`):
    /// `PTR_FUZZ_SEEDS=$PWD/fuzz/seeds cargo test -p ptr-models --lib write_fuzz_seeds -- --ignored`.
    /// Small files from the shared real scenario and submission, the synthetic world, a saved
    /// module and optimiser state, and the JSON files a run reads. Not a check: a generator.
    #[test]
    #[ignore = "writes the fuzz seed corpora; run by hand"]
    fn write_fuzz_seeds() {
        use crate::scenario::synth::{generate, SynthConfig};
        use ptr_core::nn::AutodiffModule;
        use ptr_core::record::host::{to_safetensors_bytes, TensorFile};
        use ptr_core::record::module_to_tensors;
        let root = std::env::var("PTR_FUZZ_SEEDS")
            .map(PathBuf::from)
            .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds"));
        let put = |target: &str, name: &str, bytes: &[u8]| {
            let d = root.join(target);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join(name), bytes).unwrap();
        };
        let real =
            crate::scenario::fixtures::require_fixture("womd/motion_data_one_scenario.tfrecord")
                .map(|p| crate::scenario::read_scenarios(p).unwrap())
                .unwrap_or_default();
        let mut scenes: Vec<(String, Scenario)> = Vec::new();
        for s in &real {
            scenes.push(("real_8x12".into(), trimmed(s, 8, 12)));
            scenes.push(("real_40x4".into(), trimmed(s, 40, 4)));
        }
        let mut light = SynthConfig::light();
        light.traffic.max_vehicles = 3;
        light.traffic.max_pedestrians = 1;
        light.traffic.max_parked = 0;
        light.max_tracks_to_predict = 2;
        for seed in 0..2 {
            scenes.push((
                format!("synth{seed}_10x10"),
                trimmed(&generate(&light, seed), 10, 10),
            ));
        }
        let mut all = TfRecordWriter::new(Vec::new());
        for (name, sc) in &scenes {
            let bytes = encode_scenario(sc);
            decode(&bytes).unwrap_or_else(|e| panic!("seed {name} does not decode: {e}"));
            put("scenario", name, &bytes);
            put("roundtrip", name, &bytes);
            let mut w = TfRecordWriter::new(Vec::new());
            w.write_record(&bytes).unwrap();
            put("tfrecord", &format!("{name}.tfrecord"), &w.into_inner());
            all.write_record(&bytes).unwrap();
        }
        // Small records for the framing: two short payloads, one with a broken data checksum,
        // one empty; plain and gzip.
        let mut small = TfRecordWriter::new(Vec::new());
        small.write_record(b"\x2a\x03abc").unwrap();
        small.write_record(&[]).unwrap();
        small.write_record(&[0x12, 0x02, 0x08, 0x01]).unwrap();
        let mut small = small.into_inner();
        let n = small.len();
        small[n - 1] ^= 0xff;
        put("tfrecord", "small_records.tfrecord", &small);
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut gz, &small).unwrap();
        put(
            "tfrecord",
            "small_records.tfrecord.gz",
            &gz.finish().unwrap(),
        );
        let all = all.into_inner();
        put("tfrecord", "all.tfrecord", &all);
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut gz, &all[..all.len().min(20_000)]).unwrap();
        put("tfrecord", "head.tfrecord.gz", &gz.finish().unwrap());
        if let Some(p) =
            crate::scenario::fixtures::require_fixture("womd/submission_seed7.binproto")
        {
            put(
                "submission",
                "submission_seed7.binproto",
                &std::fs::read(p).unwrap(),
            );
        }
        // The official MTR weights' header format, with only their smallest tensors.
        if let Some(p) =
            crate::scenario::fixtures::require_fixture("mtr/mtr_small_seed0.safetensors")
        {
            let mut f = ptr_core::record::read_safetensors(p).unwrap();
            let mut keys: Vec<(usize, String)> = f
                .tensors
                .iter()
                .map(|(k, t)| (t.numel(), k.clone()))
                .collect();
            keys.sort();
            let keep: Vec<String> = keys.into_iter().take(4).map(|(_, k)| k).collect();
            f.tensors.retain(|k, _| keep.contains(k));
            let bytes = to_safetensors_bytes(&f, Path::new("mtr_small_seed0")).unwrap();
            put("record", "mtr_small_seed0_4_smallest.safetensors", &bytes);
        }
        // The module's own weights, and an AdamW state after one step on it.
        let dev = Default::default();
        let m = record_module::<B>(&dev).require_grad();
        let weights = TensorFile {
            tensors: module_to_tensors(&m),
            ..TensorFile::default()
        };
        put(
            "record",
            "module.safetensors",
            &to_safetensors_bytes(&weights, Path::new("m")).unwrap(),
        );
        let x = ptr_core::tensor::Tensor::<B, 4>::ones([1, 1, 2, 4], &dev);
        let mask = ptr_core::tensor::Tensor::<B, 3>::ones([1, 1, 2], &dev).greater_elem(0.5);
        let grads = m.forward(&x, &mask).sum().backward();
        let mut optim = AdamW::<B>::new(Default::default());
        let mut m = m;
        optim.step(1e-3, &mut m, &grads);
        let tmp = tempfile::tempdir().unwrap();
        optim.save(tmp.path().join("optim.safetensors")).unwrap();
        put(
            "record",
            "optim.safetensors",
            &std::fs::read(tmp.path().join("optim.safetensors")).unwrap(),
        );
        let ip = IntentionPoints::synthetic_default();
        let small = IntentionPoints {
            k: 2,
            per_type: ip
                .per_type
                .iter()
                .map(|(k, v)| (k.clone(), v[..2].to_vec()))
                .collect(),
            per_vehicle_command: ip
                .per_vehicle_command
                .iter()
                .map(|(k, v)| (k.clone(), v[..2].to_vec()))
                .collect(),
        };
        put(
            "intention_points",
            "k2.json",
            serde_json::to_string(&small).unwrap().as_bytes(),
        );
        let json = |v: &dyn erased::Json| v.json();
        put(
            "config_json",
            "mtr_tiny.json",
            json(&MtrConfig::tiny()).as_bytes(),
        );
        put(
            "config_json",
            "ptr_tiny.json",
            json(&crate::models::ptr::named("tiny").unwrap()).as_bytes(),
        );
        put(
            "config_json",
            "gameformer_lite.json",
            json(&GameFormerConfig::lite()).as_bytes(),
        );
        put(
            "config_json",
            "recipe_cpu.json",
            json(&Recipe::named("cpu").unwrap()).as_bytes(),
        );
        put(
            "config_json",
            "trainer_state.json",
            json(&TrainerState::new(3)).as_bytes(),
        );
    }

    mod erased {
        pub trait Json {
            fn json(&self) -> String;
        }
        impl<T: serde::Serialize> Json for T {
            fn json(&self) -> String {
                serde_json::to_string_pretty(self).unwrap()
            }
        }
    }
}
