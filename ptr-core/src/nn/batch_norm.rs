//! BatchNorm1d over the last (channel) dim with masked batch statistics: only rows marked valid
//! enter the mean and variance, so padding never changes the result (MTR's gather-valid / BN /
//! scatter pattern, `reference/mtr.md` sections 2.1 and 8.9, done densely with masks).
//!
//! PyTorch semantics otherwise: training normalises with the biased batch variance and updates
//! the running statistics with momentum 0.1 using the unbiased variance; evaluation uses the
//! running statistics. Channels are the LAST dim (PyTorch's BatchNorm1d takes `[N, C]`, which is
//! the same thing for rank 2). Rows that are not valid are normalised with the valid rows'
//! statistics but contribute nothing (their values may be anything, even NaN).
//! With no valid row the running statistics are left unchanged; with one valid row the running
//! variance update uses the biased variance (0) where PyTorch would raise an error.

use super::module::Mode;
use super::param::{Buffer, Param};
use crate::backend::Backend;
use crate::tensor::{BoolTensor, Tensor};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BatchNormConfig {
    pub d: usize,
    #[serde(default = "super::layer_norm::default_eps")]
    pub eps: f64,
    #[serde(default = "default_momentum")]
    pub momentum: f64,
}

fn default_momentum() -> f64 {
    0.1
}

impl BatchNormConfig {
    pub fn new(d: usize) -> Self {
        BatchNormConfig {
            d,
            eps: 1e-5,
            momentum: 0.1,
        }
    }
    pub fn init<B: Backend>(&self, device: &B::Device) -> BatchNorm1d<B> {
        BatchNorm1d {
            weight: Param::new(Tensor::ones([self.d], device)),
            bias: Param::new(Tensor::zeros([self.d], device)),
            running_mean: Buffer::new(Tensor::zeros([self.d], device)),
            running_var: Buffer::new(Tensor::ones([self.d], device)),
            mode: Mode::default(),
            eps: self.eps,
            momentum: self.momentum,
        }
    }
}

#[derive(Clone, Debug)]
pub struct BatchNorm1d<B: Backend> {
    pub weight: Param<B, 1>,
    pub bias: Param<B, 1>,
    pub running_mean: Buffer<B, 1>,
    pub running_var: Buffer<B, 1>,
    pub mode: Mode,
    pub eps: f64,
    pub momentum: f64,
}

crate::impl_module!(BatchNorm1d {
    weight,
    bias,
    running_mean,
    running_var,
    mode
});

/// Flattens `x [.., C]` to rows `[N, C]` and a valid mask `[.., 1]` (or `[..]`-shaped with a last
/// dim of 1) to `[N, 1]`.
#[track_caller]
pub(crate) fn rows<B: Backend, const D: usize>(
    op: &str,
    x: &Tensor<B, D>,
    valid: Option<&BoolTensor<B, D>>,
) -> (Tensor<B, 2>, Option<BoolTensor<B, 2>>) {
    let s = x.dims();
    assert!(D >= 1, "{op}: rank-0 input");
    let c = s[D - 1];
    let n = s[..D - 1].iter().product::<usize>();
    let v = valid.map(|m| {
        let ms = m.dims();
        let mut want = s;
        want[D - 1] = 1;
        assert!(
            ms == want,
            "{op}: valid mask {ms:?} must have the input's shape {s:?} with a last dim of 1"
        );
        m.reshape([n, 1])
    });
    (x.reshape([n, c]), v)
}

impl<B: Backend> BatchNorm1d<B> {
    pub fn d(&self) -> usize {
        self.weight.dims()[0]
    }

    /// Normalises every row; batch statistics over all rows.
    #[track_caller]
    pub fn forward<const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        self.forward_masked(x, None)
    }

    /// Normalises every row; batch statistics over the rows where `valid` (shape of `x` with a
    /// last dim of 1) is true.
    #[track_caller]
    pub fn forward_masked<const D: usize>(
        &self,
        x: &Tensor<B, D>,
        valid: Option<&BoolTensor<B, D>>,
    ) -> Tensor<B, D> {
        let dims = x.dims();
        let (x2, v2) = rows("BatchNorm1d::forward", x, valid);
        let c = self.d();
        assert_eq!(
            dims[D - 1],
            c,
            "BatchNorm1d::forward: input {dims:?} has {} channels, layer has {c}",
            dims[D - 1]
        );
        let w = self.weight.val().reshape([1, c]);
        let b = self.bias.val().reshape([1, c]);
        let y = if self.mode.is_training() {
            let n = x2.dims()[0];
            let (centered, var, mean, count) = match &v2 {
                Some(v) => {
                    let invalid = v.not();
                    let xz = x2.mask_fill(&invalid, 0.0);
                    let count = v.float().sum().reshape([1, 1]);
                    let denom = count.clamp_min(1.0);
                    let mean = xz.sum_dim(0).div(&denom);
                    let centered = x2.sub(&mean).mask_fill(&invalid, 0.0);
                    let var = centered.square().sum_dim(0).div(&denom);
                    (centered, var, mean, count)
                }
                None => {
                    let mean = x2.mean_dim(0);
                    let centered = x2.sub(&mean);
                    let var = centered.square().mean_dim(0);
                    let count = Tensor::full([1, 1], n as f64, &x2.device());
                    (centered, var, mean, count)
                }
            };
            self.update_running(&mean.detach(), &var.detach(), &count.detach());
            centered
                .div(&var.add_scalar(self.eps).sqrt())
                .mul(&w)
                .add(&b)
        } else {
            let rm = self.running_mean.get().reshape([1, c]);
            let rv = self.running_var.get().reshape([1, c]);
            x2.sub(&rm)
                .div(&rv.add_scalar(self.eps).sqrt())
                .mul(&w)
                .add(&b)
        };
        y.reshape(dims)
    }

    /// `running = (1 - m) running + m batch`, with the unbiased variance; skipped with no valid row.
    fn update_running(&self, mean: &Tensor<B, 2>, var: &Tensor<B, 2>, count: &Tensor<B, 2>) {
        let c = self.d();
        let m = self.momentum;
        let unbias = count.div(&count.sub_scalar(1.0).clamp_min(1.0));
        let var_u = var.mul(&unbias).reshape([c]);
        let any = count.reshape([1]).greater_elem(0.0).expand([c]);
        let rm = self.running_mean.get();
        let rv = self.running_var.get();
        let new_rm = rm.mul_scalar(1.0 - m).add(&mean.reshape([c]).mul_scalar(m));
        let new_rv = rv.mul_scalar(1.0 - m).add(&var_u.mul_scalar(m));
        self.running_mean
            .set(Tensor::where_cond(&any, &new_rm, &rm));
        self.running_var.set(Tensor::where_cond(&any, &new_rv, &rv));
    }
}
