//! Eval-mode forward of the official GameFormer (`GameFormerConfig::official()`, weights
//! `gf_seed0` loaded strictly by their PyTorch names) on the fixture's own `input.*` (scenario
//! 637f20cafde22ff8, B = 7) against every `enc.*` and `dec.*` tensor of the official code
//! (`shared/data/gameformer/README.md` sections 4.2, 4.3 and 7), on the CPU backend.
//!
//! Tolerances: README section 7 gives per tensor the official code's own float32 noise (max
//! |f32 - f64|) and a suggested atol of 4 to 15 times it (larger where the lane features of up to
//! ~100 m pass unnormalised layers, and for `future_encoding`, whose clamped atan2 heading on the
//! nearly stationary untrained trajectories amplifies rounding). An independent float32
//! implementation has noise of the same size from other summation orders, so we use those atol
//! values (`gf_support::NOISE`). `enc.masks` must be equal. The mode-specific part of every level
//! (trajectories and scores minus their mean over the 6 modes, README 6: the modes collapse to
//! 1e-4 m at level 4) is compared on its own with atol 1e-5 / 3e-6.
//!
//! Largest deviations seen (CPU backend, f32), max |ours - official| (times the README noise):
//! - `enc.ego_lstm_out` 6.7e-8 (0.8), `enc.actor_lstm_out` 1.6e-7 (1.3), `enc.encoded_actors`
//!   2.4e-7 (1.4); `enc.lane_points.b0a0` 1.2e-5 (1.8), `enc.lanes_segmented` 1.4e-5 (1.8);
//!   crosswalks 0 (bit-equal); `enc.fusion_layer0_out` 3.8e-6 (1.6), `enc.encodings` 2.9e-6
//!   (1.4); `enc.masks` equal;
//! - `dec.level0.query` 1.9e-6 (1.5); `content` <= 4.8e-6 (2.1); `interactions` <= 1.9e-6 (1.3),
//!   minus the mode mean <= 2.5e-6 (1.8); `scores` <= 8.7e-7 (2.0), mode-centred <= 5.6e-7 (1.3);
//!   `future_encoding` <= 6.3e-5 (2.7 at level 1); `futures_pooled` <= 3.0e-6 (3.3);
//!   `interaction` <= 8.2e-6 (2.9).
//!
//! So every tensor is within 3.3 times the official code's own f32 noise, and at least 3.4 times
//! inside its tolerance (the closest: the level-4 scores, 3.4 times).
//!
//! The comparison can fail: `perturbed_weight_fails` adds 1e-4 to the ego LSTM's first input
//! weights and 1e-3 to the level-4 trajectory-head bias and checks that the ego LSTM output (seen
//! 500 x its tolerance), the encodings (21 x) and the level-4 trajectories leave their tolerances
//! by more than 5 times.

mod gf_support;

use std::path::Path;

use ptr_backend_cpu::CpuBackend;
use ptr_backend_wgpu::{available_or_skip, WgpuBackend};
use ptr_core::nn::Module;
use ptr_core::record::{read_safetensors, HostData, HostTensor, TensorFile};
use ptr_models::models::gameformer::official::{load_official_state_dict, map_official};
use ptr_models::models::gameformer::trace::official_outputs;
use ptr_models::models::gameformer::{GameFormerConfig, GameFormerInput};

use gf_support as g;

type Cpu = CpuBackend<f32>;

fn run<B: ptr_core::prelude::Backend>(
    m: &ptr_models::models::gameformer::GameFormer<B>,
    f: &TensorFile,
) -> std::collections::BTreeMap<String, HostTensor> {
    let out = m.try_forward(&g::input::<B>(f)).expect("fixture fits");
    official_outputs(&out)
}

/// Every `enc.*` / `dec.*` tensor of `got` within `scale` times its tolerance of the fixture.
fn check(got: &std::collections::BTreeMap<String, HostTensor>, f: &TensorFile, scale: f64) {
    let names = g::compared_names(f);
    assert_eq!(names.len(), 38, "enc.* and dec.* tensors of the fixture");
    for name in &names {
        let want = f.get(name).unwrap();
        let ours = got
            .get(name)
            .unwrap_or_else(|| panic!("our trace lacks `{name}`"));
        if name == "enc.masks" {
            assert_eq!(ours.shape, want.shape, "enc.masks: shape");
            assert_eq!(ours.to_f64(), want.to_f64(), "enc.masks differ");
            eprintln!("enc.masks: equal");
            continue;
        }
        let (noise, tol) = g::noise_of(name);
        g::assert_within(name, ours, want, noise, scale * tol);
    }
    for k in 0..=4 {
        for (what, (noise, tol)) in [("interactions", g::CENTERED), ("scores", (4.3e-7, 3e-6))] {
            let name = format!("dec.level{k}.{what}");
            g::assert_within(
                &format!("{name} minus mode mean"),
                &g::mode_centred(&got[&name]),
                &g::mode_centred(f.get(&name).unwrap()),
                noise,
                scale * tol,
            );
        }
    }
}

#[test]
fn cpu_forward_matches_official() {
    let Some((w, f)) = g::fixtures() else { return };
    let m = g::official_model::<Cpu>(&w);
    check(&run(&m, &f), &f, 1.0);
}

/// The same forward on wgpu (lavapipe in CI) on the fixture's first `WGPU_SAMPLES` samples (all 7
/// took 5.4 min on lavapipe; samples are independent in eval mode). Its kernels sum in other
/// orders again (tiled GEMMs, workgroup reductions, WGSL `exp` / `tanh` in the LSTM gates), so
/// the tolerances are twice the CPU's (`WGPU_SCALE`), as the MTR parity test allows twice its
/// CPU factor.
#[test]
fn wgpu_forward_matches_official() {
    let Some((w, f)) = g::fixtures() else { return };
    if !available_or_skip("official GameFormer forward on wgpu") {
        return;
    }
    let f = g::first_samples(&f, WGPU_SAMPLES);
    let m = g::official_model::<WgpuBackend>(&w);
    check(&run(&m, &f), &f, WGPU_SCALE);
}

const WGPU_SAMPLES: usize = 1;

/// wgpu's tolerances relative to the CPU's (`wgpu_forward_matches_official`).
const WGPU_SCALE: f64 = 2.0;

/// Adds `delta` to every value of state_dict tensor `key`.
fn perturb(sd: &mut TensorFile, key: &str, delta: f32) {
    let t = sd
        .tensors
        .get_mut(key)
        .unwrap_or_else(|| panic!("no `{key}`"));
    let HostData::F32(v) = &mut t.data else {
        panic!("{key} is not F32")
    };
    for x in v.iter_mut() {
        *x += delta;
    }
}

/// The comparison can fail: 1e-4 added to the ego LSTM's `weight_ih_l0` must push the ego LSTM
/// output and the encodings outside their tolerances, and 1e-3 added to the last level's
/// trajectory-head bias the level-4 trajectories (the encoder perturbation alone moves them by
/// only 8.6e-6: the collapsed decoder damps it).
#[test]
fn perturbed_weight_fails() {
    let Some((w, f)) = g::fixtures() else { return };
    let mut sd = read_safetensors(&w).unwrap();
    perturb(&mut sd, "encoder.ego_encoder.motion.weight_ih_l0", 1e-4);
    perturb(
        &mut sd,
        "decoder.interaction_stage.3.decoder.gaussian.3.bias",
        1e-3,
    );
    let m = g::model_from_tensors::<Cpu>(sd.tensors);
    let got = run(&m, &f);
    for name in [
        "enc.ego_lstm_out",
        "enc.encodings",
        "dec.level4.interactions",
    ] {
        let (_, tol) = g::noise_of(name);
        let (dev, _) = g::max_dev(name, &got[name], f.get(name).unwrap());
        eprintln!("{name} perturbed: {dev:.3e} = {:.1} x tolerance", dev / tol);
        assert!(dev > 5.0 * tol, "{name}: the perturbation must show");
    }
}

/// A missing, mis-shaped or extra tensor, an untied FutureEncoder copy or a wrong index buffer is
/// an error naming the tensor.
#[test]
fn strict_load_names_bad_tensors() {
    let Some((w, _)) = g::fixtures() else { return };
    let sd = read_safetensors(&w).unwrap();
    let load = |edit: &dyn Fn(&mut std::collections::BTreeMap<String, HostTensor>)| {
        let mut t = sd.tensors.clone();
        edit(&mut t);
        let mut m = GameFormerConfig::official()
            .init::<Cpu>(&Default::default(), 1)
            .unwrap();
        let src = Path::new("edited.safetensors");
        match map_official(t, 11, 6, src) {
            Err(e) => e.to_string(),
            Ok(mapped) => match ptr_core::record::load_tensors(
                &mut m,
                &mapped,
                ptr_core::record::LoadOptions::strict(),
                src,
            ) {
                Err(e) => e.to_string(),
                Ok(r) => panic!("the edited state_dict loaded: {r}"),
            },
        }
    };
    let lane = "encoder.lane_encoder.self_line.weight";
    let e = load(&|t| {
        t.remove(lane);
    });
    assert!(e.contains(lane) && e.contains("missing"), "{e}");
    let e = load(&|t| {
        t.insert(lane.into(), HostTensor::f32(vec![3, 128], vec![0.0; 384]));
    });
    assert!(e.contains(lane), "{e}");
    let extra = "encoder.lane_encoder.extra.weight";
    let e = load(&|t| {
        t.insert(extra.into(), HostTensor::f32(vec![1], vec![0.0]));
    });
    assert!(e.contains(extra), "{e}");
    let tied = "decoder.interaction_stage.2.future_encoder.mlp.0.bias";
    let e = load(&|t| {
        let x = t.get_mut(tied).unwrap();
        if let HostData::F32(v) = &mut x.data {
            v[0] += 1.0;
        }
    });
    assert!(e.contains(tied), "{e}");
    let buf = "decoder.initial_stage.agent";
    let e = load(&|t| {
        t.insert(
            buf.into(),
            HostTensor {
                shape: vec![11],
                data: HostData::I64(vec![0; 11]),
            },
        );
    });
    assert!(e.contains(buf), "{e}");
    // And the real file loads (every other test relies on it).
    let mut m = GameFormerConfig::official()
        .init::<Cpu>(&Default::default(), 1)
        .unwrap();
    let r = load_official_state_dict(&mut m, &w).unwrap();
    assert!(r.is_clean(), "{r}");
    assert_eq!(
        r.loaded,
        287 - 2 - 3 * 5,
        "tensors taken (tied copies and buffers not)"
    );
}

/// Bad inputs are errors naming the tensor.
#[test]
fn bad_inputs_name_the_tensor() {
    let Some((_, f)) = g::fixtures() else { return };
    let dev = Default::default();
    let src = Path::new("in.safetensors");
    let mut no_lanes = f.clone();
    no_lanes.tensors.remove("input.map_lanes");
    let e = GameFormerInput::<Cpu>::from_tensors(&no_lanes, src, &dev).unwrap_err();
    assert!(e.to_string().contains("input.map_lanes"), "{e}");
    let mut bad = f.clone();
    bad.tensors.insert(
        "input.map_crosswalks".into(),
        HostTensor::f32(vec![7, 11, 4, 100, 2], vec![0.0; 7 * 11 * 400 * 2]),
    );
    let e = GameFormerInput::<Cpu>::from_tensors(&bad, src, &dev).unwrap_err();
    assert!(e.to_string().contains("input.map_crosswalks"), "{e}");
    let mut ty = f.clone();
    let nb = ty.tensors.get_mut("input.neighbors").unwrap();
    if let HostData::F32(v) = &mut nb.data {
        v[8] = 4.0;
    }
    let e = GameFormerInput::<Cpu>::from_tensors(&ty, src, &dev).unwrap_err();
    assert!(e.to_string().contains("input.neighbors"), "{e}");
}

/// A small synthetic input: `b` samples, `n` agents, 2 lanes of 20 points, 1 crosswalk of 20.
fn synthetic_input(b: usize, n: usize, t: usize) -> GameFormerInput<Cpu> {
    use ptr_core::prelude::Tensor;
    let dev = Default::default();
    let mut ego = vec![0f32; b * t * 9];
    let mut nb = vec![0f32; b * (n - 1) * t * 9];
    for (k, row) in ego
        .chunks_exact_mut(9)
        .chain(nb.chunks_exact_mut(9))
        .enumerate()
    {
        let s = k as f32;
        row[..8].copy_from_slice(&[0.3 * s, 0.1 * s, 0.01 * s, 3.0, 0.2, 4.5, 1.9, 1.5]);
    }
    for (k, row) in nb.chunks_exact_mut(9).enumerate() {
        row[8] = (1 + (k / t) % 3) as f32;
    }
    let (nl, nc, p) = (2, 1, 20);
    let mut lanes = vec![0f32; b * n * nl * p * 16];
    for (k, row) in lanes.chunks_exact_mut(16).enumerate() {
        let s = k as f32;
        row[..10].copy_from_slice(&[
            1.0 + s,
            0.5,
            0.1,
            1.0 + s,
            2.0,
            0.1,
            1.0 + s,
            -1.5,
            0.1,
            13.4,
        ]);
        row[10..].copy_from_slice(&[2.0, 6.0, 9.0, 3.0, 1.0, (k % 2) as f32]);
    }
    let cws: Vec<f32> = (0..b * n * nc * p * 3)
        .map(|k| 1.0 + 0.1 * k as f32)
        .collect();
    GameFormerInput {
        ego: Tensor::from_vec(ego, [b, t, 9], &dev),
        neighbors: Tensor::from_vec(nb, [b, n - 1, t, 9], &dev),
        map_lanes: Tensor::from_vec(lanes, [b, n, nl, p, 16], &dev),
        map_crosswalks: Tensor::from_vec(cws, [b, n, nc, p, 3], &dev),
        reachable_lanes: None,
    }
}

/// Checkpoint round trip of a small non-official config: saved and loaded back, it predicts bit
/// for bit; a config that does not fit the weights is an error naming a tensor.
#[test]
fn checkpoint_round_trip_small_config() {
    use ptr_models::models::gameformer::checkpoint_io::{load_gameformer, save_gameformer};
    let cfg = GameFormerConfig {
        d_model: 32,
        n_heads: 4,
        d_ffn: 64,
        encoder_layers: 2,
        levels: 2,
        modes: 3,
        neighbors: 3,
        future_len: 8,
        map_points: 20,
        segment: 10,
        dropout: 0.1,
        shared_fusion: false,
        query_residual: false,
        kinematic_anchor: false,
        components: Default::default(),
    };
    // The lite's switches and PTR's components round-trip too (config and `components.*`).
    let ptr_lite = ptr_models::models::gameformer::planning::ptr_gameformer(GameFormerConfig {
        shared_fusion: true,
        query_residual: true,
        kinematic_anchor: true,
        ..cfg.clone()
    });
    let m = ptr_lite.init::<Cpu>(&Default::default(), 7).unwrap().eval();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("model.safetensors");
    save_gameformer(&m, &p).unwrap();
    let back = load_gameformer::<Cpu>(&p, &Default::default())
        .unwrap()
        .eval();
    assert_eq!(back.config, ptr_lite);
    let mut input = synthetic_input(2, 4, 5);
    let e = m.try_forward(&input).unwrap_err().to_string();
    assert!(e.contains("reachable_lanes"), "{e}");
    // Three reachable lanes of 20 points per sample (the lane component's 9 channels).
    use ptr_core::prelude::{BoolTensor, Tensor};
    let dev = Default::default();
    let lanes: Vec<f32> = (0..2 * 3 * 20 * 9)
        .map(|i| ((i % 17) as f32 - 8.0) * 0.5)
        .collect();
    input.reachable_lanes = Some((
        Tensor::from_vec(lanes, [2, 3, 20, 9], &dev),
        BoolTensor::from_vec(vec![true; 2 * 3 * 20], [2, 3, 20], &dev),
        Tensor::zeros([2, 3, 3], &dev),
    ));
    let (a, b) = (
        m.try_forward(&input).unwrap(),
        back.try_forward(&input).unwrap(),
    );
    for (x, y) in a.levels.iter().zip(&b.levels) {
        assert_eq!(x.interactions.to_vec_f32(), y.interactions.to_vec_f32());
        assert_eq!(
            x.extra.as_ref().map(|e| e.to_vec_f32()),
            y.extra.as_ref().map(|e| e.to_vec_f32())
        );
    }
    let m = cfg.init::<Cpu>(&Default::default(), 7).unwrap().eval();
    let input = synthetic_input(2, 4, 5);
    let a = official_outputs(&m.try_forward(&input).unwrap());
    assert_eq!(a["dec.level2.interactions"].shape, vec![2, 4, 3, 8, 4]);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("model.safetensors");
    save_gameformer(&m, &p).unwrap();
    let back = load_gameformer::<Cpu>(&p, &Default::default())
        .unwrap()
        .eval();
    assert_eq!(back.config, cfg);
    let b = official_outputs(&back.try_forward(&input).unwrap());
    for (k, v) in &a {
        assert_eq!(v, &b[k], "{k} after the round trip");
    }
    // Another width in the config beside the same weights.
    let mut wide = cfg.clone();
    wide.d_ffn = 128;
    ptr_core::record::save_config(&wide, ptr_core::record::config_path(&p)).unwrap();
    let e = load_gameformer::<Cpu>(&p, &Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("linear1.weight"), "{e}");
    // An input with another number of agents is an error naming it.
    let e = m
        .try_forward(&synthetic_input(1, 3, 5))
        .unwrap_err()
        .to_string();
    assert!(e.contains("agents"), "{e}");
}

/// The lite's kinematic anchor: the same weights with `kinematic_anchor` give level-0 means that
/// differ from the official ones by exactly each agent's constant-velocity displacement
/// `v (s + 1) 0.1` (f32 rounding of the sums: 1e-5 m on values of tens of metres), and the same
/// log-sigmas and scores.
#[test]
fn kinematic_anchor_adds_the_constant_velocity_rollout() {
    let cfg = GameFormerConfig {
        d_model: 32,
        n_heads: 4,
        d_ffn: 64,
        encoder_layers: 1,
        levels: 1,
        modes: 3,
        neighbors: 3,
        future_len: 8,
        map_points: 20,
        segment: 10,
        dropout: 0.0,
        ..GameFormerConfig::lite()
    };
    let plain = GameFormerConfig {
        kinematic_anchor: false,
        ..cfg.clone()
    };
    let input = synthetic_input(2, 4, 5);
    let level0 = |c: &GameFormerConfig| {
        let m = c.init::<Cpu>(&Default::default(), 3).unwrap().eval();
        let out = m.try_forward(&input).unwrap();
        (
            out.levels[0].interactions.to_vec_f32(),
            out.levels[0].scores.to_vec_f32(),
        )
    };
    let ((a, sa), (p, sp)) = (level0(&cfg), level0(&plain));
    assert_eq!(sa, sp, "scores");
    // Every synthetic history row has v = (3.0, 0.2) (`synthetic_input`).
    let t = 8;
    let mut worst = 0f32;
    for (k, (x, y)) in a.chunks_exact(4).zip(p.chunks_exact(4)).enumerate() {
        let s = (k % t) as f32;
        let want = [3.0 * (s + 1.0) * 0.1, 0.2 * (s + 1.0) * 0.1, 0.0, 0.0];
        for c in 0..4 {
            worst = worst.max((x[c] - y[c] - want[c]).abs());
        }
    }
    assert!(worst < 1e-5, "max deviation from the rollout {worst:e}");
}
