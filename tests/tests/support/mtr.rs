//! Helpers shared by the MTR integration tests: small synthetic datasets, featurisation with few
//! polylines, and intention points clustered from the data.

#![allow(dead_code)]

use std::collections::BTreeMap;

use ptr_models::features::batch::{collate, MtrBatch};
use ptr_models::features::intention_points::EndpointCollector;
use ptr_models::features::sample::{build_sample, SampleConfig};
use ptr_models::features::{CommandConfig, MtrFeatureConfig};
use ptr_models::models::mtr::IntentionTable;
use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
use ptr_models::scenario::Scenario;
use rand::rngs::StdRng;
use rand::SeedableRng;

pub fn scenes(n: usize, seed: u64) -> Vec<Scenario> {
    generate_dataset(&SynthConfig::default(), n, seed)
}

/// MTR features with `polylines` map polylines per center agent.
pub fn sample_config(polylines: usize) -> SampleConfig {
    SampleConfig {
        mtr: MtrFeatureConfig {
            num_of_src_polylines: polylines,
            ..MtrFeatureConfig::default()
        },
        ..SampleConfig::default()
    }
}

pub fn batch(scenes: &[Scenario], cfg: &SampleConfig) -> MtrBatch {
    let mut rng = StdRng::seed_from_u64(0);
    let samples: Vec<_> = scenes
        .iter()
        .filter_map(|s| build_sample(s, cfg, &mut rng).ok())
        .collect();
    collate(&samples)
}

/// k-means intention points of the scenes' GT endpoints (types without endpoints get the fan).
pub fn intention(scenes: &[Scenario], cfg: &SampleConfig, k: usize) -> IntentionTable {
    let mut col = EndpointCollector::default();
    let mut rng = StdRng::seed_from_u64(0);
    for s in scenes {
        if let Ok(x) = build_sample(s, cfg, &mut rng) {
            col.add_sample(s, &x, &CommandConfig::default());
        }
    }
    let mut ip = col.cluster(k, 0);
    let fan = IntentionTable::fan(k);
    let names = ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"];
    let mut per_type = BTreeMap::new();
    for (i, n) in names.iter().enumerate() {
        let v = ip
            .per_type
            .remove(*n)
            .filter(|v| v.len() == k)
            .unwrap_or_else(|| fan.sets[i].clone());
        per_type.insert(n.to_string(), v);
    }
    ip.per_type = per_type;
    IntentionTable::from_points(&ip, k).expect("k points per type")
}
