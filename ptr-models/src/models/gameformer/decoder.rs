//! GameFormer's level-k decoder (`reference/gameformer_dipp.md` sections 4.2-4.3; fixture README
//! sections 4.3 and 8).
//!
//! - Level 0 (`initial_stage`): agent i's query per mode is its own actor token in its own context,
//!   `encodings[:, i, i]`, plus a mode embedding and an agent embedding; a CrossTransformer over
//!   agent i's 111 encoder tokens and a GMM head give the level-0 trajectories and scores.
//! - Level k >= 1 (`interaction_stage.{k-1}`): the shared FutureEncoder embeds every agent's
//!   level-(k-1) modes, their softmax-weighted mean over modes (a mean: divided by M) passes a
//!   SelfTransformer over the agents, and agent i's query `content^{k-1}_i + future_i` attends to
//!   [the agents' interaction tokens (its own masked) | its encoder tokens].
//!
//! The per-agent decoders share weights and are independent, so the agents run as one batch
//! `B * N`; the FutureEncoder, pooling and SelfTransformer do not depend on the decoded agent and
//! run once per level (README 4.3 says the official per-agent recomputation is bit-identical).
//! The agent's current (x, y) is added to the means after each GMM head (with `kinematic_anchor`,
//! the lite: its constant-velocity rollout `x + v (s + 1) dt`); log-sigmas are not offset.
//!
//! Planning components (`planning.rs`, the component layer's seams): the level-0 query's mode and
//! agent embeddings are the base content of `init_queries` (the command component adds the
//! agent's command embedding `e_c` to all M of its mode queries), its own actor token passes
//! `center_feature`, and each GMM head emits the components' extra channels after the 4 of each
//! step ([`Level::extra`]). With no component the expressions are the official ones.

use ptr_core::nn::{Embedding, EmbeddingConfig, Linear, LinearConfig};
use ptr_core::prelude::*;
use rand::rngs::StdRng;

use super::blocks::{CrossTransformer, FutureEncoder, GmmPredictor, SelfTransformer, Widths};
use super::config::GameFormerConfig;
use super::encoder::Encoded;
use super::planning::DecodedAgents;
use crate::planning::{BranchQuery, Components, PlanningComponent, QueryInit};

/// Seconds between future steps (the official 10 Hz).
const FUTURE_DT: f32 = 0.1;

#[derive(Clone, Debug)]
pub struct InitialDecoder<B: Backend> {
    pub multi_modal_query_embedding: Embedding<B>,
    pub agent_query_embedding: Embedding<B>,
    pub query_encoder: CrossTransformer<B>,
    pub predictor: GmmPredictor<B>,
}

ptr_core::impl_module!(InitialDecoder {
    multi_modal_query_embedding,
    agent_query_embedding,
    query_encoder,
    predictor
});

#[derive(Clone, Debug)]
pub struct InteractionDecoder<B: Backend> {
    pub interaction_encoder: SelfTransformer<B>,
    pub query_encoder: CrossTransformer<B>,
    pub decoder: GmmPredictor<B>,
}

ptr_core::impl_module!(InteractionDecoder {
    interaction_encoder,
    query_encoder,
    decoder
});

/// One decoding level's outputs (README 4.3's `dec.level{k}.*`).
#[derive(Clone, Debug)]
pub struct Level<B: Backend> {
    /// `[B, N, M, T, 4]`: mu_x, mu_y (ego frame, the current position or its rollout included), log_sig_x, log_sig_y.
    pub interactions: Tensor<B, 5>,
    /// The planning components' extra head channels `[B, N, M, T, e]` (None: e = 0).
    pub extra: Option<Tensor<B, 5>>,
    /// Mode logits `[B, N, M]`.
    pub scores: Tensor<B, 3>,
    /// CrossTransformer output `[B, N, M, d]`.
    pub content: Tensor<B, 4>,
    /// Level 0: the query `[B, N, M, d]`.
    pub query: Option<Tensor<B, 4>>,
    /// Levels >= 1: FutureEncoder output on the previous level `[B, N, M, d]`.
    pub future_encoding: Option<Tensor<B, 4>>,
    /// Levels >= 1: score-weighted mean over modes `[B, N, d]`.
    pub futures_pooled: Option<Tensor<B, 3>>,
    /// Levels >= 1: SelfTransformer output `[B, N, d]`.
    pub interaction: Option<Tensor<B, 3>>,
}

#[derive(Clone, Debug)]
pub struct GameFormerDecoder<B: Backend> {
    pub initial_stage: InitialDecoder<B>,
    pub interaction_stage: Vec<InteractionDecoder<B>>,
    /// Shared by every interaction level (the official file stores it once per level, tied).
    pub future_encoder: FutureEncoder<B>,
    pub future_len: usize,
    /// Extra head channels per step (the planning components').
    pub extra_channels: usize,
    /// Per level, the projection of the components' decoder branch (the reachable-lane
    /// cross-attention) to `d`, added to the ego's queries (empty: no branch).
    pub branch_proj: Vec<Linear<B>>,
    /// The means are offsets from the constant-velocity rollout (`GameFormerConfig::kinematic_anchor`).
    pub kinematic_anchor: bool,
}

ptr_core::impl_module!(GameFormerDecoder {
    initial_stage,
    interaction_stage,
    future_encoder,
    branch_proj
});

impl<B: Backend> GameFormerDecoder<B> {
    pub fn new(cfg: &GameFormerConfig, extra: usize, device: &B::Device, rng: &mut StdRng) -> Self {
        let w = Widths {
            d: cfg.d_model,
            heads: cfg.n_heads,
            ffn: cfg.d_ffn,
            dropout: cfg.dropout,
            query_residual: cfg.query_residual,
        };
        let future_encoder = FutureEncoder::new(cfg.d_model, device, rng);
        GameFormerDecoder {
            initial_stage: InitialDecoder {
                multi_modal_query_embedding: EmbeddingConfig::new(cfg.modes, cfg.d_model)
                    .init(device, rng),
                agent_query_embedding: EmbeddingConfig::new(cfg.agents(), cfg.d_model)
                    .init(device, rng),
                query_encoder: CrossTransformer::new(w, device, rng),
                predictor: GmmPredictor::new(w, cfg.future_len, extra, device, rng),
            },
            interaction_stage: (0..cfg.levels)
                .map(|_| InteractionDecoder {
                    interaction_encoder: SelfTransformer::new(w, device, rng),
                    query_encoder: CrossTransformer::new(w, device, rng),
                    decoder: GmmPredictor::new(w, cfg.future_len, extra, device, rng),
                })
                .collect(),
            future_encoder,
            future_len: cfg.future_len,
            extra_channels: extra,
            branch_proj: Vec::new(),
            kinematic_anchor: cfg.kinematic_anchor,
        }
    }

    /// One `width -> d` projection per level for a components' branch of `width` (0: none).
    pub fn add_branch_projections(
        &mut self,
        width: usize,
        cfg: &GameFormerConfig,
        device: &B::Device,
        rng: &mut StdRng,
    ) {
        if width > 0 {
            self.branch_proj = (0..=cfg.levels)
                .map(|_| LinearConfig::new(width, cfg.d_model).init(device, rng))
                .collect();
        }
    }

    /// The components' branch at `level` for the ego's queries `q [B, N, M, d]` (row 0 of each
    /// sample) around `center [B, M, 2]` (the previous level's ego endpoints; 0 at level 0),
    /// projected and placed on the ego rows `[B, N, M, d]`; None without a branch.
    fn branch(
        &self,
        level: usize,
        q: &Tensor<B, 4>,
        center: &Tensor<B, 3>,
        enc: &Encoded<B>,
        components: &Components<B>,
        egos: &DecodedAgents,
    ) -> Option<Tensor<B, 4>> {
        let proj = self.branch_proj.get(level)?;
        let [b, n, m, d] = q.dims();
        let ego: Tensor<B, 3> = q.narrow(1, 0, 1).reshape([b, m, d]);
        let out = components.branch(&BranchQuery {
            layer: level,
            content: &ego,
            query_pos: &ego.zeros_like(),
            dynamic_center: center,
            tokens: &enc.component_tokens,
            center: egos.center(),
        })?;
        let p: Tensor<B, 4> = proj.forward(&out).reshape([b, 1, m, d]);
        Some(Tensor::cat(
            &[p, Tensor::zeros([b, n - 1, m, d], &q.device())],
            1,
        ))
    }

    /// The GMM head's `[B*N, M, T*(4+e)]` as `[B, N, M, T, 4]` with the current (x, y) (or its
    /// constant-velocity rollout) added to mu, and the extra channels `[B, N, M, T, e]`.
    fn trajectories(
        &self,
        raw: Tensor<B, 3>,
        current: &Tensor<B, 3>,
    ) -> (Tensor<B, 5>, Option<Tensor<B, 5>>) {
        let [b, n, _] = current.dims();
        let m = raw.dims()[1];
        let (t, e) = (self.future_len, self.extra_channels);
        let xy: Tensor<B, 5> = current.narrow(2, 0, 2).reshape([b, n, 1, 1, 2]);
        let xy = if self.kinematic_anchor {
            // x + v (s + 1) dt at each future step s (10 Hz).
            let v: Tensor<B, 5> = current.narrow(2, 3, 2).reshape([b, n, 1, 1, 2]);
            let dts = (1..=t).map(|s| s as f32 * FUTURE_DT).collect();
            let steps: Tensor<B, 5> = Tensor::from_vec(dts, [1, 1, 1, t, 1], &current.device());
            xy + v.mul(&steps)
        } else {
            xy
        };
        let offset: Tensor<B, 5> = Tensor::cat(&[xy.clone(), xy.zeros_like()], 4);
        if e == 0 {
            return (raw.reshape([b, n, m, t, 4]) + offset, None);
        }
        let all: Tensor<B, 5> = raw.reshape([b, n, m, t, 4 + e]);
        (all.narrow(4, 0, 4) + offset, Some(all.narrow(4, 4, e)))
    }

    /// Every level, 0..=levels (GameFormer: no component).
    pub fn forward(&self, enc: &Encoded<B>) -> Vec<Level<B>> {
        self.forward_with(enc, &Components::default(), None)
    }

    /// Every level with the planning components; `decoded` names the `B * N` decoded agents (row
    /// `b * N + i`: agent i of sample b), needed when `components` is not empty.
    pub fn forward_with(
        &self,
        enc: &Encoded<B>,
        components: &Components<B>,
        decoded: Option<&DecodedAgents>,
    ) -> Vec<Level<B>> {
        let egos = decoded.map(DecodedAgents::egos);
        let [b, n, k, d] = enc.encodings.dims();
        let device = enc.encodings.device();
        let cur = enc.current.narrow(1, 0, n);
        let kv: Tensor<B, 3> = enc.encodings.reshape([b * n, k, d]);
        let kv_mask: BoolTensor<B, 2> = enc.masks.reshape([b * n, k]);
        let actor_mask: BoolTensor<B, 2> = enc.actor_mask.slice(&[0..b, 0..n]);

        // Level 0.
        let init = &self.initial_stage;
        let m = init.multi_modal_query_embedding.weight.dims()[0];
        let diag_idx =
            IntTensor::from_vec((0..n).map(|i| (i * k + i) as i64).collect(), [n], &device);
        let mut own: Tensor<B, 3> = enc
            .encodings
            .reshape([b, n * k, d])
            .index_select(1, &diag_idx);
        let modes: Tensor<B, 4> = init
            .multi_modal_query_embedding
            .weight
            .val()
            .reshape([1, 1, m, d]);
        let agents: Tensor<B, 4> = init
            .agent_query_embedding
            .weight
            .val()
            .narrow(0, 0, n)
            .reshape([1, n, 1, d]);
        let mut embedded: Tensor<B, 4> = modes + agents;
        if let (false, Some(a)) = (components.is_empty(), decoded) {
            let c = &a.center();
            let f = components.center_feature(own.reshape([b * n, d]), c);
            own = f.reshape([b, n, d]);
            let content: Tensor<B, 3> = embedded.expand([b, n, m, d]).reshape([b * n, m, d]);
            let anchors = Tensor::zeros([b * n, m, 2], &device);
            let init = components.init_queries(QueryInit { content, anchors }, c);
            embedded = init.content.reshape([b, n, m, d]);
        }
        let mut query = own.reshape([b, n, 1, d]) + embedded;
        if let Some(e) = &egos {
            let zero = Tensor::zeros([b, m, 2], &device);
            if let Some(x) = self.branch(0, &query, &zero, enc, components, e) {
                query = query.add(&x);
            }
        }
        let content = init
            .query_encoder
            .forward(&query.reshape([b * n, m, d]), &kv, &kv_mask);
        let (raw, scores) = init.predictor.forward(&content);
        let (interactions, extra) = self.trajectories(raw, &cur);
        let mut levels = vec![Level {
            interactions,
            extra,
            scores: scores.reshape([b, n, m]),
            content: content.reshape([b, n, m, d]),
            query: Some(query),
            future_encoding: None,
            futures_pooled: None,
            interaction: None,
        }];

        // An agent does not attend to its own level-(k-1) future: token i of agent i's context.
        let eye = BoolTensor::from_vec(
            (0..n * n).map(|j| j / n == j % n).collect(),
            [1, n, n],
            &device,
        );
        let inter_mask: BoolTensor<B, 3> = actor_mask
            .reshape([b, 1, n])
            .expand([b, n, n])
            .or(&eye.expand([b, n, n]));
        let mask = BoolTensor::cat(&[inter_mask, enc.masks.clone()], 2).reshape([b * n, n + k]);

        for (level, stage) in self.interaction_stage.iter().enumerate() {
            let prev = levels.last().expect("level 0 exists");
            let fut = self
                .future_encoder
                .forward(&prev.interactions.narrow(4, 0, 2), &cur);
            let p: Tensor<B, 4> = prev.scores.softmax(2).reshape([b, n, m, 1]);
            let pooled: Tensor<B, 3> = fut.mul(&p).mean_dim(2).reshape([b, n, d]);
            let interaction = stage.interaction_encoder.forward(&pooled, &actor_mask);
            let ctx = Tensor::cat(
                &[
                    interaction.reshape([b, 1, n, d]).expand([b, n, n, d]),
                    enc.encodings.clone(),
                ],
                2,
            )
            .reshape([b * n, n + k, d]);
            let mut q = prev.content.add(&fut);
            if let Some(e) = &egos {
                let t = self.future_len;
                let end: Tensor<B, 3> = prev
                    .interactions
                    .narrow(1, 0, 1)
                    .narrow(3, t - 1, 1)
                    .narrow(4, 0, 2)
                    .reshape([b, m, 2])
                    .detach();
                if let Some(x) = self.branch(level + 1, &q, &end, enc, components, e) {
                    q = q.add(&x);
                }
            }
            let q = q.reshape([b * n, m, d]);
            let content = stage.query_encoder.forward(&q, &ctx, &mask);
            let (raw, scores) = stage.decoder.forward(&content);
            let (interactions, extra) = self.trajectories(raw, &cur);
            levels.push(Level {
                interactions,
                extra,
                scores: scores.reshape([b, n, m]),
                content: content.reshape([b, n, m, d]),
                query: None,
                future_encoding: Some(fut),
                futures_pooled: Some(pooled),
                interaction: Some(interaction),
            });
        }
        levels
    }
}
