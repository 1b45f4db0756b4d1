//! MTR, the Motion Transformer baseline (`reference/mtr.md` sections 2-5; DESIGN.md section 6),
//! generic over the backend: [`Mtr`] = context encoder + motion decoder + its planning components
//! (`crate::planning::Components`, built from [`MtrConfig::components`]; empty: the base model)
//! + the per-type (and, for the command component, per-vehicle-command) intention points.
//!
//! - `config`: serde config with the paper's `full` setting (65.78 M parameters) and CPU settings;
//! - `input`: batch tensors; `encoder`, `decoder`: the network; `hooks`: the adapter to the
//!   planning components' seams;
//! - `inference`: softmax, endpoint NMS to 6 modes, world frame, official submission;
//! - `official`: official state_dicts and `input.*` tensors; `trace`: outputs under the official
//!   tensor names (parity with the official code, `shared/data/mtr/README.md`).
//!
//! Parameter paths are the official state_dict's (`context_encoder.agent_polyline_encoder...`,
//! `motion_decoder.obj_decoder_layers.3.ca_qcontent_proj.weight`, ...).

pub mod checkpoint_io;
pub mod config;
pub mod config_check;
pub mod decoder;
pub mod encoder;
pub mod hooks;
pub mod inference;
pub mod input;
pub mod official;
pub mod trace;

pub use config::{MtrConfig, MtrDecoderConfig, MtrEncoderConfig, MtrLossConfig};
pub use decoder::{DecoderTrace, LayerPrediction, LayerTrace, MtrDecoder, MtrOutput};
pub use encoder::{EncodedScene, MtrEncoder, TokenSet};
pub use hooks::{MtrHooks, NoHooks};
pub use inference::{final_predictions, nms_top_modes, to_submission, to_world, FinalPrediction};
pub use input::{MtrInput, MtrTargets};

use ptr_core::nn::{join_path, Module, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::features::intention_points::IntentionPoints;
use crate::features::Command;
use crate::planning::{ComponentError, Components, ModelWidths, PolylineShape};
use crate::scenario::ObjectType;

/// Intention points per center-agent type, `k` each (agent frame, x forward), and optionally per
/// vehicle manoeuvre (the command component's anchors).
#[derive(Clone, Debug, PartialEq)]
pub struct IntentionTable {
    pub k: usize,
    /// Vehicle, pedestrian, cyclist.
    pub sets: [Vec<[f32; 2]>; 3],
    /// Left turn, straight, right turn, stationary (`Command::VEHICLE_MANOEUVRES`).
    pub vehicle_commands: Option<[Vec<[f32; 2]>; 4]>,
}

#[derive(Debug, thiserror::Error)]
pub enum MtrError {
    #[error("intention points: set {set} missing or has {got} points, the model needs {k}")]
    IntentionPoints { set: String, got: usize, k: usize },
    #[error(transparent)]
    Component(#[from] ComponentError),
    #[error("MTR config: {0}")]
    Config(#[from] config_check::ConfigCheckError),
}

impl IntentionTable {
    /// From the features' intention point sets: every type needs `k` points; the vehicle
    /// command sets are taken when any is present (each with `k` points; a manoeuvre without a
    /// set takes the vehicles' per-type set, as `IntentionPoints::for_agent` does).
    pub fn from_points(p: &IntentionPoints, k: usize) -> Result<Self, MtrError> {
        let get = |sets: &std::collections::BTreeMap<String, Vec<[f32; 2]>>, name: &str| {
            let v = sets.get(name).cloned().unwrap_or_default();
            if v.len() != k {
                return Err(MtrError::IntentionPoints {
                    set: name.into(),
                    got: v.len(),
                    k,
                });
            }
            Ok(v)
        };
        let ty = |t: ObjectType| get(&p.per_type, t.proto_name());
        let cmd = |c: Command| {
            if p.per_vehicle_command.contains_key(c.name()) {
                get(&p.per_vehicle_command, c.name())
            } else {
                ty(ObjectType::Vehicle)
            }
        };
        let [l, s, r, st] = Command::VEHICLE_MANOEUVRES;
        let vehicle_commands = if p.per_vehicle_command.is_empty() {
            None
        } else {
            Some([cmd(l)?, cmd(s)?, cmd(r)?, cmd(st)?])
        };
        Ok(IntentionTable {
            k,
            sets: [
                ty(ObjectType::Vehicle)?,
                ty(ObjectType::Pedestrian)?,
                ty(ObjectType::Cyclist)?,
            ],
            vehicle_commands,
        })
    }

    /// The features' form (`per_vehicle_command` empty without command sets).
    pub fn to_points(&self) -> IntentionPoints {
        let names = [
            ObjectType::Vehicle,
            ObjectType::Pedestrian,
            ObjectType::Cyclist,
        ];
        let mut p = IntentionPoints {
            k: self.k,
            per_type: names
                .iter()
                .zip(&self.sets)
                .map(|(t, s)| (t.proto_name().to_string(), s.clone()))
                .collect(),
            per_vehicle_command: Default::default(),
        };
        if let Some(c) = &self.vehicle_commands {
            for (cmd, set) in Command::VEHICLE_MANOEUVRES.iter().zip(c) {
                p.per_vehicle_command
                    .insert(cmd.name().to_string(), set.clone());
            }
        }
        p
    }

    /// A generic fan of `k` endpoints (for tests and for building a model before clustering):
    /// rings of headings and distances scaled per type.
    pub fn fan(k: usize) -> Self {
        let make = |scale: f32| {
            (0..k)
                .map(|i| {
                    let ring = (i % 4) as f32 + 1.0;
                    let a = (i / 4) as f32 / (k as f32 / 4.0).max(1.0) * std::f32::consts::TAU;
                    [scale * ring * a.cos(), scale * ring * a.sin()]
                })
                .collect()
        };
        IntentionTable {
            k,
            sets: [make(15.0), make(3.0), make(6.0)],
            vehicle_commands: None,
        }
    }

    /// The set for a type (vehicles for anything that is not a pedestrian or cyclist).
    pub fn for_type(&self, t: ObjectType) -> &[[f32; 2]] {
        match t {
            ObjectType::Pedestrian => &self.sets[1],
            ObjectType::Cyclist => &self.sets[2],
            _ => &self.sets[0],
        }
    }

    /// `[b, k, 2]` for the center agents' types.
    pub fn tensor<B: Backend>(&self, types: &[ObjectType], device: &B::Device) -> Tensor<B, 3> {
        let data: Vec<f32> = types
            .iter()
            .flat_map(|&t| self.for_type(t).iter().flat_map(|p| p.iter().copied()))
            .collect();
        Tensor::from_vec(data, [types.len(), self.k, 2], device)
    }
}

/// The MTR model with its planning components `H` (default: the config's `Components`; empty,
/// the base model).
#[derive(Clone, Debug)]
pub struct Mtr<B: Backend, H: MtrHooks<B> = Components<B>> {
    pub context_encoder: MtrEncoder<B>,
    pub motion_decoder: MtrDecoder<B>,
    /// The components; their parameters live under `extensions.<component name>.`.
    pub extensions: H,
    pub intention: IntentionTable,
    pub config: MtrConfig,
}

impl<B: Backend, H: MtrHooks<B>> Module<B> for Mtr<B, H> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        self.context_encoder
            .visit(&join_path(prefix, "context_encoder"), v);
        self.motion_decoder
            .visit(&join_path(prefix, "motion_decoder"), v);
        self.extensions.visit(&join_path(prefix, "extensions"), v);
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        self.context_encoder
            .visit_mut(&join_path(prefix, "context_encoder"), v);
        self.motion_decoder
            .visit_mut(&join_path(prefix, "motion_decoder"), v);
        self.extensions
            .visit_mut(&join_path(prefix, "extensions"), v);
    }
}

/// Seed of the components' parameters: a stream of its own, so the base model's parameters are
/// the same with and without components (except the layers whose width the components change).
fn component_seed(seed: u64) -> u64 {
    seed ^ 0x5052_5f43_4f4d_5053
}

impl MtrConfig {
    /// The widths and tables the components are built for.
    pub fn component_widths(&self, intention: &IntentionTable) -> ModelWidths {
        ModelWidths {
            encoder: self.encoder.d_model,
            decoder: self.decoder.d_model,
            queries: self.decoder.num_intention_points,
            decoder_layers: self.decoder.num_decoder_layers,
            decoder_heads: self.decoder.num_attn_head,
            decoder_dropout: self.decoder.dropout,
            map_decoder: self.decoder.map_d_model,
            map_polyline: PolylineShape {
                hidden: self.encoder.num_channel_in_mlp_map,
                num_layers: self.encoder.num_layer_in_mlp_map,
                num_pre_layers: self.encoder.num_layer_in_pre_mlp_map,
            },
            vehicle_command_points: intention.vehicle_commands.clone(),
        }
    }

    /// The model with the config's components, seeded. Panics on a bad component config (use
    /// [`try_init`](Self::try_init) for configs read from files).
    #[track_caller]
    pub fn init<B: Backend>(
        &self,
        intention: IntentionTable,
        device: &B::Device,
        seed: u64,
    ) -> Mtr<B> {
        match self.try_init(intention, device, seed) {
            Ok(m) => m,
            Err(e) => panic!("MtrConfig::init: {e}"),
        }
    }

    /// The model with the config's components; a bad component config is an error naming it.
    pub fn try_init<B: Backend>(
        &self,
        intention: IntentionTable,
        device: &B::Device,
        seed: u64,
    ) -> Result<Mtr<B>, MtrError> {
        self.check()?;
        let mut rng = StdRng::seed_from_u64(component_seed(seed));
        let widths = self.component_widths(&intention);
        let components = self.components.init(&widths, device, &mut rng)?;
        Ok(self.build(components, intention, device, seed))
    }

    /// The model with a component set of the caller's (the config's `components` must be empty:
    /// the set is not saved with the config).
    #[track_caller]
    pub fn init_with<B: Backend, H: MtrHooks<B>>(
        &self,
        hooks: H,
        intention: IntentionTable,
        device: &B::Device,
        seed: u64,
    ) -> Mtr<B, H> {
        assert!(
            self.components.is_empty(),
            "MtrConfig::init_with: the config lists components ({:?}); use init",
            self.components
        );
        self.build(hooks, intention, device, seed)
    }

    #[track_caller]
    fn build<B: Backend, H: MtrHooks<B>>(
        &self,
        hooks: H,
        intention: IntentionTable,
        device: &B::Device,
        seed: u64,
    ) -> Mtr<B, H> {
        assert_eq!(
            intention.k, self.decoder.num_intention_points,
            "MtrConfig::init: {} intention points per type, config wants {}",
            intention.k, self.decoder.num_intention_points
        );
        let mut rng = StdRng::seed_from_u64(seed);
        let context_encoder =
            self.encoder
                .init_with_agent_channels(hooks.agent_input_channels(), device, &mut rng);
        let motion_decoder = MtrDecoder::init(
            self,
            hooks.branch_width(),
            hooks.head_channels(),
            device,
            &mut rng,
        );
        Mtr {
            context_encoder,
            motion_decoder,
            extensions: hooks,
            intention,
            config: self.clone(),
        }
    }
}

impl<B: Backend, H: MtrHooks<B>> Mtr<B, H> {
    /// The scene encoder with the components' agent inputs and token sets, and their rewrite of
    /// the center agents' features.
    pub fn encode(&self, input: &MtrInput<B>) -> EncodedScene<B> {
        let device = input.obj_trajs.device();
        let ci = hooks::component_inputs(input, &device);
        let agent_channels = if self.extensions.agent_input_channels() > 0 {
            self.extensions.agent_inputs(&ci)
        } else {
            None
        };
        let extra = if self.extensions.num_token_sets() > 0 {
            self.extensions.token_sets(&ci)
        } else {
            Vec::new()
        };
        let mut scene = self.context_encoder.forward(input, extra, agent_channels);
        scene.center_objects_feature = self
            .extensions
            .center_feature(scene.center_objects_feature, &ci.center);
        scene
    }

    pub fn forward(&self, input: &MtrInput<B>) -> MtrOutput<B> {
        let scene = self.encode(input);
        let points = self
            .intention
            .tensor(&input.center_types, &scene.center_objects_feature.device());
        self.motion_decoder
            .forward(input, &scene, points, &self.extensions)
    }

    /// Re-seeds every dropout RNG from `seed`, the components' after the base model's (the trainer
    /// calls this before each step, so a run resumed from a checkpoint draws the same masks as an
    /// uninterrupted one).
    pub fn reseed(&mut self, seed: u64) {
        let mut rng = StdRng::seed_from_u64(seed);
        self.context_encoder.reseed(&mut rng);
        self.motion_decoder.reseed(&mut rng);
        self.extensions.reseed(&mut rng);
    }

    /// The components' loss terms on a forward's output (empty without components).
    pub fn component_losses(
        &self,
        input: &MtrInput<B>,
        targets: &MtrTargets<B>,
        out: &MtrOutput<B>,
        ctx: &crate::train::TrainContext,
    ) -> Vec<crate::planning::LossTerm<B>> {
        self.extensions
            .losses(&hooks::loss_view(input, targets, out), ctx)
    }
}
