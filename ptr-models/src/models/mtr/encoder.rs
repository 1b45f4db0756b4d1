//! MTR's context encoder (`reference/mtr.md` section 2, `mtr_encoder.py`): PointNet encoders of
//! the agent histories (with the valid mask appended as a channel) and of the map polylines, then
//! post-norm transformer layers with local attention over each token's k nearest tokens (3-D
//! distance, same center-agent sample, itself included, computed once) and the sine embedding of
//! the token xy added to queries and keys. The planning components' token sets join the same
//! attention, and their agent input channels the agent PointNet (`hooks.rs`).
//! Parameter paths: `agent_polyline_encoder`, `map_polyline_encoder`, `self_attn_layers.{i}`.

use ptr_core::nn::{
    knn_neighbours, sine_embed, Attend, EncoderLayer, EncoderLayerConfig, PolylineEncoder,
    PolylineEncoderConfig,
};
use ptr_core::ops::CmpOp;
use ptr_core::prelude::*;
use rand::rngs::StdRng;

use super::config::MtrEncoderConfig;
use super::input::MtrInput;
use crate::layers::decoder_layer::reseed_dropout;

pub use crate::planning::TokenSet;

/// The encoder's output (`reference/mtr.md` 2.5).
#[derive(Clone, Debug)]
pub struct EncodedScene<B: Backend> {
    pub obj: TokenSet<B>,
    pub map: TokenSet<B>,
    /// The components' token sets, encoded, in the order given.
    pub extra: Vec<TokenSet<B>>,
    /// `[b, d]` the center agents' features.
    pub center_objects_feature: Tensor<B, 2>,
}

#[derive(Clone, Debug)]
pub struct MtrEncoder<B: Backend> {
    pub agent_polyline_encoder: PolylineEncoder<B>,
    pub map_polyline_encoder: PolylineEncoder<B>,
    pub self_attn_layers: Vec<EncoderLayer<B>>,
    pub num_neighbors: usize,
}

ptr_core::impl_module!(MtrEncoder {
    agent_polyline_encoder,
    map_polyline_encoder,
    self_attn_layers
});

impl MtrEncoderConfig {
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> MtrEncoder<B> {
        self.init_with_agent_channels(0, device, rng)
    }

    /// With `extra` more input channels per agent and step (planning components' agent inputs,
    /// after the mask channel).
    pub fn init_with_agent_channels<B: Backend>(
        &self,
        extra: usize,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> MtrEncoder<B> {
        MtrEncoder {
            agent_polyline_encoder: PolylineEncoderConfig::new(
                self.num_input_attr_agent + 1 + extra,
                self.num_channel_in_mlp_agent,
                self.num_layer_in_mlp_agent,
                1,
            )
            .with_d_out(self.d_model)
            .init(device, rng),
            map_polyline_encoder: PolylineEncoderConfig::new(
                self.num_input_attr_map,
                self.num_channel_in_mlp_map,
                self.num_layer_in_mlp_map,
                self.num_layer_in_pre_mlp_map,
            )
            .with_d_out(self.d_model)
            .init(device, rng),
            self_attn_layers: (0..self.num_attn_layers)
                .map(|_| {
                    EncoderLayerConfig::new(self.d_model, self.num_attn_head, 4 * self.d_model)
                        .with_dropout(self.dropout)
                        .init(device, rng)
                })
                .collect(),
            num_neighbors: self.num_of_attn_neighbors,
        }
    }
}

/// `mask [b, n, t]` -> `[b, n]`: any valid step.
pub fn any_valid<B: Backend>(mask: &BoolTensor<B, 3>) -> BoolTensor<B, 2> {
    let [b, n, _] = mask.dims();
    mask.int()
        .sum_dim(2)
        .cmp_scalar(0, CmpOp::Gt)
        .reshape([b, n])
}

/// The xy of positions `[b, n, 3]`.
pub fn xy<B: Backend>(pos: &Tensor<B, 3>) -> Tensor<B, 3> {
    pos.narrow(2, 0, 2)
}

impl<B: Backend> MtrEncoder<B> {
    pub fn d_model(&self) -> usize {
        self.self_attn_layers
            .first()
            .map(|l| l.norm1.weight.dims()[0])
            .unwrap_or(0)
    }

    /// `extra`: the components' token sets; `agent_channels`: their per-step agent inputs
    /// `[b, no, t, c]`, appended after the mask channel.
    pub fn forward(
        &self,
        input: &MtrInput<B>,
        extra: Vec<TokenSet<B>>,
        agent_channels: Option<Tensor<B, 4>>,
    ) -> EncodedScene<B> {
        let [b, no, t, _] = input.obj_trajs.dims();
        let mask_ch: Tensor<B, 4> = input.obj_mask.float().reshape([b, no, t, 1]);
        let obj_in = match agent_channels {
            None => Tensor::cat(&[input.obj_trajs.clone(), mask_ch], 3),
            Some(c) => Tensor::cat(&[input.obj_trajs.clone(), mask_ch, c], 3),
        };
        let obj_feat = self
            .agent_polyline_encoder
            .forward(&obj_in, &input.obj_mask);
        let map_feat = self
            .map_polyline_encoder
            .forward(&input.map_polylines, &input.map_mask);
        let obj_valid = any_valid(&input.obj_mask);
        let map_valid = any_valid(&input.map_mask);
        let nm = map_feat.dims()[1];

        let mut feats = vec![obj_feat, map_feat];
        let mut poss = vec![input.obj_last_pos.clone(), input.map_center.clone()];
        let mut valids = vec![obj_valid.clone(), map_valid.clone()];
        let sizes: Vec<usize> = extra.iter().map(|s| s.feature.dims()[1]).collect();
        for s in extra {
            feats.push(s.feature);
            poss.push(s.pos);
            valids.push(s.valid);
        }
        let x = Tensor::cat(&feats, 1);
        let pos = Tensor::cat(&poss, 1);
        let valid = BoolTensor::cat(&valids, 1);
        let nb = knn_neighbours(&pos, &valid, self.num_neighbors);
        let pe = sine_embed(&xy(&pos), self.d_model());
        let attend = Attend::Local(&nb, &valid);
        let mut h = x.mask_fill(&valid.not().reshape([b, x.dims()[1], 1]), 0.0);
        for l in &self.self_attn_layers {
            h = l.forward(&h, Some(&pe), &attend);
        }

        let take = |start: usize, len: usize, i: usize| TokenSet {
            feature: h.narrow(1, start, len),
            pos: poss[i].clone(),
            valid: valids[i].clone(),
        };
        let obj = take(0, no, 0);
        let map = take(no, nm, 1);
        let mut start = no + nm;
        let extra = sizes
            .iter()
            .enumerate()
            .map(|(i, &n)| {
                let s = take(start, n, i + 2);
                start += n;
                s
            })
            .collect();
        let d = obj.feature.dims()[2];
        let idx: Vec<i64> = input
            .track_index_to_predict
            .iter()
            .flat_map(|&i| std::iter::repeat_n(i as i64, d))
            .collect();
        let idx = IntTensor::from_vec(idx, [b, 1, d], &obj.feature.device());
        let center_objects_feature = obj.feature.gather(1, &idx).reshape([b, d]);
        EncodedScene {
            obj,
            map,
            extra,
            center_objects_feature,
        }
    }

    pub fn reseed(&mut self, rng: &mut StdRng) {
        for l in &mut self.self_attn_layers {
            for d in [
                &mut l.self_attn.dropout,
                &mut l.dropout,
                &mut l.dropout1,
                &mut l.dropout2,
            ] {
                reseed_dropout(d, rng);
            }
        }
    }
}
