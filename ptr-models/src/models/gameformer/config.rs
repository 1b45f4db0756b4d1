//! GameFormer's model configuration (`reference/gameformer_dipp.md` section 4; the official
//! `GameFormer(modalities=6, neighbors_to_predict=10, future_len=50, encoder_layers=6,
//! decoder_levels=4)`, d_model 256, 8 heads, FFN 1024, dropout 0.1). The lane-encoder widths are
//! the official ones relative to `d_model` (three 3 -> d/2 lines, a 1 -> d/4 speed limit, d/4
//! attribute embeddings, a 2d -> 3d/2 -> d point MLP), so `official()` is exactly the paper's model.

use serde::{Deserialize, Serialize};

/// A config that cannot build a model; names the field.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GameFormerConfigError {
    #[error("GameFormer config: `{field}` = {value}: {why}")]
    Field {
        field: &'static str,
        value: String,
        why: &'static str,
    },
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
        Ok(())
    }
}
