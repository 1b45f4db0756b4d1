//! GameFormer's batch source (`train::gameformer`): a seeded shuffle per epoch, one sample per
//! scene at a random current step, worker threads, scenes without a sample dropped and named.

use std::sync::Arc;

use rand::Rng;

use super::batch::{collate_planning, sample_commands, GameFormerBatch, LaneFeatures};
use crate::features::batch::{batch_rng, epoch_batches, LoaderConfig, PrefetchLoader};
use crate::features::planning_sample::{build_planning_sample, PlanningConfig};
use crate::planning::CommandVisibility;
use crate::scenario::Scenario;
use crate::train::context::TrainContext;
use crate::train::source::{BatchSource, Loaded, SkippedScene};

/// A batch none of whose scenes gave a planning sample.
pub type GameFormerBatchError = crate::train::source::EmptyBatchError;

/// Batches over in-memory scenarios: a seeded shuffle per epoch, one sample per scene at a
/// current step drawn from the scene's valid range (`history - 1 ..= len - 1 - future`), built on
/// worker threads; scenes without a sample are dropped from their batch and listed.
pub struct GameFormerSource {
    pub scenarios: Arc<Vec<Scenario>>,
    pub sample: Arc<PlanningConfig>,
    pub loader: LoaderConfig,
    /// The neighbours' command visibility over training (None: every command Unknown but the
    /// ego's).
    pub visibility: Option<CommandVisibility>,
    /// The egos' reachable lanes (the lane component's input).
    pub lanes: Option<LaneFeatures>,
}

/// The batch `b` of `epoch` (scenes `idx`) with neighbour commands visible with probability
/// `visible`.
pub fn make_planning_batch(
    scenarios: &[Scenario],
    (cfg, lane_cfg): (&PlanningConfig, Option<&LaneFeatures>),
    idx: &[usize],
    visible: f64,
    seed: u64,
    (epoch, b): (u64, usize),
) -> Result<Loaded<GameFormerBatch>, GameFormerBatchError> {
    let mut rng = batch_rng(seed, epoch, b);
    let (mut samples, mut commands, mut skipped) = (Vec::new(), Vec::new(), Vec::new());
    let mut lanes = Vec::new();
    for &i in idx {
        let s = &scenarios[i];
        let len = s.tracks.first().map_or(0, |t| t.states.len());
        let lo = cfg.history.saturating_sub(1);
        let built = if len < cfg.history + cfg.future {
            Err(format!(
                "{len} steps, a planning sample needs {} history and {} future steps",
                cfg.history, cfg.future
            ))
        } else {
            let t = rng.random_range(lo..len - cfg.future);
            build_planning_sample(s, t, cfg).map_err(|e| e.to_string())
        };
        match built {
            Ok(x) => {
                commands.extend(sample_commands(&x, cfg, visible, &mut rng));
                if let Some(l) = lane_cfg {
                    lanes.push(l.ego_lanes(s, &x, cfg));
                }
                samples.push(x);
            }
            Err(reason) => skipped.push(SkippedScene {
                scenario_id: s.scenario_id.clone(),
                reason,
            }),
        }
    }
    if samples.is_empty() {
        return Err(GameFormerBatchError {
            epoch,
            batch: b,
            failures: skipped,
        });
    }
    Ok(Loaded::new(
        collate_planning(&samples, commands, lane_cfg.map(|_| &lanes[..])),
        skipped,
    ))
}

impl BatchSource<GameFormerBatch> for GameFormerSource {
    type Error = GameFormerBatchError;

    fn num_batches(&self, epoch: u64) -> usize {
        epoch_batches(self.scenarios.len(), &self.loader, epoch).len()
    }

    fn batches(
        &self,
        ctx: &TrainContext,
        start: usize,
    ) -> Box<dyn Iterator<Item = Result<Loaded<GameFormerBatch>, GameFormerBatchError>> + '_> {
        let epoch = ctx.epoch;
        let all = epoch_batches(self.scenarios.len(), &self.loader, epoch);
        let rest: Arc<Vec<Vec<usize>>> = Arc::new(all.into_iter().skip(start).collect());
        let visible: Vec<f64> = (0..rest.len())
            .map(|i| {
                self.visibility
                    .as_ref()
                    .map_or(0.0, |v| v.visible.at(ctx.ahead(i as u64).progress))
            })
            .collect();
        let (sc, cfg, seed) = (
            self.scenarios.clone(),
            self.sample.clone(),
            self.loader.seed,
        );
        let lanes = self.lanes.clone();
        Box::new(PrefetchLoader::new(
            rest.len(),
            self.loader.workers,
            self.loader.prefetch,
            move |i| {
                let feats = (&*cfg, lanes.as_ref());
                make_planning_batch(&sc, feats, &rest[i], visible[i], seed, (epoch, start + i))
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::reachable_lanes::LANE_FEATURE_DIM;
    use crate::features::Command;
    use crate::models::gameformer::planning::ptr_gameformer;
    use crate::models::gameformer::GameFormerConfig;

    /// A scene too short for a planning sample is dropped from its batch and named; a batch of
    /// only such scenes is an error naming the batch and the scene. Batches are deterministic in
    /// (seed, epoch, batch), the ego's command is always visible, and the egos' lanes come with
    /// the samples when the model reads them.
    #[test]
    fn batches_drop_short_scenes_and_repeat_exactly() {
        use crate::scenario::synth::{generate_dataset, SynthConfig};
        let mut scenes = generate_dataset(&SynthConfig::default(), 2, 40);
        for t in &mut scenes[1].tracks {
            t.states.truncate(30);
        }
        let cfg = PlanningConfig::default();
        let lanes = LaneFeatures::for_model(&ptr_gameformer(GameFormerConfig::lite())).unwrap();
        let feats = (&cfg, Some(&lanes));
        let b = make_planning_batch(&scenes, feats, &[0, 1], 1.0, 0, (0, 0)).unwrap();
        assert_eq!(b.batch.len(), 1);
        let l = b.batch.lanes.as_ref().expect("the egos' lanes");
        assert_eq!(
            (l.polylines.shape[0], l.polylines.shape[3]),
            (1, LANE_FEATURE_DIM)
        );
        assert_eq!(b.skipped[0].scenario_id, scenes[1].scenario_id);
        let again = make_planning_batch(&scenes, feats, &[0, 1], 1.0, 0, (0, 0)).unwrap();
        assert_eq!(b.batch.ids, again.batch.ids);
        assert_eq!(b.batch.gt, again.batch.gt);
        assert_ne!(b.batch.commands[0], Command::Unknown);
        let e = make_planning_batch(&scenes, (&cfg, None), &[1], 1.0, 0, (3, 7)).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("batch 7") && msg.contains("epoch 3"), "{msg}");
        assert!(msg.contains(&scenes[1].scenario_id), "{msg}");
    }
}
