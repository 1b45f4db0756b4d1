//! MTR model tests: parameter count of the paper's config, the config's count formula against
//! built models, gradients of every parameter of a tiny model, the hook seams giving the base model
//! exactly, and a finite-difference gradcheck (f64) through the decoder's dynamic map collection.

mod support;

use ptr_backend_cpu::{CpuAutodiff, CpuBackend};
use ptr_core::nn::{AutodiffModule, Module, Param, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;
use ptr_models::loss::mtr_loss;
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig, MtrInput, MtrTargets};
use ptr_models::planning::PlanningComponent;
use support::mtr as s;

#[test]
fn full_config_has_65_8_m_parameters() {
    let cfg = MtrConfig::full();
    let n = cfg.num_params();
    // reference/mtr.md 5.3: about 65.78 M (BatchNorm running statistics excluded).
    assert!(
        (65_700_000..=65_900_000).contains(&n),
        "full MTR has {n} parameters"
    );
    // Build it for real (plain CPU backend, seeded init) and count the allocated parameters.
    let model: Mtr<CpuBackend<f32>> = cfg.init(IntentionTable::fan(64), &Default::default(), 0);
    assert_eq!(model.num_params(), n);
}

#[test]
fn config_count_matches_built_small_and_tiny_models() {
    for cfg in [MtrConfig::small(), MtrConfig::tiny()] {
        let k = cfg.decoder.num_intention_points;
        let m: Mtr<CpuBackend<f32>> = cfg.init(IntentionTable::fan(k), &Default::default(), 1);
        assert_eq!(m.num_params(), cfg.num_params(), "config {}", cfg.name);
    }
}

#[test]
fn parameter_paths_follow_the_official_state_dict() {
    let cfg = MtrConfig::tiny();
    let m: Mtr<CpuBackend<f32>> = cfg.init(IntentionTable::fan(16), &Default::default(), 0);
    let paths: Vec<String> = m.param_shapes().into_iter().map(|p| p.0).collect();
    for want in [
        "context_encoder.agent_polyline_encoder.pre_mlps.0.weight",
        "context_encoder.map_polyline_encoder.out_mlps.2.bias",
        "context_encoder.self_attn_layers.0.self_attn.in_proj_weight",
        "motion_decoder.in_proj_center_obj.2.weight",
        "motion_decoder.obj_decoder_layers.1.ca_qpos_sine_proj.weight",
        "motion_decoder.map_decoder_layers.0.cross_attn.out_proj.weight",
        "motion_decoder.map_query_content_mlps.1.weight",
        "motion_decoder.map_query_embed_mlps.weight",
        "motion_decoder.dense_future_head.1.weight",
        "motion_decoder.intention_query_mlps.0.weight",
        "motion_decoder.query_feature_fusion_layers.0.3.bias",
        "motion_decoder.motion_reg_heads.1.6.weight",
        "motion_decoder.motion_cls_heads.0.6.bias",
    ] {
        assert!(paths.iter().any(|p| p == want), "missing {want}");
    }
    assert!(m
        .buffer_paths()
        .iter()
        .any(|p| p == "motion_decoder.motion_reg_heads.0.1.running_mean"));
}

/// Every parameter gets a finite gradient, and a non-zero one.
#[test]
fn every_parameter_of_a_tiny_mtr_gets_a_finite_nonzero_gradient() {
    type B = CpuAutodiff<f32>;
    let scenes = s::scenes(3, 11);
    let sc = s::sample_config(64);
    let batch = s::batch(&scenes, &sc);
    let cfg = MtrConfig::tiny();
    let model: Mtr<B> = cfg
        .init(s::intention(&scenes, &sc, 16), &Default::default(), 3)
        .require_grad();
    let dev = Default::default();
    let input = MtrInput::from_batch(&batch, &dev);
    let targets = MtrTargets::from_batch(&batch, &dev);
    let out = model.forward(&input);
    let k = 16;
    let [b, kk, t, c] = out.layers[1].trajs.dims();
    assert_eq!([b, kk, t, c], [batch.num_center(), k, 80, 7]);
    let loss = mtr_loss(&out, &targets, &cfg.loss);
    assert!(loss.total.scalar_f64().is_finite());
    let grads = loss.total.backward();
    // Structurally dead in MTR itself (the official model has the same): the first layer's query
    // content is zeros, so the weights (not the biases) that only see it get a zero gradient; and
    // `ca_qpos_proj` exists in every layer but only the first one uses it.
    let mut dead: Vec<String> = ["sa_qcontent_proj", "sa_kcontent_proj", "sa_v_proj"]
        .iter()
        .map(|p| format!("motion_decoder.obj_decoder_layers.0.{p}.weight: all zero"))
        .collect();
    dead.push("motion_decoder.map_query_content_mlps.0.weight: all zero".into());
    for branch in ["obj", "map"] {
        for w in ["weight", "bias"] {
            dead.push(format!(
                "motion_decoder.{branch}_decoder_layers.1.ca_qpos_proj.{w}: no gradient"
            ));
        }
    }
    let mut bad = Vec::new();
    let mut checked = 0;
    for (path, g) in model.grads_host(&grads) {
        checked += 1;
        match g {
            None => bad.push(format!("{path}: no gradient")),
            Some(g) if g.iter().any(|v| !v.is_finite()) => bad.push(format!("{path}: non-finite")),
            Some(g) if g.iter().all(|&v| v == 0.0) => bad.push(format!("{path}: all zero")),
            _ => {}
        }
    }
    bad.sort();
    dead.sort();
    assert!(checked > 100);
    assert_eq!(
        bad, dead,
        "parameters without a useful gradient differ from MTR's dead set"
    );
}

/// A hook set that overrides nothing (all trait defaults) but has its own type.
#[derive(Clone, Default)]
struct Defaults;
impl<B: Backend> Module<B> for Defaults {
    fn visit<V: ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, _: &str, _: &mut V) {}
}
impl<B: Backend> PlanningComponent<B> for Defaults {
    fn name(&self) -> &'static str {
        "defaults"
    }
}

#[test]
fn hooks_that_enable_nothing_give_the_base_model_exactly() {
    type B = CpuBackend<f32>;
    let scenes = s::scenes(2, 5);
    let sc = s::sample_config(48);
    let batch = s::batch(&scenes, &sc);
    let cfg = MtrConfig::tiny();
    let ip = IntentionTable::fan(16);
    let base: Mtr<B> = cfg.init(ip.clone(), &Default::default(), 9);
    let hooked = cfg.init_with::<B, Defaults>(Defaults, ip, &Default::default(), 9);
    let input = MtrInput::from_batch(&batch, &Default::default());
    let a = base.forward(&input);
    let b = hooked.forward(&input);
    for (x, y) in a.layers.iter().zip(&b.layers) {
        assert_eq!(x.trajs.to_vec(), y.trajs.to_vec());
        assert_eq!(x.scores.to_vec(), y.scores.to_vec());
    }
    assert_eq!(a.dense_trajs.to_vec(), b.dense_trajs.to_vec());
}

/// Finite differences (f64) through the second decoder layer's map branch, whose keys are the
/// polylines collected around the first layer's predicted trajectories and whose searching query
/// is the sine embedding of the first layer's predicted endpoint: parameters of the first layer's
/// regression head (which drive the dynamic center) and of the second map layer's key projection.
#[test]
fn gradcheck_dynamic_map_collection_path() {
    type B = CpuAutodiff<f64>;
    let scenes = s::scenes(2, 21);
    let sc = s::sample_config(48);
    let batch = s::batch(&scenes, &sc);
    let mut cfg = MtrConfig::tiny();
    cfg.decoder.num_intention_points = 8;
    let dev = Default::default();
    let input = MtrInput::<B>::from_batch(&batch, &dev);
    let base: Mtr<B> = cfg.init(IntentionTable::fan(8), &dev, 4).eval();
    // The probe: a fixed random projection of the second layer's map-branch-dependent outputs.
    let f = |m: &Mtr<B>| -> Tensor<B, 1> {
        let out = m.forward(&input);
        let l = &out.layers[1];
        let w = Tensor::<B, 4>::from_vec(
            (0..l.trajs.numel())
                .map(|i| ((i * 7919) % 13) as f64 / 13.0 - 0.5)
                .collect::<Vec<_>>(),
            l.trajs.dims(),
            &dev,
        );
        l.trajs.mul(&w).sum().add(&l.scores.sum())
    };
    let targets = [
        (
            "motion_decoder.motion_reg_heads.0.6.weight",
            [3usize, 5, 11],
        ),
        (
            "motion_decoder.map_decoder_layers.1.ca_kcontent_proj.weight",
            [0, 7, 40],
        ),
        (
            "motion_decoder.map_decoder_layers.1.ca_kpos_proj.weight",
            [1, 9, 30],
        ),
    ];
    let model = base.clone().require_grad();
    let grads = f(&model).backward();
    let analytic: std::collections::BTreeMap<String, Vec<f64>> = model
        .grads_host(&grads)
        .into_iter()
        .filter_map(|(p, g)| g.map(|g| (p, g)))
        .collect();
    struct Nudge<'a>(&'a str, usize, f64);
    impl<B: Backend> ParamVisitorMut<B> for Nudge<'_> {
        fn param<const D: usize>(&mut self, path: &str, p: &mut Param<B, D>) {
            if path == self.0 {
                let mut v = p.val().to_vec_f64();
                v[self.1] += self.2;
                p.set(Tensor::from_vec(v, p.dims(), &p.val().device()));
            }
        }
    }
    let eps = 1e-6;
    for (path, idxs) in targets {
        let g = &analytic[path];
        for i in idxs {
            let mut plus = base.clone();
            plus.visit_mut("", &mut Nudge(path, i, eps));
            let mut minus = base.clone();
            minus.visit_mut("", &mut Nudge(path, i, -eps));
            let fd = no_grad(|| (f(&plus).scalar_f64() - f(&minus).scalar_f64()) / (2.0 * eps));
            // Central differences in f64: truncation O(eps^2) and rounding ~1e-10 / eps; the
            // tolerance allows both with margin for the sums over ~10^4 outputs.
            let tol = 1e-5 * (1.0 + fd.abs());
            assert!(
                (fd - g[i]).abs() < tol,
                "{path}[{i}]: finite difference {fd}, autodiff {}",
                g[i]
            );
        }
    }
}
