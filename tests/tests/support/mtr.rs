//! Helpers shared by the MTR integration tests: small synthetic datasets, featurisation with few
//! polylines, and intention points clustered from the data.

#![allow(dead_code)]

use std::collections::BTreeMap;

use ptr_core::prelude::*;
use ptr_models::features::batch::{collate, MtrBatch};
use ptr_models::features::intention_points::EndpointCollector;
use ptr_models::features::sample::{build_sample, SampleConfig};
use ptr_models::features::{CommandConfig, MtrFeatureConfig};
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrHooks, MtrInput};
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

/// Two models (any backends) predict the same on `batch` in eval mode, bit for bit (every
/// decoder layer's trajectories and scores).
pub fn assert_same_predictions<B1, H1, B2, H2>(a: &Mtr<B1, H1>, b: &Mtr<B2, H2>, batch: &MtrBatch)
where
    B1: Backend,
    B2: Backend,
    H1: MtrHooks<B1>,
    H2: MtrHooks<B2>,
{
    fn host<B: Backend, H: MtrHooks<B>>(m: &Mtr<B, H>, batch: &MtrBatch) -> Vec<[Vec<f32>; 2]> {
        no_grad(|| {
            let o = m
                .clone()
                .eval()
                .forward(&MtrInput::from_batch(batch, &Default::default()));
            o.layers
                .iter()
                .map(|l| [l.trajs.to_vec_f32(), l.scores.to_vec_f32()])
                .collect()
        })
    }
    let (pa, pb) = (host(a, batch), host(b, batch));
    assert_eq!(pa.len(), pb.len());
    for (i, (x, y)) in pa.iter().zip(&pb).enumerate() {
        assert_eq!(x[0], y[0], "layer {i}: trajectories differ");
        assert_eq!(x[1], y[1], "layer {i}: scores differ");
    }
}
