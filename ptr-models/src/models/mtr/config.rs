//! MTR's model configuration (`reference/mtr.md` sections 2-3: `CONTEXT_ENCODER` and
//! `MOTION_DECODER` of `mtr+100_percent_data.yaml`), with the paper's full setting and smaller named
//! settings that train on a CPU. Serde struct; `MtrConfig::named("full" | "small" | "tiny")`.
//!
//! Read back from JSON (`MtrConfig::load`: a `--config FILE`, a checkpoint's `config.json`) strictly:
//! every struct denies unknown keys, so a misspelt key is an error naming the file and the key, and
//! every field is required except two a user may leave out on purpose: the whole `loss` block (loss
//! weights are training settings: `forward`, `info` and older checkpoints do without; MTR's weights
//! apply) and `loss.official_cls_sum` (added after the other loss weights; `false`).

use std::path::Path;

use ptr_core::record::{parse_config, RecordError};
use serde::{Deserialize, Serialize};

use crate::layers::DecoderLayerConfig;
use crate::planning::ComponentsConfig;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MtrEncoderConfig {
    /// Per-step agent features without the mask channel (29 for 11 history steps).
    pub num_input_attr_agent: usize,
    pub num_input_attr_map: usize,
    pub num_channel_in_mlp_agent: usize,
    pub num_layer_in_mlp_agent: usize,
    pub num_channel_in_mlp_map: usize,
    pub num_layer_in_mlp_map: usize,
    pub num_layer_in_pre_mlp_map: usize,
    pub d_model: usize,
    pub num_attn_layers: usize,
    pub num_attn_head: usize,
    pub dropout: f64,
    pub num_of_attn_neighbors: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MtrDecoderConfig {
    pub d_model: usize,
    pub map_d_model: usize,
    pub num_decoder_layers: usize,
    pub num_attn_head: usize,
    pub dropout: f64,
    pub num_future_frames: usize,
    pub num_motion_modes: usize,
    pub num_base_map_polylines: usize,
    pub num_waypoint_map_polylines: usize,
    /// The base map set is the polylines nearest to this point (agent frame, m).
    pub center_offset_of_map: [f32; 2],
    pub nms_dist_thresh: f64,
    /// Intention points per type (64).
    pub num_intention_points: usize,
}

/// Loss weights (`LOSS_WEIGHTS`: cls 1.0, reg 1.0, vel 0.5) and how the classification term is
/// reduced over center agents.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MtrLossConfig {
    pub cls: f64,
    pub reg: f64,
    pub vel: f64,
    /// `true`: MTR's code (the cls loss summed over the center agents of the batch). `false`
    /// (default): averaged like the regression terms, so the balance does not depend on the
    /// batch size. See `loss::mtr`.
    #[serde(default)]
    pub official_cls_sum: bool,
    /// Weight of the dense future prediction loss (implicit 1.0 in MTR).
    pub dense: f64,
}

impl Default for MtrLossConfig {
    fn default() -> Self {
        MtrLossConfig {
            cls: 1.0,
            reg: 1.0,
            vel: 0.5,
            official_cls_sum: false,
            dense: 1.0,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MtrConfig {
    pub name: String,
    pub encoder: MtrEncoderConfig,
    pub decoder: MtrDecoderConfig,
    #[serde(default)]
    pub loss: MtrLossConfig,
    /// Planning components (`crate::planning`), in order; absent or empty: the base MTR.
    #[serde(default, skip_serializing_if = "ComponentsConfig::is_empty")]
    pub components: ComponentsConfig,
}

impl MtrConfig {
    /// The paper's setting (`mtr+100_percent_data.yaml`): about 65.8 M parameters.
    pub fn full() -> Self {
        MtrConfig {
            name: "full".into(),
            encoder: MtrEncoderConfig {
                num_input_attr_agent: 29,
                num_input_attr_map: 9,
                num_channel_in_mlp_agent: 256,
                num_layer_in_mlp_agent: 3,
                num_channel_in_mlp_map: 64,
                num_layer_in_mlp_map: 5,
                num_layer_in_pre_mlp_map: 3,
                d_model: 256,
                num_attn_layers: 6,
                num_attn_head: 8,
                dropout: 0.1,
                num_of_attn_neighbors: 16,
            },
            decoder: MtrDecoderConfig {
                d_model: 512,
                map_d_model: 256,
                num_decoder_layers: 6,
                num_attn_head: 8,
                dropout: 0.1,
                num_future_frames: 80,
                num_motion_modes: 6,
                num_base_map_polylines: 256,
                num_waypoint_map_polylines: 128,
                center_offset_of_map: [30.0, 0.0],
                nms_dist_thresh: 2.5,
                num_intention_points: 64,
            },
            loss: MtrLossConfig::default(),
            components: ComponentsConfig::default(),
        }
    }

    /// A CPU setting (1.81 M parameters): d 64 / 128, 2 + 2 layers, 4 heads, k = 16,
    /// 64 + 32 collected polylines, no dropout.
    pub fn small() -> Self {
        let mut c = Self::full();
        c.name = "small".into();
        c.encoder.num_channel_in_mlp_agent = 64;
        c.encoder.num_channel_in_mlp_map = 32;
        c.encoder.d_model = 64;
        c.encoder.num_attn_layers = 2;
        c.encoder.num_attn_head = 4;
        c.encoder.dropout = 0.0;
        c.decoder.d_model = 128;
        c.decoder.map_d_model = 64;
        c.decoder.num_decoder_layers = 2;
        c.decoder.num_attn_head = 4;
        c.decoder.dropout = 0.0;
        c.decoder.num_base_map_polylines = 64;
        c.decoder.num_waypoint_map_polylines = 32;
        c
    }

    /// A test setting (a few hundred thousand parameters at most): d 16 / 32, 1 + 2 layers, 2 heads,
    /// k = 8, 16 + 8 collected polylines, 16 intention points.
    pub fn tiny() -> Self {
        let mut c = Self::full();
        c.name = "tiny".into();
        c.encoder.num_channel_in_mlp_agent = 16;
        c.encoder.num_channel_in_mlp_map = 16;
        c.encoder.num_layer_in_mlp_map = 3;
        c.encoder.num_layer_in_pre_mlp_map = 1;
        c.encoder.d_model = 16;
        c.encoder.num_attn_layers = 1;
        c.encoder.num_attn_head = 2;
        c.encoder.dropout = 0.0;
        c.encoder.num_of_attn_neighbors = 8;
        c.decoder.d_model = 32;
        c.decoder.map_d_model = 16;
        c.decoder.num_decoder_layers = 2;
        c.decoder.num_attn_head = 2;
        c.decoder.dropout = 0.0;
        c.decoder.num_base_map_polylines = 16;
        c.decoder.num_waypoint_map_polylines = 8;
        c.decoder.num_intention_points = 16;
        c
    }

    /// The configuration of the official MTR oracle (`shared/data/mtr/README.md` section 2): the
    /// yaml's `full` with the nine MODEL fields changed (encoder d 64, agent/map PointNet 64/32,
    /// 2 + 2 layers, 4 heads, decoder d 128 / map 64). Everything else, dropout 0.1 and the
    /// 256 + 128 collected polylines included, is the yaml's; 1,805,714 parameters. Loads
    /// `mtr_small_seed0.safetensors` and official checkpoints of that shape.
    pub fn official_small() -> Self {
        let mut c = Self::full();
        c.name = "official-small".into();
        c.encoder.num_channel_in_mlp_agent = 64;
        c.encoder.num_channel_in_mlp_map = 32;
        c.encoder.d_model = 64;
        c.encoder.num_attn_layers = 2;
        c.encoder.num_attn_head = 4;
        c.decoder.d_model = 128;
        c.decoder.map_d_model = 64;
        c.decoder.num_decoder_layers = 2;
        c.decoder.num_attn_head = 4;
        c.loss.official_cls_sum = true;
        c
    }

    /// A config read from a JSON file (strict, see the module doc, and checked: `check`).
    pub fn load(path: &Path) -> Result<Self, RecordError> {
        let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// A config from JSON text (strict, and checked: `check`); `source` names the text in errors.
    pub fn parse(text: &str, source: &Path) -> Result<Self, RecordError> {
        let c: MtrConfig = parse_config(text, source)?;
        c.check().map_err(|e| RecordError::Config {
            path: source.to_path_buf(),
            key: e.key,
            msg: format!("{}: {}", e.value, e.why),
        })?;
        Ok(c)
    }

    /// The named setting `s` (`named`), or else the JSON file at path `s` (`load`).
    pub fn named_or_file(s: &str) -> Result<Self, RecordError> {
        match Self::named(s) {
            Some(c) => Ok(c),
            None => Self::load(Path::new(s)),
        }
    }

    /// `full`, `official-small`, `small` or `tiny`.
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "full" => Some(Self::full()),
            "official-small" => Some(Self::official_small()),
            "small" => Some(Self::small()),
            "tiny" => Some(Self::tiny()),
            _ => None,
        }
    }

    pub(crate) fn agent_layer(&self) -> DecoderLayerConfig {
        DecoderLayerConfig::new(
            self.decoder.d_model,
            self.decoder.num_attn_head,
            self.decoder.dropout,
        )
    }

    pub(crate) fn map_layer(&self) -> DecoderLayerConfig {
        DecoderLayerConfig::new(
            self.decoder.map_d_model,
            self.decoder.num_attn_head,
            self.decoder.dropout,
        )
    }

    /// The number of trainable parameters of the base model (components not counted), from the layer shapes alone (no
    /// allocation; equals `Mtr::num_params` of a model built from this config, which a test checks).
    pub fn num_params(&self) -> usize {
        let lin = |i: usize, o: usize| i * o + o;
        // build_mlps: hidden layers Linear(no bias) + BN (2 * c) when normed, the last plain.
        let mlp = |d_in: usize, ch: &[usize], norm: bool| {
            let mut d = d_in;
            let mut n = 0;
            for (i, &c) in ch.iter().enumerate() {
                let last = i + 1 == ch.len();
                n += if norm && !last {
                    d * c + 2 * c
                } else {
                    lin(d, c)
                };
                d = c;
            }
            n
        };
        let pointnet = |d_in: usize, h: usize, layers: usize, pre: usize, out: usize| {
            let mut n = 0;
            let mut d = d_in;
            for _ in 0..pre {
                n += d * h + 2 * h;
                d = h;
            }
            d = 2 * h;
            for _ in pre..layers {
                n += d * h + 2 * h;
                d = h;
            }
            n + lin(h, h) + lin(h, out)
        };
        let e = &self.encoder;
        let de = e.d_model;
        let enc = pointnet(
            e.num_input_attr_agent + 1,
            e.num_channel_in_mlp_agent,
            e.num_layer_in_mlp_agent,
            1,
            de,
        ) + pointnet(
            e.num_input_attr_map,
            e.num_channel_in_mlp_map,
            e.num_layer_in_mlp_map,
            e.num_layer_in_pre_mlp_map,
            de,
        ) + e.num_attn_layers
            * (3 * de * de + 3 * de + lin(de, de) + lin(de, 4 * de) + lin(4 * de, de) + 4 * de);
        let d = &self.decoder;
        let (dd, dm, nl, t) = (
            d.d_model,
            d.map_d_model,
            d.num_decoder_layers,
            d.num_future_frames,
        );
        let in_proj = 2 * mlp(de, &[dd, dd], false) + mlp(de, &[dm, dm], false);
        let dense = mlp(2, &[dd, dd, dd], false)
            + mlp(2 * dd, &[dd, dd, t * 7], true)
            + mlp(4 * t, &[dd, dd, dd], false)
            + mlp(2 * dd, &[dd, dd, dd], false);
        let intention = mlp(dd, &[dd, dd], true);
        let layers = nl * (self.agent_layer().num_params() + self.map_layer().num_params());
        let map_q = if dm != dd { (nl + 1) * lin(dd, dm) } else { 0 };
        let fusion = nl * mlp(2 * dd + dm, &[dd, dd], true);
        let heads = nl * (mlp(dd, &[dd, dd, t * 7], true) + mlp(dd, &[dd, dd, 1], true));
        enc + in_proj + dense + intention + layers + map_q + fusion + heads
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};

    /// Writes `v` to a fresh file and loads it as an `MtrConfig`.
    fn load_value(name: &str, v: &Value) -> Result<MtrConfig, RecordError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, v.to_string()).unwrap();
        MtrConfig::load(&path)
    }

    /// The error of loading `v`, which must name the file and `key`.
    fn key_error(name: &str, v: &Value, key: &str) -> String {
        let e = load_value(name, v).expect_err("a bad config must not load");
        let msg = e.to_string();
        assert!(matches!(e, RecordError::Config { .. }), "{msg}");
        assert!(msg.contains(name) && msg.contains(key), "{msg}");
        msg
    }

    #[test]
    fn every_named_config_round_trips_through_a_file() {
        for name in ["full", "official-small", "small", "tiny"] {
            let c = MtrConfig::named(name).unwrap();
            let back = load_value(&format!("{name}.json"), &serde_json::to_value(&c).unwrap());
            assert_eq!(back.unwrap(), c, "{name}");
        }
    }

    #[test]
    fn misspelt_key_is_an_error_naming_file_and_key() {
        // An extra key beside all the right ones (a rename would also miss a required field).
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["encoder"]["num_atn_head"] = json!(2);
        key_error("typo.json", &v, "`encoder.num_atn_head`: unknown field");
        // A misspelt optional key is caught too (it would otherwise silently default).
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["loss"]["oficial_cls_sum"] = json!(true);
        key_error("typo_optional.json", &v, "unknown field `oficial_cls_sum`");
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["losses"] = json!({});
        key_error("typo_top.json", &v, "unknown field `losses`");
    }

    #[test]
    fn wrong_type_names_the_key_path() {
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["decoder"]["num_motion_modes"] = json!("6");
        let msg = key_error("type.json", &v, "decoder.num_motion_modes");
        assert!(msg.contains("invalid type"), "{msg}");
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["decoder"]["center_offset_of_map"] = json!([30.0]);
        key_error("type2.json", &v, "decoder.center_offset_of_map");
    }

    #[test]
    fn missing_required_field_is_an_error() {
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["encoder"].as_object_mut().unwrap().remove("d_model");
        let msg = key_error("missing.json", &v, "encoder");
        assert!(msg.contains("missing field `d_model`"), "{msg}");
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["loss"].as_object_mut().unwrap().remove("cls");
        key_error("missing_cls.json", &v, "missing field `cls`");
    }

    #[test]
    fn loss_block_and_official_cls_sum_may_be_left_out() {
        let mut v = serde_json::to_value(MtrConfig::official_small()).unwrap();
        v.as_object_mut().unwrap().remove("loss");
        let c = load_value("no_loss.json", &v).unwrap();
        assert_eq!(c.loss, MtrLossConfig::default());
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["loss"]
            .as_object_mut()
            .unwrap()
            .remove("official_cls_sum");
        assert!(!load_value("no_sum.json", &v).unwrap().loss.official_cls_sum);
    }

    #[test]
    fn named_or_file() {
        assert_eq!(MtrConfig::named_or_file("tiny").unwrap(), MtrConfig::tiny());
        let e = MtrConfig::named_or_file("/nonexistent/cfg.json").unwrap_err();
        assert!(e.to_string().contains("/nonexistent/cfg.json"), "{e}");
    }
}
