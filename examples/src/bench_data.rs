//! Data-path benchmark section (DESIGN.md section 11): WOMD decode time on the shared real scenario.
//! The `bench` example calls these and merges the key/values into its JSON.

use std::time::Instant;

use ptr_models::scenario::fixtures::fixture;
use ptr_models::scenario::tfrecord::TfRecordReader;
use ptr_models::scenario::{decode_record, read_scenarios};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `womd_decode_ms_per_scenario`: median over 200 decodes (protobuf parse + conversion + validation)
/// of the real scenario's record, already in memory; `womd_read_file_ms`: median over 20 reads of the
/// whole file (open, CRC checks, decode). Empty when the fixture is absent.
pub fn bench_womd_decode() -> Vec<(String, f64)> {
    let Some(path) = fixture("womd/motion_data_one_scenario.tfrecord") else {
        eprintln!(
            "bench_womd_decode: fixture womd/motion_data_one_scenario.tfrecord not found, skipped"
        );
        return Vec::new();
    };
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("bench_womd_decode: {}: {e}", path.display());
            return Vec::new();
        }
    };
    let mut rec = Vec::new();
    let loc = match TfRecordReader::new(&bytes[..], &path).next_into(&mut rec) {
        Some(Ok(loc)) => loc,
        other => {
            eprintln!(
                "bench_womd_decode: cannot frame {}: {:?}",
                path.display(),
                other.map(|r| r.err())
            );
            return Vec::new();
        }
    };
    let mut times = Vec::with_capacity(200);
    for _ in 0..200 {
        let t = Instant::now();
        let s = decode_record(&rec, &loc);
        times.push(t.elapsed().as_secs_f64() * 1e3);
        if let Err(e) = s {
            eprintln!("bench_womd_decode: {e}");
            return Vec::new();
        }
    }
    let mut file_times = Vec::with_capacity(20);
    for _ in 0..20 {
        let t = Instant::now();
        let n = read_scenarios(&path).map(|v| v.len()).unwrap_or(0);
        file_times.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(n);
    }
    vec![
        ("womd_decode_ms_per_scenario".to_string(), median(times)),
        ("womd_read_file_ms".to_string(), median(file_times)),
        ("womd_record_bytes".to_string(), rec.len() as f64),
    ]
}

/// `synth_ms_per_scenario`: median over 5 runs of generating 16 default scenarios on the rayon pool,
/// divided by 16; `synth_encode_ms_per_scenario`: median protobuf+TFRecord encoding time.
pub fn bench_synth() -> Vec<(String, f64)> {
    use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
    let cfg = SynthConfig::default();
    let mut gen = Vec::new();
    let mut enc = Vec::new();
    for run in 0..5 {
        let t = Instant::now();
        let set = generate_dataset(&cfg, 16, run);
        gen.push(t.elapsed().as_secs_f64() * 1e3 / 16.0);
        for s in &set {
            let t = Instant::now();
            let mut w = ptr_models::scenario::tfrecord::TfRecordWriter::new(Vec::new());
            let r = w.write_record(&ptr_models::scenario::proto::encode_scenario(s));
            enc.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box((r.is_ok(), w.into_inner().len()));
        }
    }
    vec![
        ("synth_ms_per_scenario".to_string(), median(gen)),
        ("synth_encode_ms_per_scenario".to_string(), median(enc)),
    ]
}

#[cfg(test)]
mod tests {
    /// Prints the section (run with `--release --ignored --nocapture`); asserts only that keys exist.
    #[test]
    #[ignore]
    fn print_bench_data() {
        let mut all = super::bench_womd_decode();
        all.extend(super::bench_synth());
        for (k, v) in &all {
            println!("{k}: {v:.4}");
        }
        assert!(all.iter().any(|(k, _)| k == "synth_ms_per_scenario"));
    }
}
