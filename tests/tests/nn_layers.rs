//! Behaviour of the nn layers beyond gradients: PyTorch-style paths and init, masking invariance
//! (padding with garbage changes nothing), local attention against dense attention restricted to
//! the neighbours, k-NN lists against brute force, dropout and mode switching, and that every
//! parameter of a stacked encoder gets a finite non-zero gradient.

mod nn_common;

use nn_common::*;
use ptr_core::nn::transformer::{Attend, EncoderConfig, EncoderLayerConfig};
use ptr_core::nn::{
    knn_neighbours, AutodiffModule, BatchNormConfig, Dropout, EmbeddingConfig, LinearConfig,
    MhaConfig, MlpConfig, Module, PolylineEncoderConfig,
};
use ptr_core::tensor::{attention, BoolTensor, IntTensor, Mask, Tensor};
use rand::rngs::StdRng;
use rand::SeedableRng;

fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

#[test]
fn mlp_paths_follow_pytorch_sequential() {
    let m = MlpConfig::new(9, &[64, 64, 32]).init::<Cpu>(&dev(), &mut rng(0));
    let paths: Vec<String> = m.param_shapes().into_iter().map(|(p, _)| p).collect();
    assert_eq!(
        paths,
        [
            "0.weight", "1.weight", "1.bias", "3.weight", "4.weight", "4.bias", "6.weight",
            "6.bias"
        ]
    );
    assert_eq!(
        m.buffer_paths(),
        [
            "1.running_mean",
            "1.running_var",
            "4.running_mean",
            "4.running_var"
        ]
    );
    let no_norm = MlpConfig::new(2, &[8, 8])
        .with_norm(false)
        .with_ret_before_act(false);
    let m = no_norm.init::<Cpu>(&dev(), &mut rng(0));
    let paths: Vec<String> = m.param_shapes().into_iter().map(|(p, _)| p).collect();
    assert_eq!(paths, ["0.weight", "0.bias", "2.weight", "2.bias"]);
}

#[test]
fn polyline_encoder_param_count_matches_mtr_agent_encoder() {
    // MTR agent encoder (mtr.md 2.2): pre [30->256 BN], mlps [512->256 BN, 256->256 BN],
    // out [256->256 ReLU, 256->256]: 8192 + 197632 + 131584 parameters.
    let m = PolylineEncoderConfig::new(30, 256, 3, 1)
        .with_d_out(256)
        .init::<Cpu>(&dev(), &mut rng(0));
    assert_eq!(m.num_params(), 8192 + 197_632 + 131_584);
    let names: Vec<String> = m.param_shapes().into_iter().map(|(p, _)| p).collect();
    assert!(names.contains(&"pre_mlps.1.weight".to_string()));
    assert!(names.contains(&"out_mlps.2.bias".to_string()));
}

#[test]
fn init_follows_pytorch_defaults() {
    let l = LinearConfig::new(50, 20).init::<Cpu>(&dev(), &mut rng(1));
    let bound = 1.0 / 50f64.sqrt();
    let w = l.weight.val().to_vec_f64();
    assert!(w.iter().all(|v| v.abs() <= bound));
    // Uniform on [-b, b]: the spread fills the range.
    assert!(w.iter().cloned().fold(0.0, f64::max) > 0.9 * bound);
    assert!(l
        .bias
        .as_ref()
        .unwrap()
        .val()
        .to_vec_f64()
        .iter()
        .all(|v| v.abs() <= bound));
    let mha = MhaConfig::new(16, 4).init::<Cpu>(&dev(), &mut rng(2));
    let xb = (6.0f64 / (16.0 + 48.0)).sqrt();
    let w = mha.in_proj_weight.val().to_vec_f64();
    assert!(w.iter().all(|v| v.abs() <= xb) && w.iter().cloned().fold(0.0, f64::max) > 0.9 * xb);
    assert!(mha
        .in_proj_bias
        .val()
        .to_vec_f64()
        .iter()
        .all(|&v| v == 0.0));
    assert!(mha
        .out_proj
        .bias
        .as_ref()
        .unwrap()
        .val()
        .to_vec_f64()
        .iter()
        .all(|&v| v == 0.0));
    let paths: Vec<String> = mha.param_shapes().into_iter().map(|(p, _)| p).collect();
    assert_eq!(
        paths,
        [
            "in_proj_weight",
            "in_proj_bias",
            "out_proj.weight",
            "out_proj.bias"
        ]
    );
    // Seeded: the same seed gives the same weights.
    let again = MhaConfig::new(16, 4).init::<Cpu>(&dev(), &mut rng(2));
    assert_eq!(
        again.in_proj_weight.val().to_vec(),
        mha.in_proj_weight.val().to_vec()
    );
    let e = EmbeddingConfig::new(4, 3)
        .with_padding_idx(2)
        .init::<Cpu>(&dev(), &mut rng(3));
    assert_eq!(e.weight.val().narrow(0, 2, 1).to_vec_f64(), vec![0.0; 3]);
}

#[test]
fn masked_batch_norm_and_mlp_ignore_garbage_rows() {
    let x = rand_vec(6 * 4, -2.0, 2.0, 5);
    let run = |pad: bool| {
        let m = MlpConfig::new(4, &[5, 3]).init::<Cpu>(&dev(), &mut rng(4));
        let mut rows = Vec::new();
        let mut valid = Vec::new();
        for r in 0..6 {
            if pad && r % 2 == 0 {
                rows.extend_from_slice(&[f64::NAN, 1e30, -7.0, f64::INFINITY]);
                valid.push(false);
            }
            rows.extend_from_slice(&x[r * 4..r * 4 + 4]);
            valid.push(true);
        }
        let n = valid.len();
        let xt = Tensor::<Cpu, 2>::from_vec(rows, [n, 4], &dev());
        let vm = BoolTensor::<Cpu, 2>::from_vec(valid.clone(), [n, 1], &dev());
        let y = m.forward_masked(&xt, Some(&vm)).to_vec_f64();
        let mut yv = Vec::new();
        for (i, &ok) in valid.iter().enumerate() {
            if ok {
                yv.extend_from_slice(&y[i * 3..i * 3 + 3]);
            } else {
                assert_eq!(&y[i * 3..i * 3 + 3], &[0.0; 3], "padded rows are zero");
            }
        }
        let bn = m.layers[0].norm.as_ref().unwrap();
        (
            yv,
            bn.running_mean.get().to_vec_f64(),
            bn.running_var.get().to_vec_f64(),
        )
    };
    let (a, am, av) = run(false);
    let (b, bm, bv) = run(true);
    assert_close("valid rows", &b, &a, 1e-6, 1e-6);
    assert_close("running mean", &bm, &am, 1e-6, 1e-7);
    assert_close("running var", &bv, &av, 1e-6, 1e-7);
}

#[test]
fn batch_norm_eval_uses_running_stats_and_no_valid_row_keeps_them() {
    let bn = BatchNormConfig::new(2).init::<Cpu>(&dev());
    let x = Tensor::<Cpu, 2>::from_vec(vec![1.0, 2.0, 3.0, 6.0], [2, 2], &dev());
    let _ = bn.forward(&x);
    // mean (2, 4), unbiased var (2, 8): running = 0.9 * init + 0.1 * batch.
    assert_close(
        "rm",
        &bn.running_mean.get().to_vec_f64(),
        &[0.2, 0.4],
        1e-6,
        1e-7,
    );
    assert_close(
        "rv",
        &bn.running_var.get().to_vec_f64(),
        &[1.1, 1.7],
        1e-6,
        1e-7,
    );
    let none = BoolTensor::<Cpu, 2>::from_vec(vec![false, false], [2, 1], &dev());
    let _ = bn.forward_masked(&x, Some(&none));
    assert_close(
        "rm kept",
        &bn.running_mean.get().to_vec_f64(),
        &[0.2, 0.4],
        1e-6,
        1e-7,
    );
    let bn = bn.eval();
    let y = bn.forward(&x).to_vec_f64();
    let want = [
        (1.0 - 0.2) / (1.1f64 + 1e-5).sqrt(),
        (2.0 - 0.4) / (1.7f64 + 1e-5).sqrt(),
        (3.0 - 0.2) / (1.1f64 + 1e-5).sqrt(),
        (6.0 - 0.4) / (1.7f64 + 1e-5).sqrt(),
    ];
    assert_close("eval", &y, &want, 1e-5, 1e-6);
}

#[test]
fn polyline_encoder_ignores_padding() {
    let enc = |seed| {
        PolylineEncoderConfig::new(3, 8, 3, 1)
            .with_d_out(5)
            .init::<Cpu>(&dev(), &mut rng(seed))
    };
    let x = rand_vec(2 * 3 * 4 * 3, -1.0, 1.0, 6);
    let valid: Vec<bool> = (0..24).map(|i| i % 3 != 2 && i < 20).collect();
    let a = enc(7).forward(
        &Tensor::from_vec(x.clone(), [2, 3, 4, 3], &dev()),
        &BoolTensor::from_vec(valid.clone(), [2, 3, 4], &dev()),
    );
    // Same data with 2 extra garbage points per polyline and one garbage polyline per sample.
    let mut xp = Vec::new();
    let mut vp = Vec::new();
    for s in 0..2 {
        for p in 0..4 {
            for t in 0..6 {
                if p < 3 && t < 4 {
                    let i = (s * 3 + p) * 4 + t;
                    xp.extend_from_slice(&x[i * 3..i * 3 + 3]);
                    vp.push(valid[i]);
                } else {
                    xp.extend_from_slice(&[1e20, f64::NAN, -5.0]);
                    vp.push(false);
                }
            }
        }
    }
    let b = enc(7).forward(
        &Tensor::from_vec(xp, [2, 4, 6, 3], &dev()),
        &BoolTensor::from_vec(vp, [2, 4, 6], &dev()),
    );
    let bv = b.slice(&[0..2, 0..3]).to_vec_f64();
    assert_close("polyline outputs", &bv, &a.to_vec_f64(), 1e-5, 1e-6);
    assert_eq!(b.slice(&[0..2, 3..4]).to_vec_f64(), vec![0.0; 10]);
}

#[test]
fn knn_neighbours_match_brute_force() {
    let (b, n, k) = (2, 9, 4);
    let pos = rand_vec(b * n * 3, -10.0, 10.0, 8);
    let valid: Vec<bool> = (0..b * n).map(|i| i % 4 != 1).collect();
    let nb = knn_neighbours(
        &Tensor::<Cpu, 3>::from_vec(pos.clone(), [b, n, 3], &dev()),
        &BoolTensor::from_vec(valid.clone(), [b, n], &dev()),
        k,
    )
    .to_vec();
    for s in 0..b {
        for i in 0..n {
            let row = &nb[(s * n + i) * k..(s * n + i + 1) * k];
            if !valid[s * n + i] {
                assert!(row.iter().all(|&j| j == -1));
                continue;
            }
            let d = |j: usize| -> f64 {
                (0..3)
                    .map(|c| (pos[(s * n + i) * 3 + c] - pos[(s * n + j) * 3 + c]).powi(2))
                    .sum()
            };
            let mut cand: Vec<usize> = (0..n).filter(|&j| valid[s * n + j]).collect();
            cand.sort_by(|&a, &b| d(a).partial_cmp(&d(b)).unwrap());
            let want: Vec<i64> = cand.iter().take(k).map(|&j| j as i64).collect();
            assert_eq!(row, &want[..], "sample {s} token {i}");
            assert_eq!(row[0], i as i64, "a token is its own nearest neighbour");
        }
    }
    // Fewer valid tokens than k: the lists are padded with -1.
    let few = knn_neighbours(
        &Tensor::<Cpu, 3>::from_vec(vec![0.0; 9], [1, 3, 3], &dev()),
        &BoolTensor::from_vec(vec![true, true, false], [1, 3], &dev()),
        5,
    )
    .to_vec();
    assert_eq!(&few[..5], &[0, 1, -1, -1, -1]);
}

#[test]
fn local_attention_equals_dense_attention_over_neighbours() {
    let (b, n, d, h, k) = (2, 7, 8, 2, 3);
    let mha = MhaConfig::new(d, h).init::<Cpu>(&dev(), &mut rng(9));
    let pos = Tensor::<Cpu, 3>::from_vec(rand_vec(b * n * 3, -3.0, 3.0, 10), [b, n, 3], &dev());
    let validv: Vec<bool> = (0..b * n).map(|i| i != 3 && i != 12).collect();
    let valid = BoolTensor::<Cpu, 2>::from_vec(validv.clone(), [b, n], &dev());
    let nb = knn_neighbours(&pos, &valid, k);
    let x = Tensor::<Cpu, 3>::from_vec(rand_vec(b * n * d, -1.0, 1.0, 11), [b, n, d], &dev());
    let local = mha.forward_local(&x, &x, &x, &nb);
    // Dense attention with an additive mask that keeps exactly the neighbours.
    let nbv = nb.to_vec();
    let mut add = vec![f64::NEG_INFINITY; b * n * n];
    for s in 0..b {
        for i in 0..n {
            for j in 0..k {
                let t = nbv[(s * n + i) * k + j];
                if t >= 0 {
                    add[(s * n + i) * n + t as usize] = 0.0;
                }
            }
        }
    }
    let add = Tensor::<Cpu, 4>::from_vec(add, [b, 1, n, n], &dev());
    let heads = |t: Tensor<Cpu, 3>| ptr_core::nn::attention::split_heads(&t, h);
    let ctx = attention(
        &heads(mha.project(&x, 0)),
        &heads(mha.project(&x, 1)),
        &heads(mha.project(&x, 2)),
        Mask::Additive(&add),
        None,
    );
    let dense = mha
        .out_proj
        .forward(&ptr_core::nn::attention::merge_heads(&ctx));
    assert_close(
        "local vs dense",
        &local.to_vec_f64(),
        &dense.to_vec_f64(),
        1e-5,
        1e-6,
    );
}

#[test]
fn dropout_is_seeded_and_off_in_eval() {
    let x = Tensor::<Cpu, 2>::ones([50, 40], &dev());
    let d = Dropout::new(0.3, &mut rng(12));
    let a = d.clone().forward(&x).to_vec_f64();
    let b = d.forward(&x).to_vec_f64();
    assert_eq!(a, b, "a clone replays the same masks");
    let zeros = a.iter().filter(|&&v| v == 0.0).count() as f64 / a.len() as f64;
    assert!((zeros - 0.3).abs() < 0.05, "drop rate {zeros}");
    assert!(a.iter().all(|&v| v == 0.0 || (v - 1.0 / 0.7).abs() < 1e-6));
    // Consecutive calls draw new masks; the rate holds on a large tensor (p = 0.1, n = 200 k: a
    // binomial std of 0.00067, the bound is 6 of them); the mask is keep_mask's.
    let big = Tensor::<Cpu, 1>::ones([200_000], &dev());
    let d = Dropout::new(0.1, &mut rng(21));
    let m1 = d
        .clone()
        .keep_mask::<Cpu, 1>([200_000], &dev())
        .unwrap()
        .to_vec_f64();
    let y1 = d.forward(&big).to_vec_f64();
    let y2 = d.forward(&big).to_vec_f64();
    assert_eq!(m1, y1, "forward multiplies by keep_mask's mask");
    assert_ne!(y1, y2, "consecutive calls draw new masks");
    let rate = y1.iter().filter(|&&v| v == 0.0).count() as f64 / y1.len() as f64;
    assert!((rate - 0.1).abs() < 0.004, "drop rate {rate} for p = 0.1");
    // The masks do not depend on the thread count (they are drawn in parallel).
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let d = Dropout::new(0.1, &mut rng(21));
    let serial = one_thread.install(|| d.forward(&big).to_vec_f64());
    assert_eq!(
        serial, y1,
        "the same seed gives the same mask on one thread"
    );
    let mut layer = EncoderLayerConfig::new(8, 2, 16)
        .with_dropout(0.5)
        .init::<Cpu>(&dev(), &mut rng(13));
    layer.set_training(false);
    assert!(!layer.dropout.is_active() && !layer.self_attn.dropout.is_active());
    let src = Tensor::<Cpu, 3>::from_vec(rand_vec(2 * 3 * 8, -1.0, 1.0, 14), [2, 3, 8], &dev());
    let y1 = layer.forward(&src, None, &Attend::Global(None)).to_vec();
    let y2 = layer.forward(&src, None, &Attend::Global(None)).to_vec();
    assert_eq!(y1, y2, "eval mode is deterministic");
}

#[test]
fn stacked_encoder_every_param_gets_a_finite_nonzero_gradient() {
    let cfg = EncoderConfig {
        layer: EncoderLayerConfig::new(8, 2, 16),
        num_layers: 2,
    };
    for local in [false, true] {
        let enc = cfg.init::<Ad>(&dev(), &mut rng(15)).require_grad();
        let (b, n) = (2, 6);
        let src = Tensor::<Ad, 3>::from_vec(rand_vec(b * n * 8, -1.0, 1.0, 16), [b, n, 8], &dev());
        let pos = Tensor::<Ad, 3>::from_vec(rand_vec(b * n * 8, -1.0, 1.0, 17), [b, n, 8], &dev());
        let validv: Vec<bool> = (0..b * n).map(|i| i != 5).collect();
        let valid = BoolTensor::<Ad, 2>::from_vec(validv.clone(), [b, n], &dev());
        let xyz = Tensor::<Ad, 3>::from_vec(rand_vec(b * n * 3, -5.0, 5.0, 18), [b, n, 3], &dev());
        let nb = knn_neighbours(&xyz, &valid, 3);
        let kpm = valid.not();
        let attend = if local {
            Attend::Local(&nb, &valid)
        } else {
            Attend::Global(Some(&kpm))
        };
        let y = enc.forward(&src, Some(&pos), &attend);
        let w = Tensor::<Ad, 3>::from_vec(rand_vec(b * n * 8, -1.0, 1.0, 19), [b, n, 8], &dev());
        let grads = y.mul(&w).sum().backward();
        let all = enc.grads_host(&grads);
        assert_eq!(all.len(), 2 * 12);
        for (path, g) in all {
            let g = g.unwrap_or_else(|| panic!("{path}: no gradient (local = {local})"));
            assert!(
                g.iter().all(|v| v.is_finite()),
                "{path}: non-finite gradient"
            );
            assert!(g.iter().any(|&v| v != 0.0), "{path}: all-zero gradient");
        }
    }
}

#[test]
fn embedding_lookup_and_padding() {
    let e = EmbeddingConfig::new(5, 2)
        .with_padding_idx(0)
        .init::<Cpu>(&dev(), &mut rng(20));
    let ids = IntTensor::<Cpu, 1>::from_vec(vec![3, 0, 3], [3], &dev());
    let y: Tensor<Cpu, 2> = e.forward(&ids);
    let w = e.weight.val().to_vec_f64();
    assert_eq!(y.to_vec_f64(), vec![w[6], w[7], 0.0, 0.0, w[6], w[7]]);
}

#[test]
fn knn_grid_matches_brute_force_on_clustered_scenes() {
    // Tokens along a few "roads" (clustered, many exact duplicates) plus scattered outliers.
    let (b, n, k) = (2, 600, 16);
    let r = rand_vec(b * n * 3, 0.0, 1.0, 21);
    let mut pos = Vec::with_capacity(b * n * 3);
    for i in 0..b * n {
        let t = r[i * 3] * 200.0 - 100.0;
        let (x, y) = match i % 4 {
            0 => (t, 3.0 * r[i * 3 + 1]),
            1 => (2.0 * r[i * 3 + 1], t),
            2 => ((t / 10.0).round() * 10.0, 5.0), // duplicates
            _ => (r[i * 3 + 1] * 400.0 - 200.0, r[i * 3 + 2] * 400.0 - 200.0),
        };
        pos.extend_from_slice(&[x, y, r[i * 3 + 2]]);
    }
    let valid: Vec<bool> = (0..b * n).map(|i| i % 7 != 3).collect();
    let got = ptr_core::nn::knn_grid(&pos, &valid, b, n, 3, k);
    for s in 0..b {
        for i in (0..n).filter(|&i| valid[s * n + i]) {
            let d = |j: usize| -> f64 {
                (0..3)
                    .map(|c| (pos[(s * n + i) * 3 + c] - pos[(s * n + j) * 3 + c]).powi(2))
                    .sum()
            };
            let mut cand: Vec<usize> = (0..n).filter(|&j| valid[s * n + j]).collect();
            cand.sort_by(|&a, &b| d(a).partial_cmp(&d(b)).unwrap());
            let want: Vec<i64> = cand.iter().take(k).map(|&j| j as i64).collect();
            assert_eq!(
                &got[(s * n + i) * k..(s * n + i + 1) * k],
                &want[..],
                "sample {s} token {i}"
            );
        }
    }
}
