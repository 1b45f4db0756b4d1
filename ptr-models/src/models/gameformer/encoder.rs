//! GameFormer's scene encoder (`reference/gameformer_dipp.md` section 4.1; fixture README sections
//! 4.2 and 8): a 2-layer LSTM per agent history (one for the ego, one shared by the neighbours)
//! plus a type embedding, a per-point lane encoder (three 3-D lines, the speed limit and six
//! attribute embeddings, a point MLP, then the sine table added after it), a per-point crosswalk
//! MLP, max-pooled segments of 10 points, and one 6-layer post-norm GELU transformer pass per
//! decoded agent over [all actors | that agent's lane segments | its crosswalk segments].
//!
//! The per-agent fusion passes share their weights and are independent, so they run as one batch
//! of `B * N` token sets: the same values as the official loop over agents, up to rounding.
//!
//! `shared_fusion` (GameFormer-lite, DESIGN.md section 6): one pass per sample over [all actors |
//! every agent's lane segments | every agent's crosswalk segments] (`K' = A + N (S_l + S_c)`),
//! whose output every decoded agent reads as its context (the same `[B, N, K', d]` view for each
//! agent; actor i is still token i, so the decoder's own-token query is unchanged). Each agent's
//! map is in the one ego frame, so the agents' token sets join without a transform; tokens of
//! lanes two agents share appear twice. With 2 tokens per polyline (`segment` 50) the pass has
//! 231 tokens where the official 11 passes have 111 each, so attention and FFN cost about a third
//! of the per-agent passes at equal width.
//! Parameter paths are the official `encoder.*` names (`ego_encoder.motion.weight_ih_l0`,
//! `lane_encoder.pointnet.2.weight`, `fusion_encoder.layers.5.linear2.bias`, ...).

use ptr_core::nn::{
    Activation, Attend, Dropout, Embedding, EmbeddingConfig, Encoder, EncoderConfig,
    EncoderLayerConfig, Linear, LinearConfig, Lstm, LstmConfig,
};
use ptr_core::prelude::*;
use rand::rngs::StdRng;

use super::config::GameFormerConfig;
use super::input::GameFormerInput;
use super::planning::DecodedAgents;
use super::seq::{Act, Seq};
use crate::planning::{ComponentInputs, Components, PlanningComponent, TokenSet};

/// LSTM over `(x, y, h, vx, vy, L, W, H)` + `type_emb[type at the last step]`.
#[derive(Clone, Debug)]
pub struct AgentEncoder<B: Backend> {
    pub motion: Lstm<B>,
    pub type_emb: Embedding<B>,
}

ptr_core::impl_module!(AgentEncoder { motion, type_emb });

impl<B: Backend> AgentEncoder<B> {
    fn new(d: usize, device: &B::Device, rng: &mut StdRng) -> Self {
        AgentEncoder {
            motion: LstmConfig::new(8, d).with_num_layers(2).init(device, rng),
            type_emb: EmbeddingConfig::new(4, d)
                .with_padding_idx(0)
                .init(device, rng),
        }
    }

    /// `x [n, t, 9]` -> (top-layer LSTM output `[n, t, d]`, encoding `[n, d]`).
    pub fn forward(&self, x: &Tensor<B, 3>) -> (Tensor<B, 3>, Tensor<B, 2>) {
        let [n, t, _] = x.dims();
        let out = self.motion.forward(&x.narrow(2, 0, 8)).output;
        let d = out.dims()[2];
        let last: Tensor<B, 2> = out.narrow(1, t - 1, 1).reshape([n, d]);
        // `.int()` truncates as PyTorch's cast does; the input check keeps it in 0..4.
        let ty: IntTensor<B, 1> = x.narrow(1, t - 1, 1).narrow(2, 8, 1).reshape([n]).int();
        let emb: Tensor<B, 2> = self.type_emb.forward(&ty);
        (out, last + emb)
    }
}

/// The fixed sine table `pe [1, points, d]` (a buffer: it is never trained), added after the lane
/// point MLP, and the dropout after it.
#[derive(Clone, Debug)]
pub struct PositionalEncoding<B: Backend> {
    pub pe: Buffer<B, 3>,
    pub dropout: Dropout,
}

ptr_core::impl_module!(PositionalEncoding { pe, dropout });

/// `pe[p, 2j] = sin(p d_j)`, `pe[p, 2j + 1] = cos(p d_j)`, `d_j = exp(2j (-ln 10000 / d))`, in
/// f32 as the official table (README section 8; the stored table replaces it on load).
pub fn sine_table(points: usize, d: usize) -> Vec<f32> {
    let step = -(10000.0f64.ln() / d as f64) as f32;
    let mut pe = vec![0f32; points * d];
    for p in 0..points {
        for j in 0..d / 2 {
            let div = ((2 * j) as f32 * step).exp();
            let a = p as f32 * div;
            pe[p * d + 2 * j] = a.sin();
            pe[p * d + 2 * j + 1] = a.cos();
        }
    }
    pe
}

/// Lane points `[.., 16]` -> `[.., d]` (columns: README 4.1).
#[derive(Clone, Debug)]
pub struct LaneEncoder<B: Backend> {
    pub self_line: Linear<B>,
    pub left_line: Linear<B>,
    pub right_line: Linear<B>,
    pub speed_limit: Linear<B>,
    pub self_type: Embedding<B>,
    pub left_type: Embedding<B>,
    pub right_type: Embedding<B>,
    pub traffic_light_type: Embedding<B>,
    pub interpolating: Embedding<B>,
    pub stop_sign: Embedding<B>,
    pub pointnet: Seq<B>,
    pub position_encode: PositionalEncoding<B>,
}

ptr_core::impl_module!(LaneEncoder {
    self_line,
    left_line,
    right_line,
    speed_limit,
    self_type,
    left_type,
    right_type,
    traffic_light_type,
    interpolating,
    stop_sign,
    pointnet,
    position_encode
});

/// The number of rows of each lane attribute embedding, by column 10..15 (README 4.1): lane type,
/// left / right boundary type, traffic light, interpolating, stop sign.
pub const LANE_ATTR_ROWS: [(usize, usize); 6] =
    [(10, 4), (11, 11), (12, 11), (13, 9), (14, 2), (15, 2)];

impl<B: Backend> LaneEncoder<B> {
    fn new(cfg: &GameFormerConfig, device: &B::Device, rng: &mut StdRng) -> Self {
        let d = cfg.d_model;
        let (line, attr) = (d / 2, d / 4);
        let emb = |n: usize, pad: bool, rng: &mut StdRng| {
            let c = EmbeddingConfig::new(n, attr);
            let c = if pad { c.with_padding_idx(0) } else { c };
            c.init(device, rng)
        };
        let pe = Tensor::from_vec(
            sine_table(cfg.map_points, d),
            [1, cfg.map_points, d],
            device,
        );
        LaneEncoder {
            self_line: LinearConfig::new(3, line).init(device, rng),
            left_line: LinearConfig::new(3, line).init(device, rng),
            right_line: LinearConfig::new(3, line).init(device, rng),
            speed_limit: LinearConfig::new(1, attr).init(device, rng),
            self_type: emb(4, true, rng),
            left_type: emb(11, true, rng),
            right_type: emb(11, true, rng),
            traffic_light_type: emb(9, true, rng),
            interpolating: emb(2, false, rng),
            stop_sign: emb(2, false, rng),
            pointnet: Seq::new(
                &[3 * line + 2 * attr, 3 * d / 2, d],
                Act::Relu,
                None,
                device,
                rng,
            ),
            position_encode: PositionalEncoding {
                pe: Buffer::new(pe),
                dropout: Dropout::new(cfg.dropout, rng),
            },
        }
    }

    /// `x [n, points, 16]` -> `[n, points, d]`.
    pub fn forward(&self, x: &Tensor<B, 3>) -> Tensor<B, 3> {
        let col = |c: usize, w: usize| x.narrow(2, c, w);
        let ids = |c: usize| -> IntTensor<B, 2> {
            let [n, p, _] = x.dims();
            col(c, 1).reshape([n, p]).int()
        };
        let attr: Tensor<B, 3> = self.self_type.forward(&ids(10));
        let attr = attr
            + self.left_type.forward::<2, 3>(&ids(11))
            + self.right_type.forward::<2, 3>(&ids(12))
            + self.traffic_light_type.forward::<2, 3>(&ids(13))
            + self.interpolating.forward::<2, 3>(&ids(14))
            + self.stop_sign.forward::<2, 3>(&ids(15));
        let feat = Tensor::cat(
            &[
                self.self_line.forward(&col(0, 3)),
                self.left_line.forward(&col(3, 3)),
                self.right_line.forward(&col(6, 3)),
                self.speed_limit.forward(&col(9, 1)),
                attr,
            ],
            2,
        );
        let y = self.pointnet.forward(&feat) + self.position_encode.pe.get();
        self.position_encode.dropout.forward(&y)
    }
}

/// Crosswalk points `(x, y, h)` -> `[.., d]`: `3 -> d/4 -> d/2 -> d`, ReLU, no positions.
#[derive(Clone, Debug)]
pub struct CrosswalkEncoder<B: Backend> {
    pub point_net: Seq<B>,
}

ptr_core::impl_module!(CrosswalkEncoder { point_net });

/// Max over each run of `seg` consecutive points: `enc [n, polylines, points, d]` and the raw
/// points' x `[n, polylines, points]` -> tokens `[n, polylines * points / seg, d]` (token =
/// polyline * (points / seg) + segment) and the padding mask (`true` when any point of the segment
/// has x == 0, README 4.2).
pub fn segment<B: Backend>(
    enc: &Tensor<B, 4>,
    x: &Tensor<B, 3>,
    seg: usize,
) -> (Tensor<B, 3>, BoolTensor<B, 2>) {
    let [n, l, p, d] = enc.dims();
    let s = p / seg;
    let tokens: Tensor<B, 3> = enc
        .reshape([n * l * s, seg, d])
        .max_dim(1)
        .reshape([n, l * s, d]);
    let mask = x
        .reshape([n * l * s, seg])
        .equal_elem(0.0)
        .float()
        .max_dim(1)
        .reshape([n, l * s])
        .greater_elem(0.5);
    (tokens, mask)
}

/// Everything the encoder computes (README 4.2's `enc.*`; `N` decoded agents, `A = N` actors).
#[derive(Clone, Debug)]
pub struct Encoded<B: Backend> {
    /// `[B, T, d]`.
    pub ego_lstm_out: Tensor<B, 3>,
    /// `[B, A, T, d]`.
    pub actor_lstm_out: Tensor<B, 4>,
    /// `[B, A, d]`.
    pub encoded_actors: Tensor<B, 3>,
    /// `[B, N, lanes, points, d]`.
    pub lane_points: Tensor<B, 5>,
    /// `[B, N, crosswalks, points, d]`.
    pub crosswalk_points: Tensor<B, 5>,
    /// `[B, N, lanes * points / seg, d]`.
    pub lanes_segmented: Tensor<B, 4>,
    pub crosswalks_segmented: Tensor<B, 4>,
    /// Fusion layer 0's output `[B, N, K, d]` (`K = A + lane + crosswalk tokens`).
    pub fusion_layer0_out: Tensor<B, 4>,
    /// `[B, N, K, d]`.
    pub encodings: Tensor<B, 4>,
    /// `[B, N, K]`, `true` = padding (a key no token attends to).
    pub masks: BoolTensor<B, 3>,
    /// `[B, A]`, `true` when the actor's last-step features sum to 0.
    pub actor_mask: BoolTensor<B, 2>,
    /// Every actor's last history step `[B, A, 9]` (the decoder's current states).
    pub current: Tensor<B, 3>,
    /// The planning components' token sets after the fusion pass (the ego's context), in the
    /// components' order; their tokens are the last of `encodings` (empty: none).
    pub component_tokens: Vec<TokenSet<B>>,
}

#[derive(Clone, Debug)]
pub struct GameFormerEncoder<B: Backend> {
    pub agent_encoder: AgentEncoder<B>,
    pub ego_encoder: AgentEncoder<B>,
    pub lane_encoder: LaneEncoder<B>,
    pub crosswalk_encoder: CrosswalkEncoder<B>,
    pub fusion_encoder: Encoder<B>,
    pub segment: usize,
    /// One fusion pass shared by all decoded agents (module docs).
    pub shared_fusion: bool,
}

ptr_core::impl_module!(GameFormerEncoder {
    agent_encoder,
    ego_encoder,
    lane_encoder,
    crosswalk_encoder,
    fusion_encoder
});

impl<B: Backend> GameFormerEncoder<B> {
    pub fn new(cfg: &GameFormerConfig, device: &B::Device, rng: &mut StdRng) -> Self {
        let d = cfg.d_model;
        let layer = EncoderLayerConfig::new(d, cfg.n_heads, cfg.d_ffn)
            .with_activation(Activation::Gelu)
            .with_dropout(cfg.dropout);
        GameFormerEncoder {
            agent_encoder: AgentEncoder::new(d, device, rng),
            ego_encoder: AgentEncoder::new(d, device, rng),
            lane_encoder: LaneEncoder::new(cfg, device, rng),
            crosswalk_encoder: CrosswalkEncoder {
                point_net: Seq::new(&[3, d / 4, d / 2, d], Act::Relu, None, device, rng),
            },
            fusion_encoder: EncoderConfig {
                layer,
                num_layers: cfg.encoder_layers,
            }
            .init(device, rng),
            segment: cfg.segment,
            shared_fusion: cfg.shared_fusion,
        }
    }

    pub fn forward(&self, input: &GameFormerInput<B>) -> Encoded<B> {
        self.forward_with(input, &Components::default(), None)
    }

    /// The encoder with the planning components' token sets (the ego's reachable lanes) joining
    /// the fusion pass after the map tokens: every agent's context in the per-agent passes, the
    /// one shared context in the lite. `agents` is needed when a component has token sets.
    pub fn forward_with(
        &self,
        input: &GameFormerInput<B>,
        components: &Components<B>,
        agents: Option<&DecodedAgents>,
    ) -> Encoded<B> {
        let [b, t, c] = input.ego.dims();
        let nb = input.neighbors.dims()[1];
        let a = nb + 1;
        let (ego_out, ego_enc) = self.ego_encoder.forward(&input.ego);
        let d = ego_enc.dims()[1];
        let (nb_out, nb_enc) = self
            .agent_encoder
            .forward(&input.neighbors.reshape([b * nb, t, c]));
        let actor_lstm_out = Tensor::cat(
            &[ego_out.reshape([b, 1, t, d]), nb_out.reshape([b, nb, t, d])],
            1,
        );
        let encoded_actors =
            Tensor::cat(&[ego_enc.reshape([b, 1, d]), nb_enc.reshape([b, nb, d])], 1);
        let actors = Tensor::cat(
            &[input.ego.reshape([b, 1, t, c]), input.neighbors.clone()],
            1,
        );
        let current: Tensor<B, 3> = actors.narrow(2, t - 1, 1).reshape([b, a, c]);
        let actor_mask = current.sum_dim(2).reshape([b, a]).equal_elem(0.0);

        // Map points, one agent's map per row.
        let [_, n, nl, p, cl] = input.map_lanes.dims();
        let lanes_in: Tensor<B, 3> = input.map_lanes.reshape([b * n * nl, p, cl]);
        let lane_points = self
            .lane_encoder
            .forward(&lanes_in)
            .reshape([b * n, nl, p, d]);
        let [_, _, nc, pc, cc] = input.map_crosswalks.dims();
        let cw_in: Tensor<B, 4> = input.map_crosswalks.reshape([b * n, nc, pc, cc]);
        let cw_points = self.crosswalk_encoder.point_net.forward(&cw_in);
        let lane_x: Tensor<B, 3> = lanes_in.narrow(2, 0, 1).reshape([b * n, nl, p]);
        let cw_x: Tensor<B, 3> = cw_in.narrow(3, 0, 1).reshape([b * n, nc, pc]);
        let (lanes, lanes_mask) = segment(&lane_points, &lane_x, self.segment);
        let (cws, cws_mask) = segment(&cw_points, &cw_x, self.segment);
        let (sl, sc) = (lanes.dims()[1], cws.dims()[1]);

        // One fusion pass per decoded agent, batched over (sample, agent); or one per sample.
        let (tokens, mask, k) = if self.shared_fusion {
            let tokens = Tensor::cat(
                &[
                    encoded_actors.clone(),
                    lanes.reshape([b, n * sl, d]),
                    cws.reshape([b, n * sc, d]),
                ],
                1,
            );
            let mask = BoolTensor::cat(
                &[
                    actor_mask.clone(),
                    lanes_mask.reshape([b, n * sl]),
                    cws_mask.reshape([b, n * sc]),
                ],
                1,
            );
            (tokens, mask, a + n * (sl + sc))
        } else {
            let actors_tok: Tensor<B, 4> =
                encoded_actors.reshape([b, 1, a, d]).expand([b, n, a, d]);
            let tokens = Tensor::cat(
                &[
                    actors_tok.reshape([b * n, a, d]),
                    lanes.clone(),
                    cws.clone(),
                ],
                1,
            );
            let am: BoolTensor<B, 3> = actor_mask.reshape([b, 1, a]).expand([b, n, a]);
            let mask = BoolTensor::cat(&[am.reshape([b * n, a]), lanes_mask, cws_mask], 1);
            (tokens, mask, a + sl + sc)
        };
        // The components' token sets (one row per sample: the ego's) after the map tokens.
        let egos = agents.map(DecodedAgents::egos);
        let sets = match (&egos, components.num_token_sets()) {
            (Some(e), s) if s > 0 => components.token_sets(&ComponentInputs {
                center: e.center(),
                num_agents: a,
                history_steps: t,
                reachable_lanes: input.reachable_lanes.as_ref().map(|(l, m, c)| (l, m, c)),
                device: &input.ego.device(),
            }),
            _ => Vec::new(),
        };
        let (mut tokens, mut mask, mut k) = (tokens, mask, k);
        let mut offsets = Vec::with_capacity(sets.len());
        for set in &sets {
            let nl = set.feature.dims()[1];
            let pad = set.valid.not();
            let (f, m) = if self.shared_fusion {
                (set.feature.clone(), pad)
            } else {
                let f: Tensor<B, 4> = set.feature.reshape([b, 1, nl, d]).expand([b, n, nl, d]);
                let m: BoolTensor<B, 3> = pad.reshape([b, 1, nl]).expand([b, n, nl]);
                (f.reshape([b * n, nl, d]), m.reshape([b * n, nl]))
            };
            tokens = Tensor::cat(&[tokens, f], 1);
            mask = BoolTensor::cat(&[mask, m], 1);
            offsets.push((k, nl));
            k += nl;
        }
        // Every decoded agent's view `[B, N, K, d]` of the pass output.
        let per_agent = |x: Tensor<B, 3>| -> Tensor<B, 4> {
            if self.shared_fusion {
                x.reshape([b, 1, k, d]).expand([b, n, k, d])
            } else {
                x.reshape([b, n, k, d])
            }
        };
        let masks: BoolTensor<B, 3> = if self.shared_fusion {
            mask.reshape([b, 1, k]).expand([b, n, k])
        } else {
            mask.reshape([b, n, k])
        };
        let mut x = tokens;
        let mut layer0 = None;
        for (i, l) in self.fusion_encoder.layers.iter().enumerate() {
            x = l.forward(&x, None, &Attend::Global(Some(&mask)));
            if i == 0 {
                layer0 = Some(x.clone());
            }
        }
        let layer0 = layer0.unwrap_or_else(|| x.clone());
        let component_tokens = sets
            .into_iter()
            .zip(offsets)
            .map(|(set, (o, nl))| {
                let all: Tensor<B, 4> = x.reshape([b, x.dims()[0] / b, k, d]);
                TokenSet {
                    feature: all.narrow(1, 0, 1).narrow(2, o, nl).reshape([b, nl, d]),
                    ..set
                }
            })
            .collect();
        Encoded {
            component_tokens,
            ego_lstm_out: ego_out,
            actor_lstm_out,
            encoded_actors,
            lane_points: lane_points.reshape([b, n, nl, p, d]),
            crosswalk_points: cw_points.reshape([b, n, nc, pc, d]),
            lanes_segmented: lanes.reshape([b, n, sl, d]),
            crosswalks_segmented: cws.reshape([b, n, sc, d]),
            fusion_layer0_out: per_agent(layer0),
            encodings: per_agent(x),
            masks,
            actor_mask,
            current,
        }
    }
}
