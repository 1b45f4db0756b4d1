//! Whether an [`MtrConfig`] describes a model that can be built (issue 20: a config read from a
//! file is input like any other). Checked where a config is read ([`MtrConfig::parse`],
//! [`MtrConfig::load`]) and before a model is built ([`MtrConfig::try_init`]): every width and
//! count positive, heads dividing their widths (`reference/mtr.md` section 3: multi-head
//! attention splits `d_model` into `num_attn_head` heads), dropout in [0, 1), finite geometry,
//! and sizes bounded so that a corrupt number fails here with its key instead of overflowing the
//! parameter count or asking the allocator for terabytes.

use super::MtrConfig;

/// The largest width or count a config may give (2^16): ten times the paper's widest layer.
pub const MAX_WIDTH: usize = 1 << 16;
/// The largest base model a config may describe (2^32 parameters, 16 GiB of f32 weights).
pub const MAX_PARAMS: usize = 1 << 32;

/// A config key and why its value is not allowed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("config key `{key}` = {value}: {why}")]
pub struct ConfigCheckError {
    pub key: String,
    pub value: String,
    pub why: String,
}

fn bad(key: &str, value: impl std::fmt::Display, why: &str) -> ConfigCheckError {
    ConfigCheckError {
        key: key.into(),
        value: value.to_string(),
        why: why.into(),
    }
}

impl MtrConfig {
    /// `Ok` when the config describes a buildable model; else the first key that does not.
    pub fn check(&self) -> Result<(), ConfigCheckError> {
        let (e, d) = (&self.encoder, &self.decoder);
        let sizes = [
            ("encoder.num_input_attr_agent", e.num_input_attr_agent, 1),
            ("encoder.num_input_attr_map", e.num_input_attr_map, 1),
            (
                "encoder.num_channel_in_mlp_agent",
                e.num_channel_in_mlp_agent,
                1,
            ),
            (
                "encoder.num_layer_in_mlp_agent",
                e.num_layer_in_mlp_agent,
                2,
            ),
            (
                "encoder.num_channel_in_mlp_map",
                e.num_channel_in_mlp_map,
                1,
            ),
            ("encoder.num_layer_in_mlp_map", e.num_layer_in_mlp_map, 2),
            (
                "encoder.num_layer_in_pre_mlp_map",
                e.num_layer_in_pre_mlp_map,
                1,
            ),
            ("encoder.d_model", e.d_model, 1),
            ("encoder.num_attn_layers", e.num_attn_layers, 0),
            ("encoder.num_attn_head", e.num_attn_head, 1),
            ("encoder.num_of_attn_neighbors", e.num_of_attn_neighbors, 1),
            ("decoder.d_model", d.d_model, 1),
            ("decoder.map_d_model", d.map_d_model, 1),
            ("decoder.num_decoder_layers", d.num_decoder_layers, 1),
            ("decoder.num_attn_head", d.num_attn_head, 1),
            ("decoder.num_future_frames", d.num_future_frames, 1),
            ("decoder.num_motion_modes", d.num_motion_modes, 1),
            (
                "decoder.num_base_map_polylines",
                d.num_base_map_polylines,
                1,
            ),
            (
                "decoder.num_waypoint_map_polylines",
                d.num_waypoint_map_polylines,
                1,
            ),
            ("decoder.num_intention_points", d.num_intention_points, 1),
        ];
        for (key, v, min) in sizes {
            if v < min {
                return Err(bad(key, v, &format!("must be at least {min}")));
            }
            if v > MAX_WIDTH {
                return Err(bad(key, v, &format!("must be at most {MAX_WIDTH}")));
            }
        }
        if e.num_layer_in_pre_mlp_map >= e.num_layer_in_mlp_map {
            let why = "must be below encoder.num_layer_in_mlp_map (the PointNet's layers after \
                       the max-pool concatenation)";
            return Err(bad(
                "encoder.num_layer_in_pre_mlp_map",
                e.num_layer_in_pre_mlp_map,
                why,
            ));
        }
        let heads = [
            (
                "encoder.num_attn_head",
                e.num_attn_head,
                e.d_model,
                "encoder.d_model",
            ),
            (
                "decoder.num_attn_head",
                d.num_attn_head,
                d.d_model,
                "decoder.d_model",
            ),
            (
                "decoder.num_attn_head",
                d.num_attn_head,
                d.map_d_model,
                "decoder.map_d_model",
            ),
        ];
        for (key, h, width, of) in heads {
            if !width.is_multiple_of(h) {
                return Err(bad(key, h, &format!("must divide {of} ({width})")));
            }
        }
        if d.num_motion_modes > d.num_intention_points {
            let why = "must not exceed decoder.num_intention_points (the modes are chosen among the queries)";
            return Err(bad("decoder.num_motion_modes", d.num_motion_modes, why));
        }
        for (key, p) in [
            ("encoder.dropout", e.dropout),
            ("decoder.dropout", d.dropout),
        ] {
            if !(0.0..1.0).contains(&p) {
                return Err(bad(key, p, "must be in [0, 1)"));
            }
        }
        if !(d.nms_dist_thresh.is_finite() && d.nms_dist_thresh >= 0.0) {
            return Err(bad(
                "decoder.nms_dist_thresh",
                d.nms_dist_thresh,
                "must be finite and >= 0",
            ));
        }
        if d.center_offset_of_map.iter().any(|v| !v.is_finite()) {
            let v = format!("{:?}", d.center_offset_of_map);
            return Err(bad("decoder.center_offset_of_map", v, "must be finite"));
        }
        for (key, w) in [
            ("loss.cls", self.loss.cls),
            ("loss.reg", self.loss.reg),
            ("loss.vel", self.loss.vel),
            ("loss.dense", self.loss.dense),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(bad(key, w, "must be finite and >= 0"));
            }
        }
        // Every width is at most 2^16 and every layer count too, so the count below (products of
        // at most three such numbers, summed a few hundred times) cannot overflow 64 bits.
        let n = self.num_params();
        if n > MAX_PARAMS {
            let why = format!("the base model would have {n} parameters (more than {MAX_PARAMS})");
            return Err(bad("(widths)", n, &why));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_configs_pass_and_each_broken_key_is_named() {
        for name in ["full", "official-small", "small", "tiny"] {
            MtrConfig::named(name).unwrap().check().unwrap();
        }
        let cases: Vec<(&str, Box<dyn Fn(&mut MtrConfig)>)> = vec![
            ("encoder.d_model", Box::new(|c| c.encoder.d_model = 0)),
            (
                "encoder.num_attn_head",
                Box::new(|c| c.encoder.num_attn_head = 3),
            ),
            (
                "decoder.num_attn_head",
                Box::new(|c| c.decoder.map_d_model = 100),
            ),
            ("decoder.d_model", Box::new(|c| c.decoder.d_model = 1 << 40)),
            (
                "decoder.num_motion_modes",
                Box::new(|c| c.decoder.num_motion_modes = 65),
            ),
            ("encoder.dropout", Box::new(|c| c.encoder.dropout = 1.0)),
            (
                "decoder.nms_dist_thresh",
                Box::new(|c| c.decoder.nms_dist_thresh = f64::NAN),
            ),
            ("loss.reg", Box::new(|c| c.loss.reg = -1.0)),
            (
                "encoder.num_layer_in_pre_mlp_map",
                Box::new(|c| c.encoder.num_layer_in_pre_mlp_map = 5),
            ),
            (
                "(widths)",
                Box::new(|c| {
                    c.decoder.d_model = 1 << 16;
                    c.decoder.num_decoder_layers = 64;
                }),
            ),
        ];
        for (key, edit) in cases {
            let mut c = MtrConfig::full();
            edit(&mut c);
            let e = c.check().expect_err(key);
            assert_eq!(e.key, key, "{e}");
        }
    }
}
