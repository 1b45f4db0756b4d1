//! Feature-path benchmark section (DESIGN.md section 11): MTR features of the shared real scenario,
//! every tracks_to_predict agent as a center agent (3 here). The `bench` example merges the key/values
//! into its JSON. Goal: decode + features < 10 ms per scenario.

use std::time::Instant;

use ptr_models::features::mtr_sample::{build_mtr_sample, MtrFeatureConfig};
use ptr_models::features::sample::{build_sample, SampleConfig};
use ptr_models::scenario::fixtures::fixture;
use ptr_models::scenario::read_scenarios;
use rand::rngs::StdRng;
use rand::SeedableRng;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `mtr_features_ms_per_scenario`: median over 100 runs of the MTR sample of the decoded real scenario;
/// `ptr_features_ms_per_scenario`: the same plus commands and reachable lanes; `mtr_decode_plus_features_ms`:
/// median over 20 runs of reading the file (CRC, decode) and building the MTR sample.
/// Empty when the fixture is absent.
pub fn bench_mtr_features() -> Vec<(String, f64)> {
    let Some(path) = fixture("womd/motion_data_one_scenario.tfrecord") else {
        eprintln!(
            "bench_mtr_features: fixture womd/motion_data_one_scenario.tfrecord not found, skipped"
        );
        return Vec::new();
    };
    let scen = match read_scenarios(&path) {
        Ok(mut v) if !v.is_empty() => v.remove(0),
        Ok(_) => {
            eprintln!("bench_mtr_features: {}: no scenario", path.display());
            return Vec::new();
        }
        Err(e) => {
            eprintln!("bench_mtr_features: {e}");
            return Vec::new();
        }
    };
    let cfg = MtrFeatureConfig::default();
    let mut t_mtr = Vec::with_capacity(100);
    let mut centers = 0.0;
    for _ in 0..100 {
        let t = Instant::now();
        match build_mtr_sample(&scen, &cfg) {
            Ok(s) => {
                centers = s.num_center() as f64;
                std::hint::black_box(s);
            }
            Err(e) => {
                eprintln!("bench_mtr_features: {e}");
                return Vec::new();
            }
        }
        t_mtr.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let ptr_cfg = SampleConfig::ptr();
    let mut rng = StdRng::seed_from_u64(0);
    let mut t_ptr = Vec::with_capacity(30);
    for _ in 0..30 {
        let t = Instant::now();
        let s = build_sample(&scen, &ptr_cfg, &mut rng);
        t_ptr.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(s.ok());
    }
    let mut t_all = Vec::with_capacity(20);
    for _ in 0..20 {
        let t = Instant::now();
        let s = read_scenarios(&path)
            .ok()
            .and_then(|mut v| v.pop())
            .map(|s| build_mtr_sample(&s, &cfg));
        t_all.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(s.map(|r| r.ok()));
    }
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let (m_mtr, m_ptr, m_all) = (min(&t_mtr), min(&t_ptr), min(&t_all));
    vec![
        // minima too: on a shared, loaded machine they are closer to the unloaded cost than medians
        ("mtr_features_ms_per_scenario_min".to_string(), m_mtr),
        ("ptr_features_ms_per_scenario_min".to_string(), m_ptr),
        ("mtr_decode_plus_features_ms_min".to_string(), m_all),
        ("mtr_features_ms_per_scenario".to_string(), median(t_mtr)),
        ("ptr_features_ms_per_scenario".to_string(), median(t_ptr)),
        ("mtr_decode_plus_features_ms".to_string(), median(t_all)),
        ("mtr_features_center_agents".to_string(), centers),
    ]
}
