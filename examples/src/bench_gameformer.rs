//! GameFormer benchmark section (issue 17 item 6; DESIGN.md section 11): the official config
//! (15.06 M parameters, 6 encoder layers, 4 interaction levels) with the official seed-0 weights on
//! the first 4 samples of the fixture's real scenario (`shared/data/gameformer/`): eval forward,
//! and one training step (training-mode forward with dropout, `level_k_loss`, backward, AdamW at
//! the official lr 1e-4). Median of 3 runs after 1 warm-up (a step takes seconds). Without the
//! fixture the section reports `gameformer_skipped`. The official PyTorch code's times on this
//! machine (issue 17: 1.24 s eval, 4.0-4.4 s training step at batch 4, 2 threads) are not
//! re-measured here: its source is not in the project, so the bench prints ours only.
//!
//! GameFormer-lite (`GameFormerConfig::lite`, fresh seed-0 weights: the shapes, not the values,
//! set the time) and PTR-GameFormer-lite run the same two measurements on the same inputs
//! (`gameformer_lite_*`, `gameformer_ptr_lite_*`, with the ratio to the official config's time).

use std::path::Path;
use std::time::Instant;

use ptr_core::prelude::*;
use ptr_core::record::read_safetensors;
use ptr_models::models::gameformer::loss::level_k_loss;
use ptr_models::models::gameformer::official::load_official_state_dict;
use ptr_models::models::gameformer::planning::ptr_gameformer;
use ptr_models::models::gameformer::{GameFormer, GameFormerConfig, GameFormerInput};
use ptr_models::scenario::fixtures::require_fixture;

/// The batch of the PyTorch figures.
pub const BATCH: usize = 4;

/// The median of 3 timed runs of `f` after 1 warm-up, in ms (whole-model sections: a run
/// takes seconds).
pub fn median_ms(mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..3)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(|a, b| a.total_cmp(b));
    t[1]
}

fn first<B: Backend, const D: usize>(t: &Tensor<B, D>) -> Tensor<B, D> {
    t.narrow(0, 0, BATCH.min(t.dims()[0]))
}

fn load<B: Backend>(weights: &Path) -> Result<GameFormer<B>, String> {
    let mut m: GameFormer<B> = GameFormerConfig::official()
        .init(&B::Device::default(), 0)
        .map_err(|e| e.to_string())?;
    load_official_state_dict(&mut m, weights).map_err(|e| e.to_string())?;
    Ok(m)
}

/// `gameformer_eval_forward_ms`, `gameformer_train_step_ms` (batch 4) and
/// `gameformer_params`, or `gameformer_skipped` with the reason.
pub fn bench_gameformer<B: AutodiffBackend>() -> Vec<(String, serde_json::Value)> {
    match run::<B>() {
        Ok(v) => v,
        Err(why) => vec![("gameformer_skipped".into(), why.into())],
    }
}

fn run<B: AutodiffBackend>() -> Result<Vec<(String, serde_json::Value)>, String> {
    let (Some(weights), Some(scene)) = (
        require_fixture("gameformer/gf_seed0.safetensors"),
        require_fixture("gameformer/637f20cafde22ff8.safetensors"),
    ) else {
        return Err("shared/data/gameformer fixture not found".into());
    };
    let file = read_safetensors(&scene).map_err(|e| e.to_string())?;
    let device = B::Device::default();
    let full =
        GameFormerInput::<B>::from_tensors(&file, &scene, &device).map_err(|e| e.to_string())?;
    let input = GameFormerInput {
        ego: first(&full.ego),
        neighbors: first(&full.neighbors),
        map_lanes: first(&full.map_lanes),
        map_crosswalks: first(&full.map_crosswalks),
        reachable_lanes: None,
    };
    let gt: Tensor<B, 4> = first(
        &file
            .get("input.gt_future_states")
            .ok_or("fixture lacks input.gt_future_states")?
            .to_tensor(&device),
    );
    let batch = input.batch();

    let eval = load::<B::Inner>(&weights)?.eval();
    let eval_input = GameFormerInput::<B::Inner> {
        ego: input.ego.inner(),
        neighbors: input.neighbors.inner(),
        map_lanes: input.map_lanes.inner(),
        map_crosswalks: input.map_crosswalks.inner(),
        reachable_lanes: None,
    };
    let eval_ms = median_ms(|| {
        let out = eval.forward(&eval_input);
        let _ = out.levels.last().map(|l| l.scores.to_vec_f64());
    });

    let model = load::<B>(&weights)?;
    let params = model.num_params();
    let train_ms = train_step_ms(model, &input, &gt);
    let mut out = vec![
        ("gameformer_batch".into(), batch.into()),
        ("gameformer_params".into(), params.into()),
        ("gameformer_eval_forward_ms".into(), eval_ms.into()),
        ("gameformer_train_step_ms".into(), train_ms.into()),
    ];
    let lite = GameFormerConfig::lite();
    for (name, cfg) in [("lite", lite.clone()), ("ptr_lite", ptr_gameformer(lite))] {
        let m: GameFormer<B> = cfg.init(&device, 0).map_err(|e| e.to_string())?;
        // The PTR variant's collision / dynamics terms are not in this step (they need the
        // targets' validity): its time is the model's (commands, lanes, wider heads) with
        // level_k_loss, on BENCH_LANES synthetic reachable lanes per sample.
        let params = m.num_params();
        let eval = cfg
            .init::<B::Inner>(&Default::default(), 0)
            .map_err(|e| e.to_string())?
            .eval();
        let with_lanes = |i: &GameFormerInput<B::Inner>| GameFormerInput {
            reachable_lanes: cfg
                .components
                .reachable_lanes()
                .map(|_| synthetic_lanes(batch, &Default::default())),
            ..i.clone()
        };
        let (e_in, t_in) = (
            with_lanes(&eval_input),
            GameFormerInput {
                reachable_lanes: cfg
                    .components
                    .reachable_lanes()
                    .map(|_| synthetic_lanes(batch, &device)),
                ..input.clone()
            },
        );
        let e_ms = median_ms(|| {
            let o = eval.forward(&e_in);
            let _ = o.levels.last().map(|l| l.scores.to_vec_f64());
        });
        let t_ms = train_step_ms(m, &t_in, &gt);
        out.extend([
            (format!("gameformer_{name}_params"), params.into()),
            (format!("gameformer_{name}_eval_forward_ms"), e_ms.into()),
            (format!("gameformer_{name}_train_step_ms"), t_ms.into()),
            (
                format!("gameformer_{name}_eval_ratio"),
                (e_ms / eval_ms).into(),
            ),
            (
                format!("gameformer_{name}_train_ratio"),
                (t_ms / train_ms).into(),
            ),
        ]);
    }
    Ok(out)
}

/// Reachable lanes per sample in the PTR-lite measurements (the lane search keeps up to 192).
pub const BENCH_LANES: usize = 64;

/// `BENCH_LANES` lanes of 20 points with the lane component's 9 channels, all valid.
fn synthetic_lanes<B: Backend>(
    b: usize,
    device: &B::Device,
) -> (Tensor<B, 4>, BoolTensor<B, 3>, Tensor<B, 3>) {
    let (l, p) = (BENCH_LANES, 20);
    let v: Vec<f32> = (0..b * l * p * 9)
        .map(|i| ((i % 23) as f32 - 11.0) * 0.7)
        .collect();
    (
        Tensor::from_vec(v, [b, l, p, 9], device),
        BoolTensor::from_vec(vec![true; b * l * p], [b, l, p], device),
        Tensor::zeros([b, l, 3], device),
    )
}

/// One training step (training-mode forward, `level_k_loss`, backward, AdamW at 1e-4), median.
fn train_step_ms<B: AutodiffBackend>(
    model: GameFormer<B>,
    input: &GameFormerInput<B>,
    gt: &Tensor<B, 4>,
) -> f64 {
    let mut model = model.train().require_grad();
    let mut opt = AdamW::new(AdamWConfig::default());
    median_ms(|| {
        let out = model.forward(input);
        let loss = level_k_loss(&out.levels, gt, None);
        let grads = loss.total.backward();
        opt.step(1e-4, &mut model, &grads);
    })
}
