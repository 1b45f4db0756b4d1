//! Planning-component benchmark section (DESIGN.md section 11): training throughput of the tiny
//! MTR (train_mtr's quick setting: 48 map polylines, batch 4) without components and with the
//! reachable-lanes component (N_l = 192, the paper's), on the same synthetic scenes, plus the
//! featurisation time per scene each needs (the loader's, off the training thread). The `bench`
//! example calls this and merges the key/values into its JSON.

use std::time::Instant;

use ptr_core::prelude::*;
use ptr_models::features::batch::{collate, MtrBatch};
use ptr_models::features::sample::{build_sample, SampleConfig};
use ptr_models::features::{CommandConfig, MtrFeatureConfig};
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig};
use ptr_models::planning::{ComponentConfig, ComponentsConfig, ReachableLanesConfig};
use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
use ptr_models::scenario::Scenario;
use ptr_models::train::{TrainContext, TrainModel};
use rand::rngs::StdRng;
use rand::SeedableRng;

const BATCH: usize = 4;
const STEPS: usize = 6;

/// The batches of `scenes` and the featurisation milliseconds per scene (the fastest of 3
/// passes: the first pays for cold caches).
fn batches(scenes: &[Scenario], cfg: &SampleConfig) -> (Vec<MtrBatch>, f64) {
    let mut best = f64::INFINITY;
    let mut samples = Vec::new();
    for _ in 0..3 {
        let mut rng = StdRng::seed_from_u64(0);
        let t = Instant::now();
        samples = scenes
            .iter()
            .filter_map(|s| build_sample(s, cfg, &mut rng).ok())
            .collect();
        best = best.min(t.elapsed().as_secs_f64() * 1e3 / scenes.len() as f64);
    }
    (samples.chunks(BATCH).map(collate).collect(), best)
}

/// Scenes per second of `STEPS` AdamW steps (forward, every loss, backward, update) after one
/// warm-up step.
fn train_rate<B: AutodiffBackend>(cfg: &MtrConfig, batches: &[MtrBatch]) -> f64 {
    let k = cfg.decoder.num_intention_points;
    let mut m: Mtr<B> = cfg.init(IntentionTable::fan(k), &Default::default(), 0);
    m = m.require_grad();
    let mut opt = AdamW::new(AdamWConfig::default());
    let mut step = |m: &mut Mtr<B>, i: usize| {
        let b = &batches[i % batches.len()];
        let (loss, _) = m.train_loss(b, &TrainContext::new(0, 0, i as u64, Some(100)));
        let g = loss.backward();
        opt.step(1e-3, m, &g);
        b.scenario_ids.len()
    };
    step(&mut m, 0);
    let t = Instant::now();
    let scenes: usize = (1..=STEPS).map(|i| step(&mut m, i)).sum();
    scenes as f64 / t.elapsed().as_secs_f64()
}

/// `train_tiny_mtr_scenes_per_s`, `train_tiny_mtr_lanes_scenes_per_s` and the featurisation
/// `features_ms_per_scene_mtr` / `features_ms_per_scene_lanes` (commands on, 90 % visible, so
/// the lanes of most vehicles are filtered by their command, as in training), and the mean
/// valid lanes per center agent `lanes_per_center_agent`.
pub fn bench_planning_train<B: AutodiffBackend>() -> Vec<(String, f64)> {
    let scenes = generate_dataset(&SynthConfig::default(), 2 * BATCH, 7);
    let base = SampleConfig {
        mtr: MtrFeatureConfig {
            num_of_src_polylines: 48,
            ..MtrFeatureConfig::default()
        },
        commands: Some(CommandConfig::default()),
        ..SampleConfig::default()
    }
    .with_command_visibility(0.9, true);
    let mtr = MtrConfig::tiny();
    let mut lanes = mtr.clone();
    lanes.components = ComponentsConfig(vec![ComponentConfig::ReachableLanes(
        ReachableLanesConfig::default(),
    )]);
    let (plain_batches, plain_ms) = batches(&scenes, &base);
    let (lane_batches, lane_ms) = batches(&scenes, &base.for_components(&lanes.components));
    let (mut valid, mut agents) = (0usize, 0usize);
    for m in lane_batches
        .iter()
        .filter_map(|b| b.reachable_lanes_mask.as_ref())
    {
        let p = m.shape[2];
        agents += m.shape[0];
        valid += m
            .data
            .chunks(p)
            .filter(|c| c.iter().any(|&v| v > 0.0))
            .count();
    }
    vec![
        (
            "train_tiny_mtr_scenes_per_s".into(),
            train_rate::<B>(&mtr, &plain_batches),
        ),
        (
            "train_tiny_mtr_lanes_scenes_per_s".into(),
            train_rate::<B>(&lanes, &lane_batches),
        ),
        ("features_ms_per_scene_mtr".into(), plain_ms),
        ("features_ms_per_scene_lanes".into(), lane_ms),
        (
            "lanes_per_center_agent".into(),
            valid as f64 / agents.max(1) as f64,
        ),
    ]
}
