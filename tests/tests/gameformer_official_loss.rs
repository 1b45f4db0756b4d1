//! The official `level_k_loss` and `motion_metrics` of GameFormer on our eval forward (official
//! weights, fixture inputs, B = 7) against `loss.*` / `metrics.*` of the fixture
//! (`shared/data/gameformer/README.md` sections 4.4, 6 and 7).
//!
//! Best modes: our joint m* (argmin over modes) must equal `loss.level{k}.best_mode` wherever the
//! stored gap is above 1e-5 m (README 6: below that the gap is about one f32 ulp of the summed
//! distance, so either pick is the official result up to rounding). The loss values are then
//! computed with the stored m* forced, as README 6 advises.
//!
//! Tolerances: README 7 suggests rtol 1e-6 for `il` and the total and 2e-6 for `inter` (the
//! official f32 noise is 2.4e-7 to 1.3e-5 absolute on values of 10 to 70), atol 2e-5 for
//! `loss.results` and rtol 1e-6 for the metrics; we use those, both on the official decoder
//! outputs (the loss alone; `loss.results` then with atol 1e-6, being a selection of them) and on
//! our own forward pass. Largest relative deviations seen, official outputs / our forward: il
//! 1.5e-7 / 1.5e-7, inter 7.6e-7 / 6.5e-7 (level 4: the official `cdist` takes its matmul path
//! for 60 points), total 1.1e-7 / 1.1e-7, metrics 5.7e-8 / 7.8e-8; `loss.results` 0 / 1.9e-6
//! absolute. The loss reduces its means one dim at a time: a flat f32 sum over the 38,500 NLL
//! terms was 1.0e-6 off on level 0's il.

mod gf_support;

use ptr_backend_cpu::CpuBackend;
use ptr_core::prelude::*;
use ptr_core::record::HostTensor;
use ptr_models::models::gameformer::loss::{
    level_k_loss, level_k_loss_of, motion_metrics, LevelKLoss,
};

use gf_support as g;

type Cpu = CpuBackend<f32>;

fn scalar(f: &ptr_core::record::TensorFile, key: &str) -> f64 {
    f.get(key)
        .unwrap_or_else(|| panic!("fixture lacks `{key}`"))
        .to_f64()[0]
}

#[track_caller]
fn assert_rel(name: &str, got: f64, want: f64, rtol: f64) {
    let rel = (got - want).abs() / want.abs().max(1e-12);
    eprintln!(
        "{name}: ours {got:.9}, official {want:.9}, relative deviation {rel:.2e} (rtol {rtol:.0e})"
    );
    assert!(
        rel <= rtol,
        "{name}: relative deviation {rel:.2e} > {rtol:.0e}"
    );
}

/// Our m* must be the stored one wherever the stored gap is above 1e-5 m; returns the stored m*.
fn check_best_modes(own: &LevelKLoss<Cpu>, f: &ptr_core::record::TensorFile) -> Vec<Vec<usize>> {
    let mut stored = Vec::new();
    for (k, l) in own.levels.iter().enumerate() {
        let want: Vec<usize> = f
            .get(&format!("loss.level{k}.best_mode"))
            .unwrap()
            .to_i64()
            .iter()
            .map(|&v| v as usize)
            .collect();
        let gap = f
            .get(&format!("loss.level{k}.best_mode_gap"))
            .unwrap()
            .to_f64();
        for b in 0..want.len() {
            if gap[b] > 1e-5 {
                assert_eq!(
                    l.best_mode[b], want[b],
                    "level {k} sample {b}: m* (gap {})",
                    gap[b]
                );
            }
        }
        let same = l.best_mode == want;
        eprintln!(
            "level {k}: m* {:?}, official {want:?} (equal: {same})",
            l.best_mode
        );
        stored.push(want);
    }
    stored
}

/// The loss terms, `loss.results` and `motion_metrics` within `rtol_il` (il and total),
/// `rtol_inter`, `atol_results` and `rtol_metrics`.
fn check_loss(
    loss: &LevelKLoss<Cpu>,
    f: &ptr_core::record::TensorFile,
    [rtol_il, rtol_inter, atol_results, rtol_metrics]: [f64; 4],
) {
    for (k, l) in loss.levels.iter().enumerate() {
        assert_rel(
            &format!("loss.level{k}.il"),
            l.il.scalar_f64(),
            scalar(f, &format!("loss.level{k}.il")),
            rtol_il,
        );
        if let Some(i) = &l.inter {
            assert_rel(
                &format!("loss.level{k}.inter"),
                i.scalar_f64(),
                scalar(f, &format!("loss.level{k}.inter")),
                rtol_inter,
            );
        }
    }
    assert_rel(
        "loss.total",
        loss.total.scalar_f64(),
        scalar(f, "loss.total"),
        rtol_il,
    );
    let results = HostTensor::from_tensor(loss.results());
    g::assert_within(
        "loss.results",
        &results,
        f.get("loss.results").unwrap(),
        1.2e-6,
        atol_results,
    );
    let gt_h = f.get("input.gt_future_states").unwrap();
    let [b, n, t, c] = [gt_h.shape[0], gt_h.shape[1], gt_h.shape[2], gt_h.shape[3]];
    let mm = motion_metrics(&results.to_f64(), &gt_h.to_f64(), b, n, t, c);
    for (name, v) in [
        ("metrics.plannerADE", mm.planner_ade),
        ("metrics.plannerFDE", mm.planner_fde),
        ("metrics.predictorADE", mm.predictor_ade),
        ("metrics.predictorFDE", mm.predictor_fde),
    ] {
        assert_rel(name, v, scalar(f, name), rtol_metrics);
    }
}

fn gt(f: &ptr_core::record::TensorFile) -> Tensor<Cpu, 4> {
    f.get("input.gt_future_states")
        .unwrap()
        .to_tensor(&Default::default())
}

/// The loss alone: evaluated on the official decoder outputs (`dec.level{k}.interactions` /
/// `.scores`), as README 9's re-derivation, so the tie-prone decisions see the official values.
/// Every m* must be the official one, and the values within README 7's rtol.
#[test]
fn loss_on_official_outputs_matches() {
    let Some((_, f)) = g::fixtures() else { return };
    let dev = Default::default();
    let trajs: Vec<Tensor<Cpu, 5>> = (0..5)
        .map(|k| {
            f.get(&format!("dec.level{k}.interactions"))
                .unwrap()
                .to_tensor(&dev)
        })
        .collect();
    let scores: Vec<Tensor<Cpu, 3>> = (0..5)
        .map(|k| {
            f.get(&format!("dec.level{k}.scores"))
                .unwrap()
                .to_tensor(&dev)
        })
        .collect();
    let loss = level_k_loss_of(&trajs, &scores, &gt(&f), None);
    let stored = check_best_modes(&loss, &f);
    for (k, l) in loss.levels.iter().enumerate() {
        assert_eq!(
            l.best_mode, stored[k],
            "level {k}: m* on the official outputs"
        );
    }
    check_loss(&loss, &f, [1e-6, 2e-6, 1e-6, 1e-6]);
}

/// The loss of our own forward pass (official weights, fixture inputs).
#[test]
fn loss_of_our_forward_matches_official() {
    let Some((w, f)) = g::fixtures() else { return };
    let m = g::official_model::<Cpu>(&w);
    let out = m.try_forward(&g::input::<Cpu>(&f)).expect("fixture fits");
    assert_eq!(out.levels.len(), 5);
    let own = level_k_loss(&out.levels, &gt(&f), None);
    let stored = check_best_modes(&own, &f);
    let loss = level_k_loss(&out.levels, &gt(&f), Some(&stored));
    check_loss(&loss, &f, [1e-6, 2e-6, 2e-5, 1e-6]);
}

/// Our name of an official parameter (the tied FutureEncoder is one module here).
fn our_name(official: &str) -> String {
    match official.strip_prefix("decoder.interaction_stage.0.future_encoder.") {
        Some(rest) => format!("decoder.future_encoder.{rest}"),
        None => official.to_string(),
    }
}

/// One training-mode pass (every dropout at 0, as the fixture's, README 4.6) with the stored
/// `train.level{k}.best_mode` forced (README 6: the gradients depend on m* through the CE target
/// and the level-4 gaps are about one ulp): the loss terms against `train.*`, the 18 stored
/// gradients against `grad.*` (README 7: rtol 2e-4 of the tensor's max |grad|; the level-4
/// score-head weight, a near-cancellation over the collapsed modes, with atol 1e-6), every
/// parameter's gradient norm against `grad.norms` (rtol 1e-5 + atol 1e-6) and the total against
/// `grad.total_norm` (rtol 1e-5).
///
/// Largest deviations seen: train loss terms 2.9e-7 relative (`train.loss` equal); stored
/// gradients 4.8e-5 of their max |grad| (`lane_encoder.traffic_light_type.weight`; the others
/// 4.5e-6 to 4.3e-5), the level-4 score-head weight 6.8e-8 absolute; gradient norms 0.33 x their
/// tolerance (3.3e-6 relative at most); total norm 5.7e-7 relative.
#[test]
fn training_pass_gradients_match_official() {
    use ptr_backend_cpu::CpuAutodiff;
    use ptr_models::models::gameformer::official::load_official_state_dict;
    use ptr_models::models::gameformer::GameFormerConfig;
    type A = CpuAutodiff<f32>;
    let Some((w, f)) = g::fixtures() else { return };
    let mut cfg = GameFormerConfig::official();
    cfg.dropout = 0.0;
    let mut m = cfg.init::<A>(&Default::default(), 3).unwrap();
    load_official_state_dict(&mut m, &w).expect("strict load");
    let m = m.train().require_grad();
    let out = m.try_forward(&g::input::<A>(&f)).expect("fixture fits");
    let gt: Tensor<A, 4> = f
        .get("input.gt_future_states")
        .unwrap()
        .to_tensor(&Default::default());
    let forced: Vec<Vec<usize>> = (0..out.levels.len())
        .map(|k| {
            f.get(&format!("train.level{k}.best_mode"))
                .unwrap()
                .to_i64()
                .iter()
                .map(|&v| v as usize)
                .collect()
        })
        .collect();
    let loss = level_k_loss(&out.levels, &gt, Some(&forced));
    for (k, l) in loss.levels.iter().enumerate() {
        assert_rel(
            &format!("train.level{k}.il"),
            l.il.scalar_f64(),
            scalar(&f, &format!("train.level{k}.il")),
            1e-6,
        );
        if let Some(i) = &l.inter {
            assert_rel(
                &format!("train.level{k}.inter"),
                i.scalar_f64(),
                scalar(&f, &format!("train.level{k}.inter")),
                2e-6,
            );
        }
    }
    assert_rel(
        "train.loss",
        loss.total.scalar_f64(),
        scalar(&f, "train.loss"),
        1e-6,
    );

    let grads = loss.total.backward();
    let ours: std::collections::BTreeMap<String, Option<Vec<f64>>> =
        m.grads_host(&grads).into_iter().collect();
    let mut compared = 0;
    for (key, want) in f.tensors.iter().filter(|(k, _)| {
        k.starts_with("grad.") && !k.starts_with("grad.norms") && *k != "grad.total_norm"
    }) {
        let name = &key["grad.".len()..];
        let got = ours
            .get(&our_name(name))
            .unwrap_or_else(|| panic!("we have no parameter `{}`", our_name(name)))
            .clone()
            .unwrap_or_else(|| panic!("`{name}` received no gradient"));
        let got = HostTensor::f64(want.shape.clone(), got);
        let (dev, scale) = g::max_dev(key, &got, want);
        let tol = if name == "decoder.interaction_stage.3.decoder.score.3.weight" {
            1e-6
        } else {
            2e-4 * scale
        };
        eprintln!("{key}: max |ours - official| = {dev:.3e} ({:.2e} of max |grad| {scale:.3e}; tol {tol:.2e})", dev / scale.max(1e-30));
        assert!(dev <= tol, "{key}: {dev:.3e} > {tol:.2e}");
        compared += 1;
    }
    assert_eq!(compared, 18, "stored gradients");

    let names: Vec<String> = serde_json::from_str(&f.metadata["grad_norm_names"]).unwrap();
    let norms = f.get("grad.norms").unwrap().to_f64();
    // rtol 1e-5 plus atol 1e-6: the score heads' last biases get a gradient that is zero in exact
    // arithmetic (the label-smoothed CE's gradient sums to 0 over the modes), so their norms
    // (~5e-8) are rounding noise alone.
    let mut worst: f64 = 0.0;
    for (name, want) in names.iter().zip(&norms) {
        let g = ours
            .get(&our_name(name))
            .unwrap_or_else(|| panic!("we have no parameter `{}`", our_name(name)))
            .as_ref()
            .unwrap_or_else(|| panic!("`{name}` received no gradient"));
        let got = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        let excess = (got - want).abs() / (1e-5 * want.abs() + 1e-6);
        if excess > worst {
            eprintln!(
                "grad.norms[{name}]: ours {got:.6e}, official {want:.6e}: {excess:.3} x tolerance"
            );
        }
        worst = worst.max(excess);
    }
    eprintln!(
        "grad.norms: {} parameters, worst {worst:.3} x tolerance",
        names.len()
    );
    assert!(
        worst <= 1.0,
        "grad.norms: a norm is {worst:.2} x its tolerance"
    );
    let total = ours
        .values()
        .flatten()
        .map(|g| g.iter().map(|v| v * v).sum::<f64>())
        .sum::<f64>()
        .sqrt();
    assert_rel(
        "grad.total_norm",
        total,
        scalar(&f, "grad.total_norm"),
        1e-5,
    );
}

/// The open-loop test metrics (README 4.5) of our level-4 outputs, sample by sample, against
/// `test.*`. README 6/7: the argmax modes are near-ties (42 of 77 agents within 1e-6), so the
/// indices must agree only where the stored top-1/top-2 gap is above 1e-5 (over 10 times our
/// largest level-4 score deviation, 8.7e-7), and the selected trajectories are compared with atol
/// 2e-4 m (above the level-4 mode spread): `test.plan` xy, `test.predictions`, `test.plan_error`;
/// the plan heading with atol 1e-3 where our ego mode is the stored one; `pred_ADE` / `pred_FDE`
/// with 1e-4; collision and miss exactly (README 6: their nearest margins are 2.8e-4 m and 3.6 m).
///
/// Seen: 69 of 77 argmax modes equal (the 8 others are near-ties); max deviations plan xy 9.5e-7,
/// heading 1.9e-4, predictions 1.6e-5, plan error 9.7e-7, prediction ADE/FDE 5.1e-7; collision
/// (1 in every sample) and miss (0) equal.
#[test]
fn open_loop_test_metrics_match_official() {
    use ptr_models::models::gameformer::open_loop::{open_loop_metrics, Dims};
    let Some((w, f)) = g::fixtures() else { return };
    let m = g::official_model::<Cpu>(&w);
    let out = m.try_forward(&g::input::<Cpu>(&f)).expect("fixture fits");
    let last = out.levels.last().unwrap();
    let [b, n, modes, t, _] = last.interactions.dims();
    let traj = last.interactions.to_vec_f64();
    let scores = last.scores.to_vec_f64();
    let ego = f.get("input.ego").unwrap();
    let hist = ego.shape[1];
    let (ego, nbs, gt) = (
        ego.to_f64(),
        f.get("input.neighbors").unwrap().to_f64(),
        f.get("input.gt_future_states").unwrap().to_f64(),
    );
    let want = |k: &str| f.get(&format!("test.{k}")).unwrap().to_f64();
    let (w_mode, w_gap, w_plan, w_pred) = (
        want("best_mode"),
        want("best_mode_gap"),
        want("plan"),
        want("predictions"),
    );
    let (w_col, w_miss, w_pe) = (want("collision"), want("miss"), want("plan_error"));
    let (w_ade, w_fde) = (want("pred_ADE"), want("pred_FDE"));
    let dims = Dims { n, modes, t, hist };
    let (mut d_xy, mut d_h, mut d_pred, mut d_pe, mut d_ade) = (0f64, 0f64, 0f64, 0f64, 0f64);
    let mut same_modes = 0;
    for s in 0..b {
        let per = |v: &[f64], k: usize| v[s * k..(s + 1) * k].to_vec();
        let r = open_loop_metrics(
            &per(&traj, n * modes * t * 4),
            &per(&scores, n * modes),
            &per(&ego, hist * 9),
            &per(&nbs, (n - 1) * hist * 9),
            &per(&gt, n * t * 5),
            dims,
        );
        for i in 0..n {
            let (stored, gap) = (w_mode[s * n + i] as usize, w_gap[s * n + i]);
            if r.best_mode[i] == stored {
                same_modes += 1;
            } else {
                assert!(
                    gap <= 1e-5,
                    "sample {s} agent {i}: mode {} vs stored {stored} (gap {gap:.2e})",
                    r.best_mode[i]
                );
            }
        }
        let ego_same = r.best_mode[0] == w_mode[s * n] as usize;
        for (k, p) in r.plan.iter().enumerate() {
            let at = (s * t + k) * 3;
            d_xy = d_xy
                .max((p[0] - w_plan[at]).abs())
                .max((p[1] - w_plan[at + 1]).abs());
            if ego_same {
                d_h = d_h.max((p[2] - w_plan[at + 2]).abs());
            }
            d_pe = d_pe.max((r.plan_error[k] - w_pe[s * t + k]).abs());
        }
        for (i, pred) in r.predictions.iter().enumerate() {
            for (k, q) in pred.iter().enumerate() {
                let at = ((s * (n - 1) + i) * t + k) * 2;
                d_pred = d_pred
                    .max((q[0] - w_pred[at]).abs())
                    .max((q[1] - w_pred[at + 1]).abs());
            }
        }
        d_ade = d_ade
            .max((r.pred_ade - w_ade[s]).abs())
            .max((r.pred_fde - w_fde[s]).abs());
        assert_eq!(r.collision, w_col[s] > 0.5, "sample {s}: collision");
        assert_eq!(r.miss, w_miss[s] > 0.5, "sample {s}: miss");
    }
    eprintln!(
        "test.*: {same_modes} of {} argmax modes equal the stored ones; max |dev| plan xy {d_xy:.2e}, heading {d_h:.2e}, predictions {d_pred:.2e}, plan_error {d_pe:.2e}, pred ADE/FDE {d_ade:.2e}; collision and miss equal",
        b * n
    );
    assert!(
        d_xy <= 2e-4 && d_pred <= 2e-4 && d_pe <= 2e-4,
        "selected trajectories"
    );
    assert!(d_h <= 1e-3, "plan heading {d_h:.2e}");
    assert!(d_ade <= 1e-4, "pred ADE/FDE {d_ade:.2e}");
}
