//! GameFormer's model configuration (`reference/gameformer_dipp.md` section 4; the official
//! `GameFormer(modalities=6, neighbors_to_predict=10, future_len=50, encoder_layers=6,
//! decoder_levels=4)`, d_model 256, 8 heads, FFN 1024, dropout 0.1). The lane-encoder widths are
//! the official ones relative to `d_model` (three 3 -> d/2 lines, a 1 -> d/4 speed limit, d/4
//! attribute embeddings, a 2d -> 3d/2 -> d point MLP), so `official()` is exactly the paper's model.
//!
//! [`GameFormerConfig::lite`] is the CPU-research configuration of DESIGN.md section 6: one
//! shared fusion pass over every agent's tokens (`shared_fusion`, see `encoder.rs`), polylines
//! pooled into 2 tokens instead of 10, half the width, 2 encoder layers and 2 interaction levels,
//! a query residual in the decoder's cross-attention (`blocks.rs`) and the GMM means as offsets
//! from each agent's constant-velocity rollout (`kinematic_anchor`, `decoder.rs`): the official
//! heads learn the whole displacement from the current position, which a 480-step CPU run does
//! not (it planned worse than constant velocity even at 1 s: 1.26 m against 0.50 m).
//! `components` are PTR's planning components on GameFormer (`planning.rs`); empty, the model is
//! GameFormer exactly.

use serde::{Deserialize, Serialize};

use crate::planning::{CommandStrategy, ComponentsConfig, ModelWidths, PolylineShape};

/// A config that cannot build a model; names the field.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GameFormerConfigError {
    #[error("GameFormer config: `{field}` = {value}: {why}")]
    Field {
        field: &'static str,
        value: String,
        why: &'static str,
    },
    #[error("GameFormer config: {0}")]
    Component(String),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GameFormerConfig {
    pub d_model: usize,
    pub n_heads: usize,
    pub d_ffn: usize,
    /// Fusion encoder layers (official 6).
    pub encoder_layers: usize,
    /// Interaction levels after level 0 (official 4: five decoding stages).
    pub levels: usize,
    /// Modes per agent (official 6).
    pub modes: usize,
    /// Neighbours decoded besides the ego (official 10): the model decodes `neighbors + 1` agents.
    pub neighbors: usize,
    /// Future steps at 10 Hz (official 50).
    pub future_len: usize,
    /// Points per lane / crosswalk polyline (official 100; the positional table's length).
    pub map_points: usize,
    /// Points per map segment (official 10): max-pooled into one token.
    pub segment: usize,
    pub dropout: f64,
    /// One fusion-encoder pass over [all actors | every agent's map tokens] shared by all decoded
    /// agents (the lite), instead of the official pass per agent over its own map.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub shared_fusion: bool,
    /// The decoder's CrossTransformers add their query to the attention output (the lite; the
    /// official passes the query only through the attention weights).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub query_residual: bool,
    /// The GMM heads' means are offsets from each agent's constant-velocity rollout of its
    /// current state (`x + v (t + 1) dt`) instead of from its current position (the official):
    /// the lite, so a short CPU run learns the deviation from the kinematic prior rather than the
    /// prior itself (module docs).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub kinematic_anchor: bool,
    /// PTR's planning components (empty: GameFormer).
    #[serde(default, skip_serializing_if = "ComponentsConfig::is_empty")]
    pub components: ComponentsConfig,
}

impl GameFormerConfig {
    /// The official open-loop planner (15,063,277 trainable values, README section 3).
    pub fn official() -> Self {
        GameFormerConfig {
            d_model: 256,
            n_heads: 8,
            d_ffn: 1024,
            encoder_layers: 6,
            levels: 4,
            modes: 6,
            neighbors: 10,
            future_len: 50,
            map_points: 100,
            segment: 10,
            dropout: 0.1,
            shared_fusion: false,
            query_residual: false,
            kinematic_anchor: false,
            components: ComponentsConfig::default(),
        }
    }

    /// GameFormer-lite (module docs): 2,154,075 trainable values against the official 15,063,277.
    pub fn lite() -> Self {
        GameFormerConfig {
            d_model: 128,
            n_heads: 8,
            d_ffn: 512,
            encoder_layers: 2,
            levels: 2,
            segment: 50,
            shared_fusion: true,
            query_residual: true,
            kinematic_anchor: true,
            ..Self::official()
        }
    }

    /// `official`, `lite`, and `ptr-` of either (every planning component, `planning.rs`).
    pub fn named(name: &str) -> Option<Self> {
        match name.strip_prefix("ptr-") {
            Some(base) => Self::named(base)
                .filter(|_| !base.starts_with("ptr-"))
                .map(super::planning::ptr_gameformer),
            None => match name {
                "official" => Some(Self::official()),
                "lite" => Some(Self::lite()),
                _ => None,
            },
        }
    }

    /// The host widths the planning components are built for: the decoder's queries are the
    /// `modes` of each agent; GameFormer has no intention points, so no command points.
    pub fn model_widths(&self) -> ModelWidths {
        ModelWidths {
            encoder: self.d_model,
            decoder: self.d_model,
            queries: self.modes,
            decoder_layers: self.levels + 1,
            decoder_heads: self.n_heads,
            decoder_dropout: self.dropout,
            map_decoder: self.d_model,
            map_polyline: PolylineShape {
                hidden: self.d_model,
                num_layers: 3,
                num_pre_layers: 1,
            },
            vehicle_command_points: None,
        }
    }

    /// The planning-sample features this model reads (`features::planning_sample`): its
    /// neighbours, future steps and polyline points; lanes and crosswalks per agent as the
    /// pipeline's defaults (the encoder takes any number).
    pub fn planning_features(&self) -> crate::features::planning_sample::PlanningConfig {
        crate::features::planning_sample::PlanningConfig {
            num_neighbors: self.neighbors,
            future: self.future_len,
            lane_points: self.map_points,
            crosswalk_points: self.map_points,
            ..Default::default()
        }
    }

    /// Agents decoded (ego + neighbours).
    pub fn agents(&self) -> usize {
        self.neighbors + 1
    }

    /// Checks the widths fit together.
    pub fn validate(&self) -> Result<(), GameFormerConfigError> {
        let bad = |field, value: &dyn std::fmt::Display, why| {
            Err(GameFormerConfigError::Field {
                field,
                value: value.to_string(),
                why,
            })
        };
        if self.d_model == 0 || !self.d_model.is_multiple_of(4) {
            return bad("d_model", &self.d_model, "must be a positive multiple of 4");
        }
        if self.n_heads == 0 || !self.d_model.is_multiple_of(self.n_heads) {
            return bad("n_heads", &self.n_heads, "must divide d_model");
        }
        for (field, value) in [
            ("d_ffn", self.d_ffn),
            ("encoder_layers", self.encoder_layers),
            ("modes", self.modes),
            ("future_len", self.future_len),
            ("map_points", self.map_points),
            ("segment", self.segment),
        ] {
            if value == 0 {
                return bad(field, &value, "must be positive");
            }
        }
        if !self.map_points.is_multiple_of(self.segment) {
            return bad("segment", &self.segment, "must divide map_points");
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout", &self.dropout, "must be in [0, 1)");
        }
        if let Some(c) = self.components.commands() {
            if c.strategy == CommandStrategy::OneHot {
                return bad(
                    "components",
                    &"commands.strategy = one_hot",
                    "early fusion into the agent LSTMs is not wired into GameFormer (preset and \
                     mlp are)",
                );
            }
        }
        self.components
            .validate(&self.model_widths())
            .map_err(|e| GameFormerConfigError::Component(e.to_string()))
    }
}
