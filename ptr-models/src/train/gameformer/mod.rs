//! GameFormer glue for the trainer (DESIGN.md sections 6 and 8; `reference/gameformer_dipp.md`
//! section 4): batches of open-loop planning samples (`features::planning_sample`, this crate's
//! own pipeline, not the official one with its quirks) at a random current step of each scene
//! ([`GameFormerSource`]), the training step (forward, the official `level_k_loss`, the planning
//! components' terms on the ego's plan), and the open-loop planning evaluation under the same
//! protocol and metrics as MTR / PTR (`train::planning_eval`), so all of them fill one table.
//!
//! Commands (teacher-student masking, paper "Learning Process"): the ego always sees its own
//! command (the planning task); each neighbour's own command (from its logged future, in its own
//! frame) is visible with the schedule's probability at the batch's progress. Evaluation shows
//! the ego's command and hides the neighbours' (the planning protocol).
//!
//! - `batch`: [`GameFormerBatch`], the commands and lanes of a batch; `source`:
//!   [`GameFormerSource`]; `eval`: [`evaluate_gameformer_planning`] and the level pictures; here:
//!   the training step and the output learning-rate groups.

pub mod batch;
pub mod eval;
pub mod source;

pub use batch::{collate_planning, sample_commands, EgoLanes, GameFormerBatch, LaneFeatures};
pub use eval::{draw_gameformer_levels, evaluate_gameformer_planning};
pub use source::{make_planning_batch, GameFormerBatchError, GameFormerSource};

use std::collections::BTreeMap;

use ptr_core::prelude::*;

use crate::models::gameformer::loss::level_k_loss;
use crate::models::gameformer::planning::{ego_loss_view, EgoTargets};
use crate::models::gameformer::{GameFormer, GameFormerOutput};
use crate::planning::PlanningComponent;
use crate::train::context::TrainContext;
use crate::train::device::module_device;
use crate::train::trainer::TrainModel;

/// The training loss of GameFormer (and PTR-GameFormer): `level_k_loss` plus the components'
/// terms on the ego's plan, each weighted by its schedule (a term scheduled off is left out).
pub fn gameformer_loss<B: Backend>(
    model: &GameFormer<B>,
    batch: &GameFormerBatch,
    ctx: &TrainContext,
) -> (Tensor<B, 1>, BTreeMap<String, f64>, GameFormerOutput<B>) {
    let device = module_device(model);
    let input = batch.input::<B>(&device);
    let agents = batch.agents();
    let out = model.forward_agents(&input, Some(&agents));
    let gt: Tensor<B, 4> = batch.gt.to_tensor(&device);
    let l = level_k_loss(&out.levels, &gt, None);
    let mut scalars = BTreeMap::new();
    for (k, lv) in l.levels.iter().enumerate() {
        scalars.insert(format!("level{k}/imitation"), lv.il.scalar_f64());
        if let Some(i) = &lv.inter {
            scalars.insert(format!("level{k}/interaction"), i.scalar_f64());
        }
    }
    scalars.insert("level_k_loss".into(), l.total.scalar_f64());
    let mut total = l.total;
    if !model.components.is_empty() {
        let valid: Tensor<B, 3> = batch.gt_valid.to_tensor(&device);
        let n = batch.gt.shape[1];
        let egos = batch.commands.iter().step_by(n).copied().collect();
        let targets = EgoTargets::new(&gt, &valid.greater_elem(0.5), egos);
        let view = ego_loss_view(&out, &targets);
        for term in model.components.losses(&view, ctx) {
            scalars.insert(term.name.clone(), term.value.scalar_f64());
            scalars.insert(format!("{}/weight", term.name), term.weight);
            if term.weight != 0.0 {
                total = total.add(&term.value.mul_scalar(term.weight));
            }
        }
    }
    scalars.insert("loss".into(), total.scalar_f64());
    (total, scalars, out)
}

impl<B: AutodiffBackend> TrainModel<B> for GameFormer<B> {
    type Batch = GameFormerBatch;

    fn train_loss(
        &self,
        batch: &GameFormerBatch,
        ctx: &TrainContext,
    ) -> (Tensor<B, 1>, BTreeMap<String, f64>) {
        let (total, scalars, _) = gameformer_loss(self, batch, ctx);
        (total, scalars)
    }

    fn reseed(&mut self, seed: u64) {
        GameFormer::reseed(self, seed);
    }

    fn num_scenes(batch: &GameFormerBatch) -> usize {
        batch.len()
    }

    fn describe(batch: &GameFormerBatch) -> String {
        format!("{} samples: {}", batch.len(), batch.ids.join(", "))
    }

    fn config_json(&self) -> String {
        serde_json::to_string_pretty(&self.config).unwrap_or_default()
    }
}

/// Learning-rate groups that train the rows of every level's GMM head output layer
/// (`gaussian.3`) that emit metres, `mu_x` and `mu_y` of each step (and the dynamics component's
/// speed channel), at `factor` times the learning rate: the same short-run measure, for the same
/// reason, as `train::mtr::mtr_output_lr_groups` (the means are tens of metres from unit-scale
/// features, and under Adam a weight moves about `lr` per step). The period of the rows is
/// `4 + e` with the components' `e` extra channels.
pub fn gameformer_output_lr_groups(
    cfg: &crate::models::gameformer::GameFormerConfig,
    factor: f64,
) -> Vec<crate::train::trainer::LrGroup> {
    use crate::planning::{dynamics, ComponentConfig};
    let (mut period, mut rows) = (4, vec![0, 1]);
    for c in &cfg.components.0 {
        if let ComponentConfig::Dynamics(_) = c {
            rows.push(period + dynamics::SPEED_CHANNEL);
        }
        period += c.head_channels();
    }
    let group = |prefix: String| crate::train::trainer::LrGroup {
        prefix,
        factor,
        row_period: period,
        rows: rows.clone(),
    };
    std::iter::once("decoder.initial_stage.predictor.gaussian.3.".to_string())
        .chain(
            (0..cfg.levels).map(|k| format!("decoder.interaction_stage.{k}.decoder.gaussian.3.")),
        )
        .map(group)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::gameformer::planning::ptr_gameformer;
    use crate::models::gameformer::GameFormerConfig;
    use crate::train::trainer::LrGroups;
    use ptr_backend_cpu::CpuAutodiff;
    use ptr_core::nn::Module;

    /// The groups name every level's GMM output layer of the built model (weight and bias), and
    /// their row period divides its rows: `4` per step without components, `4 + 2` with the
    /// dynamics channels, whose speed row (5) takes the factor beside `mu_x`, `mu_y`.
    #[test]
    fn output_lr_groups_match_every_level_head() {
        for cfg in [
            GameFormerConfig::lite(),
            ptr_gameformer(GameFormerConfig::lite()),
        ] {
            let groups = gameformer_output_lr_groups(&cfg, 20.0);
            let m: GameFormer<CpuAutodiff<f32>> = cfg.init(&Default::default(), 0).unwrap();
            let snap = LrGroups::snapshot(&groups, &m);
            assert_eq!(
                snap.paths().len(),
                2 * (cfg.levels + 1),
                "{:?}",
                snap.paths()
            );
            let dyn_on = !cfg.components.is_empty();
            let (period, rows) = if dyn_on {
                (6, vec![0, 1, 5])
            } else {
                (4, vec![0, 1])
            };
            for g in &groups {
                assert_eq!((g.row_period, &g.rows), (period, &rows));
            }
            for (p, dims) in m.param_shapes() {
                if p.contains("gaussian.3.") {
                    assert_eq!(dims[0], cfg.future_len * period, "{p}");
                }
            }
        }
    }
}
