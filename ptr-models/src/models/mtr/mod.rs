//! MTR, the Motion Transformer baseline (`reference/mtr.md` sections 2-5; DESIGN.md section 6),
//! generic over the backend: [`Mtr`] = context encoder + motion decoder + a hook set
//! ([`MtrHooks`], [`NoHooks`] for the base model) + the per-type intention points.
//!
//! - `config`: serde config with the paper's `full` setting (65.78 M parameters) and CPU settings;
//! - `input`: batch tensors; `encoder`, `decoder`: the network; `hooks`: the extension seams;
//! - `inference`: softmax, endpoint NMS to 6 modes, world frame, official submission;
//! - `official`: official state_dicts and `input.*` tensors; `trace`: outputs under the official
//!   tensor names (parity with the official code, `shared/data/mtr/README.md`).
//!
//! Parameter paths are the official state_dict's (`context_encoder.agent_polyline_encoder...`,
//! `motion_decoder.obj_decoder_layers.3.ca_qcontent_proj.weight`, ...).

pub mod checkpoint_io;
pub mod config;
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
pub use hooks::{BranchInput, MtrHooks, NoHooks, QueryInit};
pub use inference::{final_predictions, nms_top_modes, to_submission, to_world, FinalPrediction};
pub use input::{MtrInput, MtrTargets};

use ptr_core::nn::{join_path, Module, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::features::intention_points::IntentionPoints;
use crate::scenario::ObjectType;

/// Intention points per center-agent type, `k` each (agent frame, x forward).
#[derive(Clone, Debug, PartialEq)]
pub struct IntentionTable {
    pub k: usize,
    /// Vehicle, pedestrian, cyclist.
    pub sets: [Vec<[f32; 2]>; 3],
}

#[derive(Debug, thiserror::Error)]
pub enum MtrError {
    #[error("intention points: set {set} missing or has {got} points, the model needs {k}")]
    IntentionPoints { set: String, got: usize, k: usize },
}

impl IntentionTable {
    /// From the features' intention point sets (per type); every type needs `k` points.
    pub fn from_points(p: &IntentionPoints, k: usize) -> Result<Self, MtrError> {
        let get = |t: ObjectType| {
            let v = p.per_type.get(t.proto_name()).cloned().unwrap_or_default();
            if v.len() != k {
                return Err(MtrError::IntentionPoints {
                    set: t.proto_name().into(),
                    got: v.len(),
                    k,
                });
            }
            Ok(v)
        };
        Ok(IntentionTable {
            k,
            sets: [
                get(ObjectType::Vehicle)?,
                get(ObjectType::Pedestrian)?,
                get(ObjectType::Cyclist)?,
            ],
        })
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

/// The MTR model with a hook set `H` ([`NoHooks`] = the base model).
#[derive(Clone, Debug)]
pub struct Mtr<B: Backend, H: MtrHooks<B> = NoHooks> {
    pub context_encoder: MtrEncoder<B>,
    pub motion_decoder: MtrDecoder<B>,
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

impl MtrConfig {
    /// The base model, seeded.
    pub fn init<B: Backend>(
        &self,
        intention: IntentionTable,
        device: &B::Device,
        seed: u64,
    ) -> Mtr<B> {
        self.init_with(NoHooks, intention, device, seed)
    }

    /// The model with a hook set (its `extra_branch_width` sizes the fusion MLPs).
    #[track_caller]
    pub fn init_with<B: Backend, H: MtrHooks<B>>(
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
        let context_encoder = self.encoder.init(device, &mut rng);
        let motion_decoder = MtrDecoder::init(self, hooks.extra_branch_width(), device, &mut rng);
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
    pub fn forward(&self, input: &MtrInput<B>) -> MtrOutput<B> {
        let extra = self.extensions.encoder_tokens(input);
        let scene = self.context_encoder.forward(input, extra);
        let points = self
            .intention
            .tensor(&input.center_types, &scene.center_objects_feature.device());
        self.motion_decoder
            .forward(input, &scene, points, &self.extensions)
    }

    /// Re-seeds every dropout RNG from `seed` (the trainer calls this before each step, so a run
    /// resumed from a checkpoint draws the same masks as an uninterrupted one).
    pub fn reseed(&mut self, seed: u64) {
        let mut rng = StdRng::seed_from_u64(seed);
        self.context_encoder.reseed(&mut rng);
        self.motion_decoder.reseed(&mut rng);
    }
}
