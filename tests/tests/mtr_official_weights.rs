//! The official MTR state_dict (`shared/data/mtr/mtr_small_seed0.safetensors`, README section 3)
//! in our MTR: every key maps (strict load: 333 tensors, the 21 `num_batches_tracked` dropped),
//! every value lands unchanged under its PyTorch name, the parameter count is the file's, a
//! missing, unused or mis-shaped key is an error naming it, and `import-mtr`'s checkpoint directory
//! loads back to the same model.

mod support;

use std::collections::BTreeMap;

use ptr_backend_cpu::{CpuAutodiff, CpuBackend};
use ptr_core::nn::Module;
use ptr_core::record::{
    module_to_tensors, read_safetensors, write_safetensors, HostTensor, RecordError, TensorFile,
};
use ptr_models::models::mtr::checkpoint_io::{import_official_checkpoint, load_mtr_checkpoint};
use ptr_models::models::mtr::official::{load_official_state_dict, official_keymap};
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig};
use support::official as o;

type B = CpuBackend<f32>;

fn fresh() -> Mtr<B> {
    let cfg = MtrConfig::official_small();
    let k = cfg.decoder.num_intention_points;
    cfg.init(IntentionTable::fan(k), &Default::default(), 7)
}

/// A directory of the calling test's own, removed on drop.
fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temporary directory")
}

#[test]
fn official_state_dict_loads_strictly_and_exactly() {
    let Some((w, f)) = o::fixtures() else { return };
    let file = read_safetensors(&w).unwrap();
    let m = o::official_model::<B>(&w, &f);
    let cfg = MtrConfig::official_small();
    let want: usize = file
        .metadata
        .get("num_parameters")
        .and_then(|n| n.parse().ok())
        .expect("weights metadata `num_parameters`");
    assert_eq!(cfg.num_params(), want);
    assert_eq!(m.num_params(), want);
    let ours = module_to_tensors::<B, _>(&m);
    let mapped = official_keymap().apply(file.tensors.clone(), &w).unwrap();
    // Every tensor of the file but the BatchNorm counters (which we drop).
    let counters = file
        .tensors
        .keys()
        .filter(|k| k.ends_with(".num_batches_tracked"))
        .count();
    assert!(counters > 0, "the file has BatchNorm counters");
    assert_eq!(ours.len(), file.tensors.len() - counters);
    assert_eq!(
        ours.keys().collect::<Vec<_>>(),
        mapped.keys().collect::<Vec<_>>()
    );
    for (k, t) in &ours {
        assert_eq!(
            t.to_f64(),
            mapped[k].to_f64(),
            "{k}: value changed on the way in"
        );
    }
    // The head noise (README 3.1) makes the two layers' heads differ: a mix-up would show.
    let a = &ours["motion_decoder.motion_reg_heads.0.6.weight"];
    let b = &ours["motion_decoder.motion_reg_heads.1.6.weight"];
    assert_ne!(a.to_f64(), b.to_f64());
}

fn expect_mismatch(file: &TensorFile, what: &str, key: &str) {
    let dir = tmp();
    let p = dir.path().join("sd.safetensors");
    write_safetensors(&p, file).unwrap();
    let mut m = fresh();
    let before = module_to_tensors::<B, _>(&m);
    match load_official_state_dict(&mut m, &p) {
        Err(RecordError::Mismatch { report, .. }) => {
            let msg = report.to_string();
            assert!(
                msg.contains(key),
                "{what}: report `{msg}` does not name {key}"
            );
        }
        other => panic!("{what}: expected a mismatch error, got {other:?}"),
    }
    assert_eq!(
        module_to_tensors::<B, _>(&m),
        before,
        "a failed load changes nothing"
    );
}

#[test]
fn missing_unused_or_misshaped_keys_are_errors() {
    let Some((w, _)) = o::fixtures() else { return };
    let file = read_safetensors(&w).unwrap();
    let key = "motion_decoder.map_query_embed_mlps.weight";
    let mut missing = file.clone();
    missing.tensors.remove(key);
    expect_mismatch(&missing, "missing", key);
    let mut unused = file.clone();
    unused.tensors.insert(
        "motion_decoder.motion_vel_heads.0.weight".into(),
        HostTensor::f32(vec![2], vec![0.0, 1.0]),
    );
    expect_mismatch(&unused, "unused", "motion_vel_heads");
    let mut shape = file.clone();
    let bn = "context_encoder.map_polyline_encoder.mlps.1.running_var";
    let n = o::shape(&file, bn)[0] + 1;
    shape
        .tensors
        .insert(bn.into(), HostTensor::f32(vec![n], vec![1.0; n]));
    expect_mismatch(&shape, "shape", bn);
}

#[test]
fn imported_checkpoint_loads_back() {
    let Some((w, f)) = o::fixtures() else { return };
    let tmp = tmp();
    let dir = tmp.path();
    let points = o::intention_points(&f);
    let cfg = MtrConfig::official_small();
    let ckpt = import_official_checkpoint::<CpuAutodiff>(&w, &cfg, &points, dir).unwrap();
    assert!(ckpt.join("model.safetensors").is_file() && ckpt.join("trainer.json").is_file());
    assert!(
        dir.join("intention_points.json").is_file() && dir.join("checkpoints/LATEST").is_file()
    );
    let back: Mtr<B> = load_mtr_checkpoint(dir, None).unwrap();
    assert_eq!(back.config, cfg);
    let want = o::official_model::<B>(&w, &f);
    assert_eq!(back.intention, want.intention);
    let (a, b): (BTreeMap<_, _>, BTreeMap<_, _>) = (
        module_to_tensors::<B, _>(&back),
        module_to_tensors::<B, _>(&want),
    );
    assert_eq!(a, b);
    // The ckpt-* directory itself also loads (intention points two levels up).
    let again: Mtr<B> = load_mtr_checkpoint(&ckpt, None).unwrap();
    assert_eq!(module_to_tensors::<B, _>(&again), b);
}

/// `official-small` is the file's configuration: the nine overridden MODEL fields of the weights'
/// `config_overrides` metadata, and the yaml's values for the rest (README section 2), which the
/// scenario tensors' shapes carry too. The other official-MTR tests take their configuration from
/// `official-small` and so, through this test, from the fixture.
#[test]
fn official_small_is_the_fixture_config() {
    let Some((w, f)) = o::fixtures() else { return };
    let meta = read_safetensors(&w).unwrap().metadata;
    let ov: serde_json::Value = serde_json::from_str(&meta["config_overrides"]).unwrap();
    let c = MtrConfig::official_small();
    let (e, d) = (&c.encoder, &c.decoder);
    let ours = [
        (
            "CONTEXT_ENCODER.NUM_CHANNEL_IN_MLP_AGENT",
            e.num_channel_in_mlp_agent,
        ),
        (
            "CONTEXT_ENCODER.NUM_CHANNEL_IN_MLP_MAP",
            e.num_channel_in_mlp_map,
        ),
        ("CONTEXT_ENCODER.D_MODEL", e.d_model),
        ("CONTEXT_ENCODER.NUM_ATTN_LAYERS", e.num_attn_layers),
        ("CONTEXT_ENCODER.NUM_ATTN_HEAD", e.num_attn_head),
        ("MOTION_DECODER.D_MODEL", d.d_model),
        ("MOTION_DECODER.MAP_D_MODEL", d.map_d_model),
        ("MOTION_DECODER.NUM_DECODER_LAYERS", d.num_decoder_layers),
        ("MOTION_DECODER.NUM_ATTN_HEAD", d.num_attn_head),
    ];
    assert_eq!(ov.as_object().unwrap().len(), ours.len());
    for (k, v) in ours {
        assert_eq!(ov[format!("MODEL.{k}")].as_u64(), Some(v as u64), "{k}");
    }
    // The yaml's values for everything else (README 2).
    assert_eq!(
        (
            e.num_of_attn_neighbors,
            e.num_input_attr_agent,
            e.num_input_attr_map
        ),
        (16, 29, 9)
    );
    assert_eq!(
        (
            e.num_layer_in_mlp_agent,
            e.num_layer_in_mlp_map,
            e.num_layer_in_pre_mlp_map
        ),
        (3, 5, 3)
    );
    assert_eq!((e.dropout, d.dropout), (0.1, 0.1));
    assert_eq!(
        (
            d.num_future_frames,
            d.num_motion_modes,
            d.num_intention_points
        ),
        (80, 6, 64)
    );
    assert_eq!(
        (d.num_base_map_polylines, d.num_waypoint_map_polylines),
        (256, 128)
    );
    assert_eq!(
        (d.center_offset_of_map, d.nms_dist_thresh),
        ([30.0, 0.0], 2.5)
    );
    assert_eq!((c.loss.cls, c.loss.reg, c.loss.vel), (1.0, 1.0, 0.5));
    // The sizes of the scenario tensors (README 4) are the config's.
    let dim = |key: &str, i: usize| o::shape(&f, key)[i];
    let sizes = [
        (
            "decoder layers",
            o::decoder_layers(&f),
            d.num_decoder_layers,
        ),
        (
            "queries",
            dim("dec.layer0.pred_trajs", 1),
            d.num_intention_points,
        ),
        (
            "future frames",
            dim("dec.layer0.pred_trajs", 2),
            d.num_future_frames,
        ),
        ("modes", dim("out.pred_trajs", 1), d.num_motion_modes),
        ("encoder width", dim("enc.obj_feature", 2), e.d_model),
        (
            "decoder width",
            dim("dec.layer0.obj_query_feature", 2),
            d.d_model,
        ),
        (
            "map width",
            dim("dec.layer0.map_query_feature", 2),
            d.map_d_model,
        ),
        (
            "collected polylines",
            dim("dec.layer0.map_collected_idxs", 2),
            d.num_base_map_polylines + d.num_waypoint_map_polylines,
        ),
        (
            "neighbours",
            dim("enc.knn_index_pair_token", 2),
            e.num_of_attn_neighbors,
        ),
        (
            "agent attributes",
            dim("input.obj_trajs", 3),
            e.num_input_attr_agent,
        ),
        (
            "map attributes",
            dim("input.map_polylines", 3),
            e.num_input_attr_map,
        ),
    ];
    for (what, fixture, ours) in sizes {
        assert_eq!(fixture, ours, "{what}: fixture vs official-small");
    }
    assert!(c.loss.official_cls_sum, "MTR sums the CE over agents");
    assert_eq!(MtrConfig::named("official-small"), Some(c));
}
