//! Losses with PyTorch / MTR semantics: cross-entropy with optional label smoothing, MTR's
//! hard-clamped bivariate Gaussian NLL (`reference/mtr.md` section 4.2), L1 and smooth L1.

use crate::backend::Backend;
use crate::tensor::{BoolTensor, IntTensor, Tensor};

/// How per-element losses are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reduction {
    /// Mean over elements, shape `[1]`.
    Mean,
    /// Sum over elements, shape `[1]`.
    Sum,
}

fn reduce<B: Backend, const D: usize>(x: &Tensor<B, D>, r: Reduction) -> Tensor<B, 1> {
    match r {
        Reduction::Mean => x.mean(),
        Reduction::Sum => x.sum(),
    }
}

/// Per-sample cross-entropy of `logits [n, c]` against class indices `target [n]`, with PyTorch's
/// label smoothing: `(1 - eps) * (-log p_target) + eps * mean_c(-log p_c)`. Returns `[n]`.
#[track_caller]
pub fn cross_entropy_per_sample<B: Backend>(
    logits: &Tensor<B, 2>,
    target: &IntTensor<B, 1>,
    label_smoothing: f64,
) -> Tensor<B, 1> {
    let n = logits.dims()[0];
    assert_eq!(
        target.dims(),
        [n],
        "cross_entropy: target {:?} vs logits {:?}",
        target.dims(),
        logits.dims()
    );
    let logp = logits.log_softmax(1);
    let nll = logp.gather(1, &target.reshape([n, 1])).neg();
    let loss = if label_smoothing > 0.0 {
        let smooth = logp.mean_dim(1).neg();
        nll.mul_scalar(1.0 - label_smoothing)
            .add(&smooth.mul_scalar(label_smoothing))
    } else {
        nll
    };
    loss.reshape([n])
}

/// Cross-entropy reduced over samples (PyTorch's default is `Mean`).
#[track_caller]
pub fn cross_entropy<B: Backend>(
    logits: &Tensor<B, 2>,
    target: &IntTensor<B, 1>,
    label_smoothing: f64,
    reduction: Reduction,
) -> Tensor<B, 1> {
    reduce(
        &cross_entropy_per_sample(logits, target, label_smoothing),
        reduction,
    )
}

/// Clamp ranges of MTR's NLL: `log_std` in `[-1.609, 5.0]` (sigma in `[0.2, 148.4]` m), `rho` in
/// `[-0.5, 0.5]`. Hard clamps: zero gradient outside.
pub const LOG_STD_CLAMP: (f64, f64) = (-1.609, 5.0);
pub const RHO_CLAMP: (f64, f64) = (-0.5, 0.5);

/// MTR's bivariate Gaussian NLL of one trajectory per row, summed over valid steps:
/// `nll_t = ls1 + ls2 + 0.5 log(1 - rho^2) + (dx^2/s1^2 + dy^2/s2^2 - 2 rho dx dy/(s1 s2)) /
/// (2 (1 - rho^2))`, no `log(2 pi)`. `mu, log_std, gt [n, t, 2]`, `rho, valid [n, t]` ->
/// `[n]`. Steps where `valid` is false contribute 0 (whatever their values).
#[track_caller]
pub fn gaussian_nll_clamped<B: Backend>(
    mu: &Tensor<B, 3>,
    log_std: &Tensor<B, 3>,
    rho: &Tensor<B, 2>,
    gt: &Tensor<B, 3>,
    valid: &BoolTensor<B, 2>,
) -> Tensor<B, 1> {
    let [n, t, two] = mu.dims();
    assert!(
        two == 2
            && log_std.dims() == mu.dims()
            && gt.dims() == mu.dims()
            && rho.dims() == [n, t]
            && valid.dims() == [n, t],
        "gaussian_nll_clamped: mu {:?}, log_std {:?}, rho {:?}, gt {:?}, valid {:?}",
        mu.dims(),
        log_std.dims(),
        rho.dims(),
        gt.dims(),
        valid.dims()
    );
    let ls = log_std.clamp(LOG_STD_CLAMP.0, LOG_STD_CLAMP.1);
    let r = rho.clamp(RHO_CLAMP.0, RHO_CLAMP.1);
    let col = |x: &Tensor<B, 3>, i: usize| -> Tensor<B, 2> { x.narrow(2, i, 1).reshape([n, t]) };
    let (ls1, ls2) = (col(&ls, 0), col(&ls, 1));
    let d = gt.sub(mu);
    let (dx, dy) = (col(&d, 0), col(&d, 1));
    let (s1, s2) = (ls1.exp(), ls2.exp());
    let one_m_r2 = r.square().rsub_scalar(1.0);
    let quad = dx
        .square()
        .div(&s1.square())
        .add(&dy.square().div(&s2.square()))
        .sub(&r.mul(&dx).mul(&dy).mul_scalar(2.0).div(&s1.mul(&s2)));
    let nll = ls1
        .add(&ls2)
        .add(&one_m_r2.log().mul_scalar(0.5))
        .add(&quad.div(&one_m_r2.mul_scalar(2.0)));
    let masked = nll.mask_fill(&valid.not(), 0.0);
    masked.sum_dim(1).reshape([n])
}

/// `|pred - target|`, reduced.
#[track_caller]
pub fn l1_loss<B: Backend, const D: usize>(
    pred: &Tensor<B, D>,
    target: &Tensor<B, D>,
    reduction: Reduction,
) -> Tensor<B, 1> {
    reduce(&pred.sub(target).abs(), reduction)
}

/// Elementwise smooth L1 (PyTorch): `0.5 d^2 / beta` where `|d| < beta`, else `|d| - 0.5 beta`;
/// plain L1 for `beta = 0`.
#[track_caller]
pub fn smooth_l1<B: Backend, const D: usize>(
    pred: &Tensor<B, D>,
    target: &Tensor<B, D>,
    beta: f64,
) -> Tensor<B, D> {
    let d = pred.sub(target).abs();
    if beta <= 0.0 {
        return d;
    }
    let quad = d.square().mul_scalar(0.5 / beta);
    let lin = d.sub_scalar(0.5 * beta);
    Tensor::where_cond(&d.lower_elem(beta), &quad, &lin)
}

/// Smooth L1, reduced.
#[track_caller]
pub fn smooth_l1_loss<B: Backend, const D: usize>(
    pred: &Tensor<B, D>,
    target: &Tensor<B, D>,
    beta: f64,
    reduction: Reduction,
) -> Tensor<B, 1> {
    reduce(&smooth_l1(pred, target, beta), reduction)
}
