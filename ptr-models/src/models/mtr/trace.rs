//! One eval-mode forward of MTR with its outputs under the official oracle's tensor names
//! (`shared/data/mtr/README.md` section 4, every decoder tensor batch-first `(B, Q, C)`):
//! `enc.obj_feature`, `enc.map_feature`, `enc.center_objects_feature`, `dec.intention_query`,
//! `dec.obj_feature_fused`, `dec.pred_dense_trajs`, `dec.layer{l}.{obj_query_feature,
//! map_query_feature, query_content, pred_trajs, pred_scores, map_collected_idxs}`, and the final
//! prediction `out.pred_trajs`, `out.pred_scores`, `out.selected_idxs` (softmax of the last
//! layer's logits, endpoint NMS, `generate_final_prediction`).

use std::collections::BTreeMap;

use ptr_core::nn::Module;
use ptr_core::prelude::*;
use ptr_core::record::{HostData, HostTensor};

use super::decoder::{DecoderTrace, MtrOutput};
use super::encoder::EncodedScene;
use super::inference::nms_top_modes;
use super::input::MtrInput;
use super::Mtr;

fn host<B: Backend, const D: usize>(t: &Tensor<B, D>) -> HostTensor {
    HostTensor::f32(t.shape(), t.to_vec_f32())
}

fn host_i64(shape: Vec<usize>, v: Vec<i64>) -> HostTensor {
    HostTensor {
        shape,
        data: HostData::I64(v),
    }
}

/// MTR's `generate_final_prediction` + `batch_nms` on one layer: `(trajs [b, n, t, 7],
/// scores [b, n], selected [b, n])` with `n` modes, scores the softmax probabilities of the
/// picked queries (not renormalised).
pub fn final_from_layer(
    trajs: &[f32],
    probs: &[f32],
    b: usize,
    k: usize,
    t: usize,
    c: usize,
    n: usize,
    thresh: f32,
) -> (Vec<f32>, Vec<f32>, Vec<i64>) {
    let mut out_t = Vec::with_capacity(b * n * t * c);
    let mut out_s = Vec::with_capacity(b * n);
    let mut out_i = Vec::with_capacity(b * n);
    for i in 0..b {
        let tr = &trajs[i * k * t * c..(i + 1) * k * t * c];
        let goals: Vec<[f32; 2]> = (0..k)
            .map(|q| {
                let o = (q * t + t - 1) * c;
                [tr[o], tr[o + 1]]
            })
            .collect();
        let sc = &probs[i * k..(i + 1) * k];
        for q in nms_top_modes(sc, &goals, n, thresh) {
            out_t.extend_from_slice(&tr[q * t * c..(q + 1) * t * c]);
            out_s.push(sc[q]);
            out_i.push(q as i64);
        }
    }
    (out_t, out_s, out_i)
}

/// Runs `model` in eval mode on `input` and returns every traced tensor under its official name.
pub fn official_outputs<B: Backend>(
    model: &Mtr<B>,
    input: &MtrInput<B>,
) -> BTreeMap<String, HostTensor> {
    let mut m = model.clone();
    m.set_training(false);
    no_grad(|| {
        let scene = m.encode(input);
        let points = m
            .intention
            .tensor(&input.center_types, &scene.center_objects_feature.device());
        let mut trace = DecoderTrace::new();
        let out =
            m.motion_decoder
                .forward_traced(input, &scene, points, &m.extensions, Some(&mut trace));
        collect(&m, &scene, &out, &trace)
    })
}

fn collect<B: Backend>(
    m: &Mtr<B>,
    scene: &EncodedScene<B>,
    out: &MtrOutput<B>,
    trace: &DecoderTrace<B>,
) -> BTreeMap<String, HostTensor> {
    let mut o = BTreeMap::new();
    o.insert("enc.obj_feature".into(), host(&scene.obj.feature));
    o.insert("enc.map_feature".into(), host(&scene.map.feature));
    o.insert(
        "enc.center_objects_feature".into(),
        host(&scene.center_objects_feature),
    );
    if let Some(q) = &trace.intention_query {
        o.insert("dec.intention_query".into(), host(q));
    }
    if let Some(f) = &trace.obj_feature_fused {
        o.insert("dec.obj_feature_fused".into(), host(f));
    }
    o.insert("dec.intention_points".into(), host(&out.intention_points));
    o.insert("dec.pred_dense_trajs".into(), host(&out.dense_trajs));
    for (l, (p, tr)) in out.layers.iter().zip(&trace.layers).enumerate() {
        let name = |s: &str| format!("dec.layer{l}.{s}");
        o.insert(name("obj_query_feature"), host(&tr.obj_query_feature));
        o.insert(name("map_query_feature"), host(&tr.map_query_feature));
        o.insert(name("query_content"), host(&tr.query_content));
        o.insert(name("pred_trajs"), host(&p.trajs));
        o.insert(name("pred_scores"), host(&p.scores));
        let [b, k] = p.scores.dims();
        let n = tr.map_collected_idxs.len() / (b * k).max(1);
        o.insert(
            name("map_collected_idxs"),
            host_i64(vec![b, k, n], tr.map_collected_idxs.clone()),
        );
    }
    if let Some(last) = out.layers.last() {
        let [b, k, t, c] = last.trajs.dims();
        let n = m.config.decoder.num_motion_modes.min(k);
        let probs = last.scores.softmax(1).to_vec_f32();
        let (tr, sc, idx) = final_from_layer(
            &last.trajs.to_vec_f32(),
            &probs,
            b,
            k,
            t,
            c,
            n,
            m.config.decoder.nms_dist_thresh as f32,
        );
        o.insert(
            "out.pred_trajs".into(),
            HostTensor::f32(vec![b, n, t, c], tr),
        );
        o.insert("out.pred_scores".into(), HostTensor::f32(vec![b, n], sc));
        o.insert("out.selected_idxs".into(), host_i64(vec![b, n], idx));
    }
    o
}
