//! Reachable lanes as a planning component (paper, "Input Representation", "Reachable Lane
//! Features and Context Feature", the decoder figure; DESIGN.md section 6): the lane polylines of
//! `features::reachable_lanes` (`[b, N_l, 20, 9]`, agent frame) are encoded by a PointNet `F_L`
//! of the map encoder's form into one token per lane, the lane tokens join the scene encoder's
//! local attention beside the agent and map tokens, and every decoder layer gains a lane
//! cross-attention branch whose output, projected to the decoder width, joins the query fusion.
//!
//! Where each part enters, and the choices the paper leaves open:
//! - `F_L` ([`PolylineEncoder`], the map encoder's type): by default the host model's map
//!   PointNet shape (MTR full: hidden 64, 5 layers, 3 pre-layers) and output at the encoder width.
//! - Token positions (the k-NN of the local attention is by 3-D distance on xyz): the masked mean
//!   of the lane's valid points, z included, relative to the agent (`features::reachable_lanes`
//!   computes it as MTR computes map polyline centers), so a lane token lies where the map
//!   polyline over the same lane points lies and the k-NN treats lanes like map polylines. A lane
//!   token is valid when any of its points is.
//! - Decoder branch, per layer `l`, mirroring MTR's map branch (`reference/mtr.md` 3.4 step 3):
//!   the encoded lane tokens go through `in_proj` (`D_enc -> d -> d`, like `in_proj_map`); the
//!   query content through `query_content_mlps[l]` (`D_dec -> d`) and the static query position
//!   through the shared `query_embed_mlp` (both absent when `d` is the decoder width); one
//!   [`DecoderLayer`] at width `d` (self-attention among the K queries, conditional
//!   cross-attention over all of the agent's lanes with a padding mask, FFN; the query and key
//!   positions enter the content terms on layer 0 only, as in MTR, so the later layers'
//!   `ca_qpos_proj` is unused here too); `out_proj[l]` (`d -> D_dec`). The branch width is the
//!   decoder width. `d` defaults to the map-branch width. The lane tokens' `in_proj` and sine
//!   embedding are recomputed per layer (the branch seam is per layer; cheap next to the layer).
//! - The command filter is a property of the data: with `filter_by_command`, the sample builder
//!   keeps only the lanes of routes matching each agent's *visible* command (after the
//!   teacher-student masking; `SampleConfig::for_components`). Unknown keeps every lane.
//! - A batch without reachable lanes while this component is enabled is a programming error
//!   (the model would silently run without its lanes): `token_sets` panics naming the missing
//!   input and how to compute it. A batch whose agents all have no lane (N_l = 0) gets one
//!   invalid lane token per row (zero features, masked everywhere), so shapes stay non-empty.

use ptr_core::nn::{
    join_path, sine_embed, CrossKeys, Linear, LinearConfig, Mlp, MlpConfig, Module, ParamVisitor,
    ParamVisitorMut, PolylineEncoder, PolylineEncoderConfig,
};
use ptr_core::ops::CmpOp;
use ptr_core::prelude::*;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

use super::seams::{BranchQuery, ComponentInputs, PlanningComponent, TokenSet};
use super::set::{ComponentError, ModelWidths};
use crate::features::reachable_lanes::LANE_FEATURE_DIM;
use crate::layers::{DecoderLayer, DecoderLayerConfig};

/// The shape of a PointNet polyline encoder (MTR's `num_channel_in_mlp_map`,
/// `num_layer_in_mlp_map`, `num_layer_in_pre_mlp_map`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolylineShape {
    pub hidden: usize,
    pub num_layers: usize,
    pub num_pre_layers: usize,
}

fn yes() -> bool {
    true
}

/// Config of the reachable-lanes component; every width left out is the host model's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachableLanesConfig {
    /// `F_L` hidden width (default: the model's map PointNet's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hidden: Option<usize>,
    /// `F_L` layers before its output MLP, pre + post (default: the map PointNet's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub num_layers: Option<usize>,
    /// `F_L` pre-MLP layers (default: the map PointNet's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub num_pre_layers: Option<usize>,
    /// Width of the lane cross-attention (default: the decoder's map-branch width).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_model: Option<usize>,
    /// Heads of the lane cross-attention (default: the decoder's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub num_heads: Option<usize>,
    /// Dropout of the lane decoder layers (default: the decoder's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dropout: Option<f64>,
    /// Keep only the lanes of routes matching each agent's visible command (the paper's
    /// geometric filter; read by the sample builder).
    #[serde(default = "yes")]
    pub filter_by_command: bool,
}

impl Default for ReachableLanesConfig {
    fn default() -> Self {
        ReachableLanesConfig {
            hidden: None,
            num_layers: None,
            num_pre_layers: None,
            d_model: None,
            num_heads: None,
            dropout: None,
            filter_by_command: true,
        }
    }
}

/// The config with every default resolved against the host model.
#[derive(Clone, Debug, PartialEq)]
struct Resolved {
    pointnet: PolylineShape,
    d_model: usize,
    num_heads: usize,
    dropout: f64,
}

impl ReachableLanesConfig {
    fn resolve(&self, w: &ModelWidths) -> Resolved {
        Resolved {
            pointnet: PolylineShape {
                hidden: self.hidden.unwrap_or(w.map_polyline.hidden),
                num_layers: self.num_layers.unwrap_or(w.map_polyline.num_layers),
                num_pre_layers: self.num_pre_layers.unwrap_or(w.map_polyline.num_pre_layers),
            },
            d_model: self.d_model.unwrap_or(w.map_decoder),
            num_heads: self.num_heads.unwrap_or(w.decoder_heads),
            dropout: self.dropout.unwrap_or(w.decoder_dropout),
        }
    }

    pub fn validate(&self, w: &ModelWidths) -> Result<(), ComponentError> {
        let bad = |field: &'static str, msg: String| ComponentError::Config {
            component: "reachable_lanes",
            field,
            msg,
        };
        let r = self.resolve(w);
        let p = r.pointnet;
        if p.hidden == 0 {
            return Err(bad("hidden", "0: the PointNet needs a width".into()));
        }
        if p.num_pre_layers == 0 {
            return Err(bad("num_pre_layers", "0: at least 1".into()));
        }
        if p.num_layers <= p.num_pre_layers {
            return Err(bad(
                "num_layers",
                format!(
                    "{} must exceed num_pre_layers {} (the post-pooling MLP needs a layer)",
                    p.num_layers, p.num_pre_layers
                ),
            ));
        }
        if r.d_model == 0 || !r.d_model.is_multiple_of(4) {
            return Err(bad(
                "d_model",
                format!(
                    "{} must be a positive multiple of 4 (sine embedding)",
                    r.d_model
                ),
            ));
        }
        if r.num_heads == 0 || !r.d_model.is_multiple_of(r.num_heads) {
            return Err(bad(
                "num_heads",
                format!("{} does not divide d_model {}", r.num_heads, r.d_model),
            ));
        }
        if !(0.0..1.0).contains(&r.dropout) {
            return Err(bad("dropout", format!("{} not in [0, 1)", r.dropout)));
        }
        Ok(())
    }

    pub fn init<B: Backend>(
        &self,
        w: &ModelWidths,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> Result<ReachableLanesComponent<B>, ComponentError> {
        self.validate(w)?;
        let r = self.resolve(w);
        let (de, dd, d, layers) = (w.encoder, w.decoder, r.d_model, w.decoder_layers);
        let p = r.pointnet;
        let polyline_encoder =
            PolylineEncoderConfig::new(LANE_FEATURE_DIM, p.hidden, p.num_layers, p.num_pre_layers)
                .with_d_out(de)
                .init(device, rng);
        let in_proj = MlpConfig::new(de, &[d, d])
            .with_norm(false)
            .init(device, rng);
        let layer = DecoderLayerConfig::new(d, r.num_heads, r.dropout);
        let decoder_layers = (0..layers).map(|_| layer.init(device, rng)).collect();
        let (query_content_mlps, query_embed_mlp) = if d != dd {
            (
                (0..layers)
                    .map(|_| LinearConfig::new(dd, d).init(device, rng))
                    .collect(),
                Some(LinearConfig::new(dd, d).init(device, rng)),
            )
        } else {
            (Vec::new(), None)
        };
        let out_proj = (0..layers)
            .map(|_| LinearConfig::new(d, dd).init(device, rng))
            .collect();
        Ok(ReachableLanesComponent {
            polyline_encoder,
            in_proj,
            decoder_layers,
            query_content_mlps,
            query_embed_mlp,
            out_proj,
            encoder_width: de,
            decoder_width: dd,
            config: self.clone(),
        })
    }
}

/// The reachable-lanes component (see the module docs). Parameter paths under its name:
/// `polyline_encoder`, `in_proj`, `decoder_layers.{l}`, `query_content_mlps.{l}`,
/// `query_embed_mlp`, `out_proj.{l}`.
#[derive(Clone, Debug)]
pub struct ReachableLanesComponent<B: Backend> {
    pub polyline_encoder: PolylineEncoder<B>,
    pub in_proj: Mlp<B>,
    pub decoder_layers: Vec<DecoderLayer<B>>,
    pub query_content_mlps: Vec<Linear<B>>,
    pub query_embed_mlp: Option<Linear<B>>,
    pub out_proj: Vec<Linear<B>>,
    /// Width of the lane tokens (the scene encoder's).
    pub encoder_width: usize,
    pub decoder_width: usize,
    pub config: ReachableLanesConfig,
}

impl<B: Backend> Module<B> for ReachableLanesComponent<B> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        let p = |n: &str| join_path(prefix, n);
        self.polyline_encoder.visit(&p("polyline_encoder"), v);
        self.in_proj.visit(&p("in_proj"), v);
        self.decoder_layers.visit(&p("decoder_layers"), v);
        self.query_content_mlps.visit(&p("query_content_mlps"), v);
        self.query_embed_mlp.visit(&p("query_embed_mlp"), v);
        self.out_proj.visit(&p("out_proj"), v);
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        let p = |n: &str| join_path(prefix, n);
        self.polyline_encoder.visit_mut(&p("polyline_encoder"), v);
        self.in_proj.visit_mut(&p("in_proj"), v);
        self.decoder_layers.visit_mut(&p("decoder_layers"), v);
        self.query_content_mlps
            .visit_mut(&p("query_content_mlps"), v);
        self.query_embed_mlp.visit_mut(&p("query_embed_mlp"), v);
        self.out_proj.visit_mut(&p("out_proj"), v);
    }
}

/// `mask [b, n, p]` -> `[b, n]`: any valid point.
fn any_valid<B: Backend>(mask: &BoolTensor<B, 3>) -> BoolTensor<B, 2> {
    let [b, n, _] = mask.dims();
    mask.int()
        .sum_dim(2)
        .cmp_scalar(0, CmpOp::Gt)
        .reshape([b, n])
}

/// The message of a batch without lanes (see the module docs).
pub const MISSING_LANES: &str = "component `reachable_lanes`: the batch has no reachable lanes \
     (ComponentInputs.reachable_lanes / MtrInput.reachable is None); build its samples with \
     SampleConfig::for_components (or SampleConfig.reachable = Some(..))";

impl<B: Backend> PlanningComponent<B> for ReachableLanesComponent<B> {
    fn name(&self) -> &'static str {
        "reachable_lanes"
    }

    fn num_token_sets(&self) -> usize {
        1
    }

    #[track_caller]
    fn token_sets(&self, inputs: &ComponentInputs<'_, B>) -> Vec<TokenSet<B>> {
        let (lanes, mask, center) = inputs.reachable_lanes.expect(MISSING_LANES);
        let [b, nl, _, _] = lanes.dims();
        let (feature, pos, valid) = if nl == 0 {
            let dev = inputs.device;
            (
                Tensor::zeros([b, 1, self.encoder_width], dev),
                Tensor::zeros([b, 1, 3], dev),
                BoolTensor::from_vec(vec![false; b], [b, 1], dev),
            )
        } else {
            (
                self.polyline_encoder.forward(lanes, mask),
                center.clone(),
                any_valid(mask),
            )
        };
        vec![TokenSet {
            feature,
            pos,
            valid,
        }]
    }

    fn branch_width(&self) -> usize {
        self.decoder_width
    }

    fn branch(&self, query: &BranchQuery<'_, B>) -> Option<Tensor<B, 3>> {
        let l = query.layer;
        let lanes = query.tokens.first()?;
        let layer = &self.decoder_layers[l];
        let d = layer.d_model();
        let [b, n, _] = lanes.feature.dims();
        let vmask: BoolTensor<B, 3> = lanes.valid.reshape([b, n, 1]);
        let memory = self.in_proj.forward_masked(&lanes.feature, Some(&vmask));
        let memory_pos = sine_embed(&lanes.pos.narrow(2, 0, 2), d);
        let content = match self.query_content_mlps.get(l) {
            Some(m) => m.forward(query.content),
            None => query.content.clone(),
        };
        let query_pos = match &self.query_embed_mlp {
            Some(m) => m.forward(query.query_pos),
            None => query.query_pos.clone(),
        };
        let pad = lanes.valid.not();
        let out = layer.forward(
            &content,
            &query_pos,
            &sine_embed(query.dynamic_center, d),
            &memory,
            &memory_pos,
            CrossKeys::All(Some(&pad)),
            l == 0,
        );
        Some(self.out_proj[l].forward(&out))
    }

    fn reseed(&mut self, rng: &mut StdRng) {
        for l in &mut self.decoder_layers {
            l.reseed(rng);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::Command;
    use crate::planning::{CenterAgents, ComponentConfig, ComponentsConfig};
    use crate::scenario::ObjectType;
    use ptr_backend_cpu::CpuBackend;
    use rand::{Rng, SeedableRng};

    type B = CpuBackend<f32>;

    fn widths() -> ModelWidths {
        ModelWidths {
            encoder: 16,
            decoder: 32,
            queries: 4,
            decoder_layers: 2,
            decoder_heads: 2,
            decoder_dropout: 0.0,
            map_decoder: 16,
            map_polyline: PolylineShape {
                hidden: 8,
                num_layers: 3,
                num_pre_layers: 1,
            },
            vehicle_command_points: None,
        }
    }

    fn field(c: ReachableLanesConfig) -> &'static str {
        match c.validate(&widths()) {
            Err(ComponentError::Config {
                component: "reachable_lanes",
                field,
                ..
            }) => field,
            other => panic!("{c:?}: {other:?}"),
        }
    }

    #[test]
    fn config_defaults_serde_and_errors_naming_the_field() {
        let d = ReachableLanesConfig::default();
        assert!(d.filter_by_command);
        d.validate(&widths()).unwrap();
        // Defaults resolve to the host model's map PointNet and map-branch widths.
        let r = d.resolve(&widths());
        assert_eq!(
            (r.pointnet, r.d_model, r.num_heads),
            (widths().map_polyline, 16, 2)
        );
        let list = ComponentsConfig(vec![ComponentConfig::ReachableLanes(d.clone())]);
        let json = serde_json::to_string(&list).unwrap();
        assert_eq!(json, r#"[{"reachable_lanes":{"filter_by_command":true}}]"#);
        let back: ComponentsConfig = serde_json::from_str(r#"[{"reachable_lanes":{}}]"#).unwrap();
        assert_eq!(back, list);
        let e = serde_json::from_str::<ComponentsConfig>(r#"[{"reachable_lanes":{"hiden":8}}]"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("hiden"), "{e}");
        let with = |f: fn(&mut ReachableLanesConfig)| {
            let mut c = ReachableLanesConfig::default();
            f(&mut c);
            c
        };
        assert_eq!(field(with(|c| c.hidden = Some(0))), "hidden");
        assert_eq!(
            field(with(|c| c.num_pre_layers = Some(0))),
            "num_pre_layers"
        );
        assert_eq!(field(with(|c| c.num_layers = Some(1))), "num_layers");
        assert_eq!(field(with(|c| c.d_model = Some(6))), "d_model");
        assert_eq!(field(with(|c| c.num_heads = Some(3))), "num_heads");
        assert_eq!(field(with(|c| c.dropout = Some(1.0))), "dropout");
    }

    /// Random lanes `[b, nl, p, 9]` with point masks, and their centers.
    fn lanes(
        b: usize,
        nl: usize,
        p: usize,
        valid: impl Fn(usize, usize, usize) -> bool,
        seed: u64,
    ) -> (Tensor<B, 4>, BoolTensor<B, 3>, Tensor<B, 3>) {
        let mut rng = StdRng::seed_from_u64(seed);
        let dev = Default::default();
        let n = b * nl * p * LANE_FEATURE_DIM;
        let x: Vec<f32> = (0..n).map(|_| rng.random_range(-5.0..5.0)).collect();
        let m: Vec<bool> = (0..b * nl * p)
            .map(|i| valid(i / (nl * p), (i / p) % nl, i % p))
            .collect();
        let c: Vec<f32> = (0..b * nl * 3)
            .map(|_| rng.random_range(-20.0..20.0))
            .collect();
        (
            Tensor::from_vec(x, [b, nl, p, LANE_FEATURE_DIM], &dev),
            BoolTensor::from_vec(m, [b, nl, p], &dev),
            Tensor::from_vec(c, [b, nl, 3], &dev),
        )
    }

    const TYPES: [ObjectType; 2] = [ObjectType::Vehicle, ObjectType::Vehicle];
    const CMDS: [Command; 2] = [Command::Unknown, Command::LeftTurn];
    const IDX: [usize; 2] = [0, 0];

    fn center() -> CenterAgents<'static> {
        CenterAgents {
            types: &TYPES,
            commands: &CMDS,
            agent_index: &IDX,
        }
    }

    fn component() -> ReachableLanesComponent<B> {
        let mut rng = StdRng::seed_from_u64(1);
        ReachableLanesConfig::default()
            .init(&widths(), &Default::default(), &mut rng)
            .unwrap()
    }

    fn token_sets(
        c: &ReachableLanesComponent<B>,
        lanes: Option<(&Tensor<B, 4>, &BoolTensor<B, 3>, &Tensor<B, 3>)>,
    ) -> Vec<TokenSet<B>> {
        let dev = Default::default();
        c.token_sets(&ComponentInputs {
            center: center(),
            num_agents: 1,
            history_steps: 11,
            reachable_lanes: lanes,
            device: &dev,
        })
    }

    /// The branch at `layer` for K = 4 queries with fixed content and positions.
    fn branch(c: &ReachableLanesComponent<B>, tokens: &[TokenSet<B>], layer: usize) -> Vec<f32> {
        let dev = Default::default();
        let mut rng = StdRng::seed_from_u64(2);
        let mut t = |d: usize| {
            let v: Vec<f32> = (0..2 * 4 * d)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            Tensor::<B, 3>::from_vec(v, [2, 4, d], &dev)
        };
        let (content, pos, dynamic) = (t(32), t(32), t(2));
        let out = c
            .branch(&BranchQuery {
                layer,
                content: &content,
                query_pos: &pos,
                dynamic_center: &dynamic.mul_scalar(30.0),
                tokens,
                center: center(),
            })
            .expect("a branch output");
        assert_eq!(out.dims(), [2, 4, 32]);
        out.to_vec_f32()
    }

    #[test]
    fn lane_tokens_and_the_branch_read_only_valid_lanes() {
        let c = component();
        assert_eq!(PlanningComponent::<B>::branch_width(&c), 32);
        let paths: Vec<String> = c.param_shapes().into_iter().map(|(p, _)| p).collect();
        for want in [
            "polyline_encoder.pre_mlps",
            "in_proj",
            "decoder_layers.1.ca_qpos_proj",
            "query_content_mlps.1",
            "query_embed_mlp",
            "out_proj.1",
        ] {
            assert!(
                paths.iter().any(|p| p.starts_with(want)),
                "{want}: {paths:?}"
            );
        }
        // Row 1's lane 2 has no valid point; row 0's lane 1 has two.
        let valid = |b: usize, l: usize, p: usize| !(b == 1 && l == 2) && (l != 1 || p < 2);
        let (x, m, ctr) = lanes(2, 3, 5, valid, 3);
        let sets = token_sets(&c, Some((&x, &m, &ctr)));
        assert_eq!(sets.len(), 1);
        let s = &sets[0];
        assert_eq!(s.feature.dims(), [2, 3, 16]);
        assert_eq!(
            s.pos.to_vec_f32(),
            ctr.to_vec_f32(),
            "positions: the centers"
        );
        assert_eq!(s.valid.to_vec(), vec![true, true, true, true, true, false]);
        let f = s.feature.to_vec_f32();
        assert!(f[5 * 16..].iter().all(|&v| v == 0.0), "invalid lane token");
        // The branch reads row r's valid lanes only: changing row 0's lane 0 changes row 0's
        // output and not row 1's; changing row 1's invalid lane 2 changes nothing.
        let feat = |edit: &dyn Fn(&mut [f32])| {
            let mut v = f.clone();
            edit(&mut v);
            vec![TokenSet {
                feature: Tensor::from_vec(v, [2, 3, 16], &Default::default()),
                ..s.clone()
            }]
        };
        for layer in [0, 1] {
            let base = branch(&c, &sets, layer);
            assert!(base.iter().all(|v| v.is_finite()));
            let (row0, row1) = base.split_at(4 * 32);
            let moved = branch(
                &c,
                &feat(&|v| v[0..16].iter_mut().for_each(|x| *x += 1.0)),
                layer,
            );
            assert!(
                row0.iter()
                    .zip(&moved[..4 * 32])
                    .any(|(a, b)| (a - b).abs() > 1e-4),
                "layer {layer}: row 0 ignores its lane 0"
            );
            assert_eq!(&moved[4 * 32..], row1, "layer {layer}: row 1 sees row 0");
            // The invalid lane's features and position (its key position term is not masked by
            // `in_proj`; only the padding mask keeps it out).
            let mut dead = feat(&|v| v[5 * 16..].iter_mut().for_each(|x| *x = 9.0));
            let mut pos = ctr.to_vec_f32();
            pos[5 * 3..].iter_mut().for_each(|x| *x += 50.0);
            dead[0].pos = Tensor::from_vec(pos, [2, 3, 3], &Default::default());
            let dead = branch(&c, &dead, layer);
            assert!(dead == base, "layer {layer}: an invalid lane is read");
        }
    }

    #[test]
    fn a_batch_whose_agents_have_no_lane_gets_one_invalid_token() {
        let c = component();
        let (x, m, ctr) = lanes(2, 0, 5, |_, _, _| true, 4);
        let s = &token_sets(&c, Some((&x, &m, &ctr)))[0];
        assert_eq!(s.feature.dims(), [2, 1, 16]);
        assert_eq!(s.valid.to_vec(), vec![false, false]);
        assert!(branch(&c, std::slice::from_ref(s), 0)
            .iter()
            .all(|v| v.is_finite()));
    }

    #[test]
    #[should_panic(expected = "the batch has no reachable lanes")]
    fn a_batch_without_lanes_is_an_error_naming_them() {
        token_sets(&component(), None);
    }
}
