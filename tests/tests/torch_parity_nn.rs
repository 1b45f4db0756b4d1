//! PyTorch parity (f32, forward and gradients) of layers, losses and the optimiser on
//! `shared/data/torch/reference_ops.safetensors` (made in float64 by PyTorch, stored as float32).
//! Tolerance: the fixture README promises ~1e-5 relative agreement in f32; we check
//! `|ours - torch| <= 2e-5 * |torch| + 2e-5` (the absolute part covers values near zero whose
//! float32 rounding of intermediates is ~1e-6 of the operands' scale, ~O(1) here); the sine
//! embedding adds a term for its arguments of hundreds of radians (see its test).
//!
//! Every size and hyper-parameter comes from the fixture (tensor shapes, case metadata), so the
//! tests hold for any fixture of `shared/tools/torch_reference.py` (other seeds, `--big`); a missing
//! metadata key fails naming the case and the key.

mod nn_common;

use nn_common::*;
use ptr_core::backend::Backend;
use ptr_core::nn::attention::MhaConfig;
use ptr_core::nn::loss::{
    cross_entropy, gaussian_nll_clamped, Reduction, LOG_STD_CLAMP, RHO_CLAMP,
};
use ptr_core::nn::transformer::{Attend, EncoderLayerConfig};
use ptr_core::nn::{sine_embed, AutodiffModule, BatchNormConfig, Module, Param};
use ptr_core::optim::{clip_grad_norm, AdamW, AdamWConfig};
use ptr_core::record::{load_tensors, KeyMap, LoadOptions};
use ptr_core::tensor::{BoolTensor, IntTensor, Tensor};
use rand::SeedableRng;

const RTOL: f64 = 2e-5;
const ATOL: f64 = 2e-5;

fn rng() -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(0)
}

fn close<B: Backend, const D: usize>(what: &str, t: &Tensor<B, D>, want: &[f64]) {
    assert_close(what, &t.to_vec_f64(), want, RTOL, ATOL);
}

fn bool_mask<B: Backend, const D: usize>(t: &Tensor<B, D>) -> BoolTensor<B, D> {
    t.greater_elem(0.5)
}

#[test]
fn mha_matches_pytorch() {
    let Some(f) = torch_reference() else { return };
    let c = "mha";
    let (embed_dim, heads) = (
        meta_usize(&f, c, "embed_dim"),
        meta_usize(&f, c, "num_heads"),
    );
    let mut mha = MhaConfig::new(embed_dim, heads).init::<Ad>(&dev(), &mut rng());
    // PyTorch-named weights: `mha.in_proj_weight`, `mha.out_proj_weight`, ...
    let map = KeyMap::pytorch()
        .select_prefix("mha.")
        .rename("out_proj_weight", "out_proj.weight")
        .rename("out_proj_bias", "out_proj.bias");
    let tensors = map.apply(f.tensors.clone(), "fixture".as_ref()).unwrap();
    let report = load_tensors(
        &mut mha,
        &tensors,
        LoadOptions {
            allow_missing: false,
            allow_unexpected: true,
        },
        "fixture".as_ref(),
    )
    .unwrap();
    assert_eq!(report.loaded, 4, "{report}");
    let mha = mha.require_grad();
    let q = fx::<Ad, 3>(&f, c, "q").require_grad();
    let k = fx::<Ad, 3>(&f, c, "k").require_grad();
    let v = fx::<Ad, 3>(&f, c, "v").require_grad();
    let kpm = bool_mask(&fx::<Ad, 2>(&f, c, "key_padding_mask"));
    let (y, attn) = mha.forward(&q, &k, &v, Some(&kpm), true);
    close("mha y", &y, &fxv(&f, c, "y"));
    close("mha attn", &attn.unwrap(), &fxv(&f, c, "attn"));
    let g = y.mul(&fx(&f, c, "upstream")).sum().backward();
    close("mha grad_q", &q.grad(&g).unwrap(), &fxv(&f, c, "grad_q"));
    close("mha grad_k", &k.grad(&g).unwrap(), &fxv(&f, c, "grad_k"));
    close("mha grad_v", &v.grad(&g).unwrap(), &fxv(&f, c, "grad_v"));
    close(
        "mha grad_in_proj_weight",
        &mha.in_proj_weight.val().grad(&g).unwrap(),
        &fxv(&f, c, "grad_in_proj_weight"),
    );
    close(
        "mha grad_out_proj_weight",
        &mha.out_proj.weight.val().grad(&g).unwrap(),
        &fxv(&f, c, "grad_out_proj_weight"),
    );
}

#[test]
fn encoder_layer_matches_pytorch() {
    let Some(f) = torch_reference() else { return };
    let c = "encoder_layer";
    let cfg = EncoderLayerConfig::new(
        meta_usize(&f, c, "d_model"),
        meta_usize(&f, c, "heads"),
        meta_usize(&f, c, "ffn"),
    );
    let mut layer = cfg.init::<Ad>(&dev(), &mut rng());
    let tensors = KeyMap::pytorch()
        .select_prefix("encoder_layer.param.")
        .apply(f.tensors.clone(), "fixture".as_ref())
        .unwrap();
    let report = load_tensors(
        &mut layer,
        &tensors,
        LoadOptions::strict(),
        "fixture".as_ref(),
    )
    .unwrap();
    assert_eq!(report.loaded, 12, "{report}");
    let layer = layer.require_grad();
    let src = fx::<Ad, 3>(&f, c, "src").require_grad();
    let pos = fx::<Ad, 3>(&f, c, "pos").require_grad();
    let kpm = bool_mask(&fx::<Ad, 2>(&f, c, "key_padding_mask"));
    let y = layer.forward(&src, Some(&pos), &Attend::Global(Some(&kpm)));
    close("encoder y", &y, &fxv(&f, c, "y"));
    let g = y.mul(&fx(&f, c, "upstream")).sum().backward();
    close(
        "encoder grad_src",
        &src.grad(&g).unwrap(),
        &fxv(&f, c, "grad_src"),
    );
    close(
        "encoder grad_pos",
        &pos.grad(&g).unwrap(),
        &fxv(&f, c, "grad_pos"),
    );
}

#[test]
fn batch_norm_train_matches_pytorch_and_ignores_padding() {
    let Some(f) = torch_reference() else { return };
    let c = "batch_norm_train";
    let [rows, d] = fx_dims::<2>(&f, c, "x");
    let mut cfg = BatchNormConfig::new(d);
    cfg.eps = meta_f64(&f, c, "eps");
    cfg.momentum = meta_f64(&f, c, "momentum");
    let mut bn = cfg.init::<Ad>(&dev());
    bn.weight = Param::new(fx(&f, c, "weight"));
    bn.bias = Param::new(fx(&f, c, "bias"));
    let fresh = bn.clone();
    let bn = bn.require_grad();
    let x = fx::<Ad, 2>(&f, c, "x").require_grad();
    let y = bn.forward(&x);
    close("bn y", &y, &fxv(&f, c, "y"));
    let g = y.mul(&fx(&f, c, "upstream")).sum().backward();
    close("bn grad_x", &x.grad(&g).unwrap(), &fxv(&f, c, "grad_x"));
    close(
        "bn grad_weight",
        &bn.weight.val().grad(&g).unwrap(),
        &fxv(&f, c, "grad_weight"),
    );
    close(
        "bn running_mean",
        &bn.running_mean.get(),
        &fxv(&f, c, "running_mean"),
    );
    close(
        "bn running_var",
        &bn.running_var.get(),
        &fxv(&f, c, "running_var"),
    );

    // The same batch hidden among garbage rows (huge values and NaN) behind a mask.
    let bn2 = fresh.require_grad();
    let xv = fxv(&f, c, "x");
    let garbage = [1e6, -3e5, f64::NAN, 7.0, 0.0, 1e4];
    let mut padded = Vec::new();
    let mut valid = Vec::new();
    for r in 0..rows {
        padded.extend_from_slice(&xv[r * d..(r + 1) * d]);
        valid.push(true);
        if r % 3 == 0 {
            padded.extend((0..d).map(|j| garbage[j % garbage.len()]));
            valid.push(false);
        }
    }
    let n = valid.len();
    let xp = Tensor::<Ad, 2>::from_vec(padded, [n, d], &dev()).require_grad();
    let vm = BoolTensor::<Ad, 2>::from_vec(valid.clone(), [n, 1], &dev());
    let yp = bn2.forward_masked(&xp, Some(&vm));
    let yv = yp.to_vec_f64();
    let ups = fxv(&f, c, "upstream");
    let mut up_p = Vec::new();
    let mut y_valid = Vec::new();
    let mut r = 0;
    for (i, &ok) in valid.iter().enumerate() {
        if ok {
            y_valid.extend_from_slice(&yv[i * d..(i + 1) * d]);
            up_p.extend_from_slice(&ups[r * d..(r + 1) * d]);
            r += 1;
        } else {
            up_p.extend(std::iter::repeat_n(0.0, d));
        }
    }
    assert_close("masked bn y", &y_valid, &fxv(&f, c, "y"), RTOL, ATOL);
    close(
        "masked bn running_mean",
        &bn2.running_mean.get(),
        &fxv(&f, c, "running_mean"),
    );
    close(
        "masked bn running_var",
        &bn2.running_var.get(),
        &fxv(&f, c, "running_var"),
    );
    let up = Tensor::<Ad, 2>::from_vec(up_p, [n, d], &dev());
    let g = yp.mask_fill(&vm.not(), 0.0).mul(&up).sum().backward();
    close(
        "masked bn grad_weight",
        &bn2.weight.val().grad(&g).unwrap(),
        &fxv(&f, c, "grad_weight"),
    );
    let gx = xp.grad(&g).unwrap().to_vec_f64();
    assert!(
        gx.iter().all(|v| v.is_finite()),
        "garbage rows leaked into gradients"
    );
}

fn ce_case(case: &str, smoothing: f64) {
    let Some(f) = torch_reference() else { return };
    let logits = fx::<Ad, 2>(&f, case, "logits").require_grad();
    let target = IntTensor::<Ad, 1>::from_vec(
        f.get(&format!("{case}.target")).unwrap().to_i64(),
        fx_dims::<1>(&f, case, "target"),
        &dev(),
    );
    let loss = cross_entropy(&logits, &target, smoothing, Reduction::Mean);
    close(&format!("{case} loss"), &loss, &fxv(&f, case, "loss"));
    let g = loss.backward();
    close(
        &format!("{case} grad"),
        &logits.grad(&g).unwrap(),
        &fxv(&f, case, "grad_logits"),
    );
}

#[test]
fn cross_entropy_matches_pytorch() {
    ce_case("cross_entropy", 0.0);
}

#[test]
fn cross_entropy_label_smoothing_matches_pytorch() {
    let Some(f) = torch_reference() else { return };
    ce_case(
        "cross_entropy_ls",
        meta_f64(&f, "cross_entropy_ls", "label_smoothing"),
    );
}

#[test]
fn gmm_nll_matches_pytorch() {
    let Some(f) = torch_reference() else { return };
    let c = "gmm_nll";
    // The loss's clamps are MTR's constants, not parameters: they must be the fixture's.
    let meta = case_meta(&f, c);
    for (key, (lo, hi)) in [("log_std_clip", LOG_STD_CLAMP), ("rho_clip", RHO_CLAMP)] {
        let want = meta
            .get(key)
            .and_then(|v| v.as_array())
            .map(|a| a.iter().map(|x| x.as_f64()).collect::<Option<Vec<_>>>());
        let want = want.flatten().unwrap_or_else(|| {
            panic!("fixture case `{c}`: metadata lacks `{key}` [lo, hi] ({meta})")
        });
        assert_eq!(want, [lo, hi], "{c}: {key} of the fixture vs ours");
    }
    let mu = fx::<Ad, 3>(&f, c, "mu").require_grad();
    let ls = fx::<Ad, 3>(&f, c, "log_std").require_grad();
    let rho = fx::<Ad, 2>(&f, c, "rho").require_grad();
    let gt = fx::<Ad, 3>(&f, c, "gt");
    let mask = bool_mask(&fx::<Ad, 2>(&f, c, "mask"));
    let loss = gaussian_nll_clamped(&mu, &ls, &rho, &gt, &mask);
    close("gmm loss_per_agent", &loss, &fxv(&f, c, "loss_per_agent"));
    let g = loss.sum().backward();
    close("gmm grad_mu", &mu.grad(&g).unwrap(), &fxv(&f, c, "grad_mu"));
    close(
        "gmm grad_log_std",
        &ls.grad(&g).unwrap(),
        &fxv(&f, c, "grad_log_std"),
    );
    close(
        "gmm grad_rho",
        &rho.grad(&g).unwrap(),
        &fxv(&f, c, "grad_rho"),
    );
}

/// Tolerance: RTOL / ATOL plus `3 * 2^-24 * |a|` for an element whose argument is
/// `a = 2 pi p / dim_t`: the fixture's `y` is of the float64 positions, `pos` stores them rounded to
/// f32 (relative 2^-24), and our f32 frequency and product round twice more. At ~70 m the
/// arguments reach ~450 rad, and that alone moves `sin`/`cos` by up to ~3e-5.
#[test]
fn sine_embed_matches_mtr() {
    let Some(f) = torch_reference() else { return };
    let c = "sine_embed";
    let hidden = meta_usize(&f, c, "hidden");
    let pos = fx::<Cpu, 2>(&f, c, "pos");
    let got = sine_embed(&pos, hidden).to_vec_f64();
    let want = fxv(&f, c, "y");
    assert_eq!(got.len(), want.len(), "{c}: lengths");
    // Output row: [embed(y), embed(x)], embed(p)[i] of argument 2 pi p / 10000^(2 floor(i/2) / half).
    let half = hidden / 2;
    let p = fxv(&f, c, "pos");
    let mut worst = 0.0f64;
    for (e, (&g, &w)) in got.iter().zip(&want).enumerate() {
        let (row, col) = (e / hidden, e % hidden);
        let coord = p[row * 2 + usize::from(col < half)];
        let i = col % half;
        let dim_t = 10000f64.powf((2 * (i / 2)) as f64 / half as f64);
        let arg = 2.0 * std::f64::consts::PI * coord / dim_t;
        let lim = ATOL + RTOL * w.abs() + 3.0 * f64::from(f32::EPSILON) / 2.0 * arg.abs();
        let err = (g - w).abs();
        assert!(
            err <= lim,
            "{c}: element {e}: got {g}, expected {w} (|diff| {err:.3e} > {lim:.3e})"
        );
        worst = worst.max(err / lim);
    }
    eprintln!("{c}: worst |diff| / tolerance {worst:.3}");
}

/// Two parameters of different ranks, for the optimiser and clipping cases.
#[derive(Clone, Debug)]
struct Two<B: Backend> {
    a: Param<B, 2>,
    b: Param<B, 1>,
}
ptr_core::impl_module!(Two { a, b });

#[test]
fn clip_grad_norm_matches_pytorch() {
    let Some(f) = torch_reference() else { return };
    let c = "clip_grad_norm";
    let max_norm = meta_f64(&f, c, "max_norm");
    let m = Two::<Ad> {
        a: Param::new(Tensor::zeros(fx_dims::<2>(&f, c, "g0"), &dev())),
        b: Param::new(Tensor::zeros(fx_dims::<1>(&f, c, "g1"), &dev())),
    }
    .require_grad();
    // d/dp sum(p * g) = g: the gradients are exactly the fixture's.
    let loss = m.a.val().mul(&fx(&f, c, "g0")).sum() + m.b.val().mul(&fx(&f, c, "g1")).sum();
    let mut grads = loss.backward();
    let total = clip_grad_norm(&m, &mut grads, max_norm);
    assert_close(
        "total_norm",
        &[total],
        &fxv(&f, c, "total_norm"),
        RTOL,
        ATOL,
    );
    close(
        "g0 clipped",
        &m.a.val().grad(&grads).unwrap(),
        &fxv(&f, c, "g0_clipped"),
    );
    close(
        "g1 clipped",
        &m.b.val().grad(&grads).unwrap(),
        &fxv(&f, c, "g1_clipped"),
    );
}

#[test]
fn adamw_matches_pytorch() {
    let Some(f) = torch_reference() else { return };
    let c = "adamw";
    let cfg = AdamWConfig {
        beta1: meta_f64(&f, c, "beta1"),
        beta2: meta_f64(&f, c, "beta2"),
        eps: meta_f64(&f, c, "eps"),
        weight_decay: meta_f64(&f, c, "weight_decay"),
    };
    let lr = meta_f64(&f, c, "lr");
    // `grads` and `params_after` are [steps, parameters].
    let [steps, n] = fx_dims::<2>(&f, c, "grads");
    assert_eq!(
        fx_dims::<2>(&f, c, "params_after"),
        [steps, n],
        "{c}: shapes"
    );
    #[derive(Clone, Debug)]
    struct One<B: Backend> {
        p: Param<B, 1>,
    }
    ptr_core::impl_module!(One { p });
    let mut m = One::<Ad> {
        p: Param::new(fx(&f, c, "p0")),
    }
    .require_grad();
    let mut opt = AdamW::<Ad>::new(cfg);
    let grads = fxv(&f, c, "grads");
    let after = fxv(&f, c, "params_after");
    for step in 0..steps {
        let g = Tensor::<Ad, 1>::from_vec(grads[step * n..(step + 1) * n].to_vec(), [n], &dev());
        let gr = m.p.val().mul(&g).sum().backward();
        assert_eq!(opt.step(lr, &mut m, &gr), 1);
        assert!(m.p.val().is_require_grad());
        close(
            &format!("adamw step {}", step + 1),
            m.p.val(),
            &after[step * n..(step + 1) * n],
        );
    }
    assert_eq!(m.num_params(), n);
}
