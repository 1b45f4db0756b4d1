//! Global-norm gradient clipping with PyTorch's `clip_grad_norm_` semantics (norm type 2):
//! `total = sqrt(sum_p |g_p|^2)`, every gradient scaled by `min(1, max_norm / (total + 1e-6))`.

use crate::autodiff::{AutodiffBackend, Gradients};
use crate::nn::AutodiffModule;
use crate::tensor::Tensor;

/// Clips the gradients of `model`'s parameters in `grads` in place; returns the total norm before
/// clipping (NaN/inf if a gradient is not finite, as in PyTorch with `error_if_nonfinite=False`).
pub fn clip_grad_norm<B: AutodiffBackend, M: AutodiffModule<B>>(
    model: &M,
    grads: &mut Gradients<B::Inner>,
    max_norm: f64,
) -> f64 {
    let ids: Vec<_> = model.param_ids().into_iter().map(|(_, id)| id).collect();
    let mut present = Vec::new();
    let mut sq = 0.0f64;
    for id in ids {
        if let Some(g) = grads.get_by_id(id) {
            let t = Tensor::<B::Inner, 1>::from_primitive(
                <B::Inner as crate::backend::Backend>::float_sum_squares(reshape_flat::<B>(
                    g.clone(),
                )),
            );
            sq += t.scalar_f64();
            present.push(id);
        }
    }
    let total = sq.sqrt();
    let coef = (max_norm / (total + 1e-6)).min(1.0);
    if coef < 1.0 {
        for id in present {
            if let Some(g) = grads.remove_by_id(id) {
                let scaled = <B::Inner as crate::backend::Backend>::float_scalar(
                    g,
                    crate::element::FloatElement::from_f64_lossy(coef),
                    crate::ops::ScalarOp::Mul,
                );
                grads.insert_by_id(id, scaled);
            }
        }
    }
    total
}

fn reshape_flat<B: AutodiffBackend>(
    g: <B::Inner as crate::backend::Backend>::FloatPrim,
) -> <B::Inner as crate::backend::Backend>::FloatPrim {
    use crate::backend::Backend;
    let n: usize = B::Inner::float_shape(&g).iter().product();
    B::Inner::float_reshape(g, &[n])
}
