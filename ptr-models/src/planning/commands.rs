//! High-level commands as a planning component (paper, "High-Level Command Guidance and Query
//! Initialization", Table V; DESIGN.md section 6): a learned embedding `e_c` per command (the six
//! classes of `features::commands`), entering the model by one of three strategies, and
//! command-specific intention points.
//!
//! Where each strategy enters, and why:
//! - [`CommandStrategy::Preset`] (default, the paper's proposal): the decoder's initial query
//!   content `C^0` is `e_c` of the center agent's command, the same for its K queries (added to the
//!   base content, which is zero in MTR). The command conditions every decoder layer from the
//!   first self-attention on, without passing through the encoder.
//! - [`CommandStrategy::OneHot`]: the one-hot command (6 channels) is appended to the center
//!   agent's history features at every step before the agent encoder (zeros for the other agents),
//!   so the command is fused early, through the scene encoder's attention.
//! - [`CommandStrategy::Mlp`]: the center agent's encoded feature `[D]` and `e_c` are concatenated
//!   and fused by an MLP `2D -> D -> D` into the feature the decoder reads (the paper's "dimension
//!   bottleneck" variant).
//!
//! Command intention points: with `command_intention_points`, a vehicle whose visible command is
//! left / straight / right / stationary takes the k-means set of its command as static anchors;
//! unknown vehicles and VRUs keep the per-type sets (paper, "Command-specific clustering"). The
//! sets are fitted by `ptr cluster` (`per_vehicle_command` of the intention-point file) and stored
//! with the checkpoint's intention points.
//!
//! Command visibility (teacher-student masking, [`CommandVisibility`]) is a property of the data,
//! not of this component: the sample builder hides commands with the scheduled probability
//! (`features::sample`), and evaluation for prediction hides them all.

use ptr_core::nn::{join_path, Dropout, Embedding, EmbeddingConfig, Mlp, MlpConfig};
use ptr_core::nn::{Module, Param, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

use super::schedule::Ramp;
use super::seams::{CenterAgents, ComponentInputs, PlanningComponent, QueryInit};
use super::set::{ComponentError, ModelWidths};
use crate::features::Command;
use crate::layers::decoder_layer::reseed_dropout;
use crate::scenario::ObjectType;

/// How the command enters the model (paper Table V).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandStrategy {
    #[default]
    Preset,
    OneHot,
    Mlp,
}

impl CommandStrategy {
    pub fn from_name(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "preset" => Some(Self::Preset),
            "onehot" | "one_hot" | "one-hot" => Some(Self::OneHot),
            "mlp" => Some(Self::Mlp),
            _ => None,
        }
    }
}

fn yes() -> bool {
    true
}

/// Config of the command component.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandsConfig {
    #[serde(default)]
    pub strategy: CommandStrategy,
    /// Vehicles with a manoeuvre command take their command's intention points.
    #[serde(default = "yes")]
    pub command_intention_points: bool,
    /// Width of `e_c`: the width the strategy needs (decoder width for `preset`, encoder width for
    /// `mlp`; `one_hot` has no embedding). Left out, it is that width; any other value is an error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub embed_dim: Option<usize>,
    /// Dropout on `e_c` during training.
    #[serde(default)]
    pub dropout: f64,
    /// Standard deviation of the embedding's initial N(0, std^2) rows (PyTorch's `nn.Embedding`:
    /// 1). Default: [`CommandsConfig::default_embed_init_std`].
    #[serde(default = "CommandsConfig::default_embed_init_std")]
    pub embed_init_std: f64,
}

impl Default for CommandsConfig {
    fn default() -> Self {
        CommandsConfig {
            strategy: CommandStrategy::Preset,
            command_intention_points: true,
            embed_dim: None,
            dropout: 0.0,
            embed_init_std: Self::default_embed_init_std(),
        }
    }
}

impl CommandsConfig {
    pub fn with_strategy(strategy: CommandStrategy) -> Self {
        CommandsConfig {
            strategy,
            ..Self::default()
        }
    }

    /// 0.02 (the paper gives none). PyTorch's `nn.Embedding` default, N(0, 1), adds a unit-scale
    /// vector to every query content of an agent from the first step; measured on the synthetic
    /// world (`train_mtr --quick --commands preset`, seeds 0 and 1), it cost the pedestrians and
    /// cyclists, whose command (`Vru`) carries nothing their type does not: 8 s minFDE 3.3 / 3.9 m
    /// (seed 1) against MTR's 2.6 / 1.7 m, and 2.6 / 2.3 m with 0.02, the scale of BERT's and GPT's
    /// embedding init. Small rows start the model as MTR and let training grow what helps.
    pub fn default_embed_init_std() -> f64 {
        0.02
    }

    /// The embedding width the strategy needs (None: no embedding).
    fn needed_dim(&self, w: &ModelWidths) -> Option<usize> {
        match self.strategy {
            CommandStrategy::Preset => Some(w.decoder),
            CommandStrategy::Mlp => Some(w.encoder),
            CommandStrategy::OneHot => None,
        }
    }

    pub fn validate(&self, w: &ModelWidths) -> Result<(), ComponentError> {
        let bad = |field: &'static str, msg: String| ComponentError::Config {
            component: "commands",
            field,
            msg,
        };
        match (self.embed_dim, self.needed_dim(w)) {
            (Some(got), Some(want)) if got != want => {
                return Err(bad(
                    "embed_dim",
                    format!(
                        "{got}, but the {:?} strategy needs the model's width {want}",
                        self.strategy
                    ),
                ))
            }
            (Some(got), None) => {
                return Err(bad(
                    "embed_dim",
                    format!("{got}, but the one_hot strategy has no embedding"),
                ))
            }
            _ => {}
        }
        if !(self.embed_init_std.is_finite() && self.embed_init_std >= 0.0) {
            return Err(bad(
                "embed_init_std",
                format!("{} is not a finite value >= 0", self.embed_init_std),
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(bad("dropout", format!("{} not in [0, 1)", self.dropout)));
        }
        if self.command_intention_points && w.vehicle_command_points.is_none() {
            return Err(bad(
                "command_intention_points",
                "the intention points have no per_vehicle_command sets (fit them with `ptr \
                 cluster`, or set command_intention_points to false)"
                    .into(),
            ));
        }
        Ok(())
    }

    pub fn init<B: Backend>(
        &self,
        w: &ModelWidths,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> Result<CommandComponent<B>, ComponentError> {
        self.validate(w)?;
        let embedding = self.needed_dim(w).map(|d| {
            let n = Command::ALL.len();
            let mut e = EmbeddingConfig::new(n, d).init(device, rng);
            if self.embed_init_std != 1.0 {
                e.weight = Param::new(e.weight.val().mul_scalar(self.embed_init_std));
            }
            e
        });
        let fusion = (self.strategy == CommandStrategy::Mlp).then(|| {
            MlpConfig::new(2 * w.encoder, &[w.encoder, w.encoder])
                .with_norm(false)
                .init(device, rng)
        });
        Ok(CommandComponent {
            embedding,
            fusion,
            dropout: Dropout::new(self.dropout, rng),
            vehicle_points: if self.command_intention_points {
                w.vehicle_command_points.clone()
            } else {
                None
            },
            config: self.clone(),
        })
    }
}

/// The teacher-student command visibility (paper, "Training"): the probability that a center
/// agent's true command is visible to the model, as a function of training progress; the SDC
/// keeps its command when `sdc_keeps_command` (planning). The data source applies it when it
/// builds each batch (`SampleConfig::command_visible_prob` at the batch's progress), drawing
/// from the batch's seeded RNG, so the masks are deterministic given the run seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandVisibility {
    pub visible: Ramp,
    #[serde(default = "yes")]
    pub sdc_keeps_command: bool,
}

impl CommandVisibility {
    /// The paper's schedule: 90 % visible, falling to 10 % over the last 5 of 35 epochs.
    pub fn paper() -> Self {
        CommandVisibility {
            visible: Ramp {
                from: 0.9,
                to: 0.1,
                start: 30.0 / 35.0,
                end: 1.0,
            },
            sdc_keeps_command: true,
        }
    }

    /// Every command visible (commands given).
    pub fn always() -> Self {
        CommandVisibility {
            visible: Ramp::constant(1.0),
            sdc_keeps_command: true,
        }
    }

    /// The probability at `progress`, clamped to [0, 1].
    pub fn at(&self, progress: f64) -> f64 {
        self.visible.at(progress).clamp(0.0, 1.0)
    }
}

/// The command component (see the module docs).
#[derive(Clone, Debug)]
pub struct CommandComponent<B: Backend> {
    /// `[6, D]` one row per command (`Command::index`).
    pub embedding: Option<Embedding<B>>,
    /// `Mlp` strategy: `2D -> D -> D`.
    pub fusion: Option<Mlp<B>>,
    pub dropout: Dropout,
    /// Anchors of the vehicle manoeuvres, in `Command::VEHICLE_MANOEUVRES` order, `k` each.
    pub vehicle_points: Option<[Vec<[f32; 2]>; 4]>,
    pub config: CommandsConfig,
}

impl<B: Backend> Module<B> for CommandComponent<B> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        self.embedding.visit(&join_path(prefix, "embedding"), v);
        self.fusion.visit(&join_path(prefix, "fusion"), v);
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        self.embedding.visit_mut(&join_path(prefix, "embedding"), v);
        self.fusion.visit_mut(&join_path(prefix, "fusion"), v);
        Module::<B>::visit_mut(&mut self.dropout, &join_path(prefix, "dropout"), v);
    }
}

impl<B: Backend> CommandComponent<B> {
    /// `e_c` of each center agent's command, `[b, D]` (dropout in training).
    fn embed(&self, center: &CenterAgents<'_>, device: &B::Device) -> Option<Tensor<B, 2>> {
        let e = self.embedding.as_ref()?;
        let ids: Vec<i64> = center.commands.iter().map(|c| c.index() as i64).collect();
        let ids = IntTensor::<B, 1>::from_vec(ids, [center.commands.len()], device);
        Some(self.dropout.forward(&e.forward::<1, 2>(&ids)))
    }

    /// The anchors of the vehicles with a manoeuvre command replaced by their command's set.
    fn command_anchors(&self, anchors: Tensor<B, 3>, center: &CenterAgents<'_>) -> Tensor<B, 3> {
        let Some(sets) = &self.vehicle_points else {
            return anchors;
        };
        let pick = |i: usize| {
            if center.types[i] != ObjectType::Vehicle {
                return None;
            }
            Command::VEHICLE_MANOEUVRES
                .iter()
                .position(|&c| c == center.commands[i])
        };
        let rows: Vec<Option<usize>> = (0..center.commands.len()).map(pick).collect();
        if rows.iter().all(Option::is_none) {
            return anchors;
        }
        let [b, k, _] = anchors.dims();
        let mut host = anchors.to_vec_f32();
        for (i, set) in rows.iter().enumerate() {
            let Some(s) = set else { continue };
            for (q, p) in sets[*s].iter().take(k).enumerate() {
                host[(i * k + q) * 2] = p[0];
                host[(i * k + q) * 2 + 1] = p[1];
            }
        }
        Tensor::from_vec(host, [b, k, 2], &anchors.device())
    }
}

impl<B: Backend> PlanningComponent<B> for CommandComponent<B> {
    fn name(&self) -> &'static str {
        "commands"
    }

    fn agent_input_channels(&self) -> usize {
        match self.config.strategy {
            CommandStrategy::OneHot => Command::ALL.len(),
            _ => 0,
        }
    }

    fn agent_inputs(&self, inputs: &ComponentInputs<'_, B>) -> Option<Tensor<B, 4>> {
        if self.config.strategy != CommandStrategy::OneHot {
            return None;
        }
        let c = Command::ALL.len();
        let (b, no, t) = (
            inputs.center.commands.len(),
            inputs.num_agents,
            inputs.history_steps,
        );
        let mut v = vec![0f32; b * no * t * c];
        for (i, (&a, cmd)) in inputs
            .center
            .agent_index
            .iter()
            .zip(inputs.center.commands)
            .enumerate()
        {
            for s in 0..t {
                v[((i * no + a) * t + s) * c + cmd.index()] = 1.0;
            }
        }
        Some(Tensor::from_vec(v, [b, no, t, c], inputs.device))
    }

    fn center_feature(&self, feature: Tensor<B, 2>, center: &CenterAgents<'_>) -> Tensor<B, 2> {
        let Some(fusion) = &self.fusion else {
            return feature;
        };
        let device = feature.device();
        match self.embed(center, &device) {
            Some(e) => fusion.forward(&Tensor::cat(&[feature, e], 1)),
            None => feature,
        }
    }

    fn init_queries(&self, init: QueryInit<B>, center: &CenterAgents<'_>) -> QueryInit<B> {
        let anchors = self.command_anchors(init.anchors, center);
        let content = match (
            self.config.strategy,
            self.embed(center, &init.content.device()),
        ) {
            (CommandStrategy::Preset, Some(e)) => {
                let [b, k, d] = init.content.dims();
                let e3: Tensor<B, 3> = e.reshape([b, 1, d]).expand([b, k, d]);
                init.content + e3
            }
            _ => init.content,
        };
        QueryInit { content, anchors }
    }

    fn reseed(&mut self, rng: &mut StdRng) {
        reseed_dropout(&mut self.dropout, rng);
    }
}
