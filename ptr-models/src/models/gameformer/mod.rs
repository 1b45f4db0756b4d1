//! GameFormer, the level-k game-theoretic planner (MCZhi/GameFormer open-loop variant;
//! `reference/gameformer_dipp.md` section 4; DESIGN.md section 6), generic over the backend.
//! [`GameFormerConfig::official`] is the official full model and loads the official weights
//! strictly by their PyTorch names ([`official`]).
//!
//! - `config`: widths, levels, modes; `checkpoint_io`: save / load with the config; `input`: the four input tensors from a tensor file;
//! - `seq`: Sequential-indexed MLPs; `encoder`: agent LSTMs, lane / crosswalk encoders,
//!   segmenting, the per-agent fusion encoder; `blocks`: Cross/SelfTransformer, GMM head,
//!   FutureEncoder; `decoder`: level 0 and the interaction levels;
//! - `official`: strict load of an official state_dict; `trace`: outputs under the fixture's
//!   `enc.*` / `dec.*` names;
//! - `loss`: the official `level_k_loss` and `motion_metrics`; `open_loop`: the open-loop test
//!   metrics of one sample (plan, collision, miss, planning error, prediction ADE/FDE);
//! - `planning`: PTR's planning components on GameFormer (the adapter to the component layer's
//!   seams, the PTR-GameFormer config, the loss view of the ego's plan).

pub mod blocks;
pub mod checkpoint_io;
pub mod config;
pub mod decoder;
pub mod encoder;
pub mod input;
pub mod loss;
pub mod official;
pub mod open_loop;
pub mod planning;
pub mod seq;
pub mod trace;

pub use config::{GameFormerConfig, GameFormerConfigError};
pub use decoder::{GameFormerDecoder, Level};
pub use encoder::{Encoded, GameFormerEncoder};
pub use input::{GameFormerInput, GameFormerInputError};
pub use planning::DecodedAgents;

use crate::planning::{Components, PlanningComponent};

/// Mixed into the model seed for the components' own RNG stream.
const COMPONENT_SEED: u64 = 0x5052_5452_434f_4d50;

use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

/// Inputs that do not fit the model (checked before the forward pass).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GameFormerShapeError {
    #[error("GameFormer: {what} is {got}, the model needs {want}")]
    Mismatch {
        what: &'static str,
        got: usize,
        want: usize,
    },
    #[error(
        "GameFormer: the model has the reachable-lane component but the input has no \
         `reachable_lanes` (build batches with train::gameformer::LaneFeatures)"
    )]
    MissingLanes,
}

/// The model: `encoder.*` and `decoder.*` as in the official state_dict, and the planning
/// components under `components.*` (none in GameFormer).
#[derive(Clone, Debug)]
pub struct GameFormer<B: Backend> {
    pub encoder: GameFormerEncoder<B>,
    pub decoder: GameFormerDecoder<B>,
    pub components: Components<B>,
    pub config: GameFormerConfig,
}

ptr_core::impl_module!(GameFormer {
    encoder,
    decoder,
    components
});

/// The encoder's tensors and every level (0..=levels) of the decoder.
#[derive(Clone, Debug)]
pub struct GameFormerOutput<B: Backend> {
    pub encoded: Encoded<B>,
    pub levels: Vec<Level<B>>,
}

impl GameFormerConfig {
    /// The model with freshly drawn weights (seeded; PyTorch's default init per layer).
    pub fn init<B: Backend>(
        &self,
        device: &B::Device,
        seed: u64,
    ) -> Result<GameFormer<B>, GameFormerConfigError> {
        self.validate()?;
        // Components draw from their own stream, so the base weights are GameFormer's whatever
        // components are on (and the adapter's branch projections come after them).
        let mut own = StdRng::seed_from_u64(seed ^ COMPONENT_SEED);
        let components: Components<B> = self
            .components
            .init(&self.model_widths(), device, &mut own)
            .map_err(|e| GameFormerConfigError::Component(e.to_string()))?;
        let mut rng = StdRng::seed_from_u64(seed);
        let extra = components.head_channels();
        let encoder = GameFormerEncoder::new(self, device, &mut rng);
        let mut decoder = GameFormerDecoder::new(self, extra, device, &mut rng);
        decoder.add_branch_projections(components.branch_width(), self, device, &mut own);
        Ok(GameFormer {
            encoder,
            decoder,
            components,
            config: self.clone(),
        })
    }
}

impl<B: Backend> GameFormer<B> {
    /// Checks the input's agents, points and future length against the config.
    pub fn check_input(&self, input: &GameFormerInput<B>) -> Result<(), GameFormerShapeError> {
        let c = &self.config;
        let bad = |what, got, want| Err(GameFormerShapeError::Mismatch { what, got, want });
        let agents = input.neighbors.dims()[1] + 1;
        if agents != c.agents() {
            return bad(
                "the number of agents (ego + neighbours)",
                agents,
                c.agents(),
            );
        }
        let lane_points = input.map_lanes.dims()[3];
        if lane_points != c.map_points {
            return bad("the number of points per lane", lane_points, c.map_points);
        }
        if self.config.components.reachable_lanes().is_some() && input.reachable_lanes.is_none() {
            return Err(GameFormerShapeError::MissingLanes);
        }
        let cw_points = input.map_crosswalks.dims()[3];
        if !cw_points.is_multiple_of(c.segment) || cw_points == 0 {
            return bad(
                "the number of points per crosswalk (a multiple of the segment)",
                cw_points,
                c.segment,
            );
        }
        Ok(())
    }

    /// Encoder and every decoder level; `check_input` first (a mismatch is an error).
    pub fn try_forward(
        &self,
        input: &GameFormerInput<B>,
    ) -> Result<GameFormerOutput<B>, GameFormerShapeError> {
        self.check_input(input)?;
        Ok(self.forward(input))
    }

    /// Encoder and every decoder level (inputs assumed checked); every command Unknown.
    pub fn forward(&self, input: &GameFormerInput<B>) -> GameFormerOutput<B> {
        self.forward_agents(input, None)
    }

    /// As [`forward`](Self::forward), with the decoded agents' types and visible commands for
    /// the planning components (None: types from the input, every command Unknown).
    pub fn forward_agents(
        &self,
        input: &GameFormerInput<B>,
        agents: Option<&DecodedAgents>,
    ) -> GameFormerOutput<B> {
        if self.components.is_empty() {
            let encoded = self.encoder.forward(input);
            let levels = self.decoder.forward(&encoded);
            return GameFormerOutput { encoded, levels };
        }
        let own;
        let agents = match agents {
            Some(a) => a,
            None => {
                own = DecodedAgents::from_input(input, self.config.agents());
                &own
            }
        };
        let encoded = self
            .encoder
            .forward_with(input, &self.components, Some(agents));
        let levels = self
            .decoder
            .forward_with(&encoded, &self.components, Some(agents));
        GameFormerOutput { encoded, levels }
    }

    /// Re-seeds every dropout of the model from `seed` (visiting order).
    pub fn reseed(&mut self, seed: u64) {
        ptr_core::nn::reseed_dropouts(self, &mut StdRng::seed_from_u64(seed));
    }
}
