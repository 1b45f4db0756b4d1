//! MTR's motion decoder (`reference/mtr.md` section 3, `mtr_decoder.py`):
//! input projections (3.1), dense future prediction for every agent (3.2), 64 intention queries
//! (3.3) and the decoder layers (3.4): agent branch, dynamic map collection, map branch, the
//! planning components' branch (when any), fusion MLP, per-layer GMM regression and score heads
//! (with the components' extra channels after the 7 GMM ones); the next layer's dynamic query
//! center is this layer's predicted endpoint (not detached).
//! Parameter paths are the official state_dict names.

use ptr_core::nn::{sine_embed, CrossKeys, Linear, LinearConfig, Mlp, MlpConfig};
use ptr_core::prelude::*;
use rand::rngs::StdRng;

use super::config::MtrConfig;
use super::encoder::{xy, EncodedScene};
use super::hooks::{center_agents, MtrHooks};
use super::input::MtrInput;
use crate::layers::{base_map_indices, collect_map_indices, merge_map_indices, DecoderLayer};
use crate::planning::{BranchQuery, QueryInit};

/// One decoder layer's predictions.
#[derive(Clone, Debug)]
pub struct LayerPrediction<B: Backend> {
    /// `[b, k]` logits.
    pub scores: Tensor<B, 2>,
    /// `[b, k, f, 7]` `[mu_x, mu_y, log_std_x, log_std_y, rho, vx, vy]` (agent frame).
    pub trajs: Tensor<B, 4>,
    /// `[b, k, f, e]` the planning components' extra head channels (None: e = 0).
    pub extra: Option<Tensor<B, 4>>,
}

/// Everything the decoder predicts.
#[derive(Clone, Debug)]
pub struct MtrOutput<B: Backend> {
    pub layers: Vec<LayerPrediction<B>>,
    /// `[b, no, f, 7]` dense future of every agent (zeros for invalid agents).
    pub dense_trajs: Tensor<B, 4>,
    /// `[b, no]`
    pub obj_valid: BoolTensor<B, 2>,
    /// `[b, k, 2]` the static intention points used (for the positive-mode assignment).
    pub intention_points: Tensor<B, 3>,
}

/// Intermediate tensors of one decoder layer (for parity checks against the official code).
#[derive(Clone, Debug)]
pub struct LayerTrace<B: Backend> {
    /// `[b, k, d]` agent-branch output (`obj_decoder_layers[l]`).
    pub obj_query_feature: Tensor<B, 3>,
    /// `[b, k, map_d]` map-branch output.
    pub map_query_feature: Tensor<B, 3>,
    /// `[b, k, d]` the fusion MLP's output (new query content).
    pub query_content: Tensor<B, 3>,
    /// `[b, k, n_base + n_way]` the collected map indices (`-1` = none), row-major.
    pub map_collected_idxs: Vec<i64>,
}

/// Intermediate tensors of a decoder forward ([`MtrDecoder::forward_traced`]).
#[derive(Clone, Debug)]
pub struct DecoderTrace<B: Backend> {
    /// `[b, k, d]` the static intention query (query position of every layer).
    pub intention_query: Option<Tensor<B, 3>>,
    /// `[b, no, d]` agent features after the dense-future fusion (agent cross-attention memory).
    pub obj_feature_fused: Option<Tensor<B, 3>>,
    pub layers: Vec<LayerTrace<B>>,
}

impl<B: Backend> DecoderTrace<B> {
    pub fn new() -> Self {
        DecoderTrace {
            intention_query: None,
            obj_feature_fused: None,
            layers: Vec::new(),
        }
    }
}

impl<B: Backend> Default for DecoderTrace<B> {
    fn default() -> Self {
        Self::new()
    }
}

#[derive(Clone, Debug)]
pub struct MtrDecoder<B: Backend> {
    pub in_proj_center_obj: Mlp<B>,
    pub in_proj_obj: Mlp<B>,
    pub in_proj_map: Mlp<B>,
    pub obj_decoder_layers: Vec<DecoderLayer<B>>,
    pub map_decoder_layers: Vec<DecoderLayer<B>>,
    /// Per layer `d -> map_d` (absent when `map_d_model == d_model`, as in MTR).
    pub map_query_content_mlps: Vec<Linear<B>>,
    pub map_query_embed_mlps: Option<Linear<B>>,
    pub obj_pos_encoding_layer: Mlp<B>,
    pub dense_future_head: Mlp<B>,
    pub future_traj_mlps: Mlp<B>,
    pub traj_fusion_mlps: Mlp<B>,
    pub intention_query_mlps: Mlp<B>,
    pub query_feature_fusion_layers: Vec<Mlp<B>>,
    pub motion_reg_heads: Vec<Mlp<B>>,
    pub motion_cls_heads: Vec<Mlp<B>>,
    pub config: MtrConfig,
}

ptr_core::impl_module!(MtrDecoder {
    in_proj_center_obj,
    in_proj_obj,
    in_proj_map,
    obj_decoder_layers,
    map_decoder_layers,
    map_query_content_mlps,
    map_query_embed_mlps,
    obj_pos_encoding_layer,
    dense_future_head,
    future_traj_mlps,
    traj_fusion_mlps,
    intention_query_mlps,
    query_feature_fusion_layers,
    motion_reg_heads,
    motion_cls_heads
});

impl<B: Backend> MtrDecoder<B> {
    /// `extra_width`: the components' branch width (fusion input); `head_channels`: their extra
    /// per-step regression channels.
    pub fn init(
        cfg: &MtrConfig,
        extra_width: usize,
        head_channels: usize,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> Self {
        let de = cfg.encoder.d_model;
        let d = &cfg.decoder;
        let (dd, dm, nl, t) = (
            d.d_model,
            d.map_d_model,
            d.num_decoder_layers,
            d.num_future_frames,
        );
        let plain = |i: usize, ch: &[usize], rng: &mut StdRng| {
            MlpConfig::new(i, ch)
                .with_norm(false)
                .init::<B>(device, rng)
        };
        let normed =
            |i: usize, ch: &[usize], rng: &mut StdRng| MlpConfig::new(i, ch).init::<B>(device, rng);
        let in_proj_center_obj = plain(de, &[dd, dd], rng);
        let in_proj_obj = plain(de, &[dd, dd], rng);
        let in_proj_map = plain(de, &[dm, dm], rng);
        let obj_decoder_layers = (0..nl)
            .map(|_| cfg.agent_layer().init(device, rng))
            .collect();
        let map_decoder_layers = (0..nl).map(|_| cfg.map_layer().init(device, rng)).collect();
        let (map_query_content_mlps, map_query_embed_mlps) = if dm != dd {
            (
                (0..nl)
                    .map(|_| LinearConfig::new(dd, dm).init(device, rng))
                    .collect(),
                Some(LinearConfig::new(dd, dm).init(device, rng)),
            )
        } else {
            (Vec::new(), None)
        };
        let obj_pos_encoding_layer = plain(2, &[dd, dd, dd], rng);
        let dense_future_head = normed(2 * dd, &[dd, dd, t * 7], rng);
        let future_traj_mlps = plain(4 * t, &[dd, dd, dd], rng);
        let traj_fusion_mlps = plain(2 * dd, &[dd, dd, dd], rng);
        let intention_query_mlps = normed(dd, &[dd, dd], rng);
        let query_feature_fusion_layers = (0..nl)
            .map(|_| normed(2 * dd + dm + extra_width, &[dd, dd], rng))
            .collect();
        let motion_reg_heads = (0..nl)
            .map(|_| normed(dd, &[dd, dd, t * (7 + head_channels)], rng))
            .collect();
        let motion_cls_heads = (0..nl).map(|_| normed(dd, &[dd, dd, 1], rng)).collect();
        MtrDecoder {
            in_proj_center_obj,
            in_proj_obj,
            in_proj_map,
            obj_decoder_layers,
            map_decoder_layers,
            map_query_content_mlps,
            map_query_embed_mlps,
            obj_pos_encoding_layer,
            dense_future_head,
            future_traj_mlps,
            traj_fusion_mlps,
            intention_query_mlps,
            query_feature_fusion_layers,
            motion_reg_heads,
            motion_cls_heads,
            config: cfg.clone(),
        }
    }

    /// Dense future prediction (3.2): returns `(dense trajs [b, no, f, 7], new agent features)`.
    fn dense_future(
        &self,
        obj_feat: &Tensor<B, 3>,
        obj_pos: &Tensor<B, 3>,
        valid: &BoolTensor<B, 3>,
    ) -> (Tensor<B, 4>, Tensor<B, 3>) {
        let [b, no, _] = obj_feat.dims();
        let t = self.config.decoder.num_future_frames;
        let pos_xy = xy(obj_pos);
        let pos_feat = self
            .obj_pos_encoding_layer
            .forward_masked(&pos_xy, Some(valid));
        let fused = Tensor::cat(&[pos_feat, obj_feat.clone()], 2);
        let raw: Tensor<B, 4> = self
            .dense_future_head
            .forward_masked(&fused, Some(valid))
            .reshape([b, no, t, 7]);
        let offset: Tensor<B, 4> = pos_xy.reshape([b, no, 1, 2]);
        let xy_abs = raw.narrow(3, 0, 2) + offset;
        let dense = Tensor::cat(&[xy_abs.clone(), raw.narrow(3, 2, 5)], 3);
        let v4: BoolTensor<B, 4> = valid.reshape([b, no, 1, 1]);
        let dense = dense.mask_fill(&v4.not(), 0.0);
        let fut_in: Tensor<B, 3> =
            Tensor::cat(&[xy_abs, raw.narrow(3, 5, 2)], 3).reshape([b, no, t * 4]);
        let fut_feat = self.future_traj_mlps.forward_masked(&fut_in, Some(valid));
        let new_feat = self
            .traj_fusion_mlps
            .forward_masked(&Tensor::cat(&[obj_feat.clone(), fut_feat], 2), Some(valid));
        (dense, new_feat)
    }

    pub fn forward<H: MtrHooks<B>>(
        &self,
        input: &MtrInput<B>,
        scene: &EncodedScene<B>,
        default_points: Tensor<B, 3>,
        hooks: &H,
    ) -> MtrOutput<B> {
        self.forward_traced(input, scene, default_points, hooks, None)
    }

    /// [`forward`](Self::forward), also recording intermediate tensors into `trace`.
    pub fn forward_traced<H: MtrHooks<B>>(
        &self,
        input: &MtrInput<B>,
        scene: &EncodedScene<B>,
        default_points: Tensor<B, 3>,
        hooks: &H,
        mut trace: Option<&mut DecoderTrace<B>>,
    ) -> MtrOutput<B> {
        let cfg = &self.config.decoder;
        let (dd, dm, t) = (cfg.d_model, cfg.map_d_model, cfg.num_future_frames);
        let device = scene.center_objects_feature.device();
        let [b, no, _] = scene.obj.feature.dims();
        let nm = scene.map.feature.dims()[1];

        // 3.1 input projections.
        let center = self
            .in_proj_center_obj
            .forward(&scene.center_objects_feature);
        let ov: BoolTensor<B, 3> = scene.obj.valid.reshape([b, no, 1]);
        let mv: BoolTensor<B, 3> = scene.map.valid.reshape([b, nm, 1]);
        let obj_feat = self
            .in_proj_obj
            .forward_masked(&scene.obj.feature, Some(&ov));
        let map_feat = self
            .in_proj_map
            .forward_masked(&scene.map.feature, Some(&mv));

        // 3.2 dense future prediction.
        let (dense_trajs, obj_feat) = self.dense_future(&obj_feat, &scene.obj.pos, &ov);

        // 3.3 intention queries.
        let k = default_points.dims()[1];
        let center_agents = center_agents(input);
        let init = hooks.init_queries(
            QueryInit {
                content: Tensor::zeros([b, k, dd], &device),
                anchors: default_points,
            },
            &center_agents,
        );
        let points = init.anchors;
        let intention_query = self.intention_query_mlps.forward(&sine_embed(&points, dd));
        if let Some(tr) = trace.as_deref_mut() {
            tr.intention_query = Some(intention_query.clone());
            tr.obj_feature_fused = Some(obj_feat.clone());
        }
        let map_query_pos = match &self.map_query_embed_mlps {
            Some(l) => l.forward(&intention_query),
            None => intention_query.clone(),
        };
        let mut query_content = init.content;
        let mut dynamic_center = points.clone();

        // Key positions and padding.
        let obj_pos_embed = sine_embed(&xy(&scene.obj.pos), dd);
        let map_pos_embed = sine_embed(&xy(&scene.map.pos), dm);
        let obj_pad = scene.obj.valid.not();
        let n_base = cfg.num_base_map_polylines;
        let n_way = cfg.num_waypoint_map_polylines;
        let base = base_map_indices(
            &input.map_center_xy_host,
            &input.map_valid_host,
            b,
            nm,
            cfg.center_offset_of_map,
            n_base,
        );
        let mut waypoints: Vec<f32> = dynamic_center.to_vec_f32();
        let mut wp_steps = 1;
        let center_k: Tensor<B, 3> = center.reshape([b, 1, dd]).expand([b, k, dd]);

        let mut layers = Vec::with_capacity(self.obj_decoder_layers.len());
        for (l, (obj_layer, map_layer)) in self
            .obj_decoder_layers
            .iter()
            .zip(&self.map_decoder_layers)
            .enumerate()
        {
            let is_first = l == 0;
            // Agent branch.
            let obj_q = obj_layer.forward(
                &query_content,
                &intention_query,
                &sine_embed(&dynamic_center, dd),
                &obj_feat,
                &obj_pos_embed,
                CrossKeys::All(Some(&obj_pad)),
                is_first,
            );
            // Dynamic map collection and map branch.
            let way = collect_map_indices(
                &input.map_center_xy_host,
                &input.map_valid_host,
                b,
                nm,
                &waypoints,
                k,
                wp_steps,
                n_way,
            );
            let idx = merge_map_indices(&base, &way, b, k, n_base, n_way);
            let idx_t = IntTensor::from_vec(idx.clone(), [b, k, n_base + n_way], &device);
            let map_content = match self.map_query_content_mlps.get(l) {
                Some(m) => m.forward(&query_content),
                None => query_content.clone(),
            };
            let map_q = map_layer.forward(
                &map_content,
                &map_query_pos,
                &sine_embed(&dynamic_center, dm),
                &map_feat,
                &map_pos_embed,
                CrossKeys::Indexed(&idx_t),
                is_first,
            );
            // The components' branch, then fusion.
            let traced = trace.is_some().then(|| (obj_q.clone(), map_q.clone()));
            let mut parts = vec![center_k.clone(), obj_q, map_q];
            if hooks.branch_width() > 0 {
                if let Some(x) = hooks.branch(&BranchQuery {
                    layer: l,
                    content: &query_content,
                    query_pos: &intention_query,
                    dynamic_center: &dynamic_center,
                    tokens: &scene.extra,
                    center: center_agents,
                }) {
                    parts.push(x);
                }
            }
            query_content = self.query_feature_fusion_layers[l].forward(&Tensor::cat(&parts, 2));
            let scores: Tensor<B, 2> = self.motion_cls_heads[l]
                .forward(&query_content)
                .reshape([b, k]);
            let e = hooks.head_channels();
            let reg: Tensor<B, 4> =
                self.motion_reg_heads[l]
                    .forward(&query_content)
                    .reshape([b, k, t, 7 + e]);
            let (trajs, extra) = if e == 0 {
                (reg, None)
            } else {
                (reg.narrow(3, 0, 7), Some(reg.narrow(3, 7, e)))
            };
            if let (Some(tr), Some((o, m))) = (trace.as_deref_mut(), traced) {
                tr.layers.push(LayerTrace {
                    obj_query_feature: o,
                    map_query_feature: m,
                    query_content: query_content.clone(),
                    map_collected_idxs: idx,
                });
            }
            let pred_xy = trajs.narrow(3, 0, 2);
            dynamic_center = pred_xy.narrow(2, t - 1, 1).reshape([b, k, 2]);
            waypoints = pred_xy.to_vec_f32();
            wp_steps = t;
            layers.push(LayerPrediction {
                scores,
                trajs,
                extra,
            });
        }
        MtrOutput {
            layers,
            dense_trajs,
            obj_valid: scene.obj.valid.clone(),
            intention_points: points,
        }
    }

    pub fn reseed(&mut self, rng: &mut StdRng) {
        for l in self
            .obj_decoder_layers
            .iter_mut()
            .chain(self.map_decoder_layers.iter_mut())
        {
            l.reseed(rng);
        }
    }
}
