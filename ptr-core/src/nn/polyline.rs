//! MTR's PointNet polyline encoder (`reference/mtr.md` section 2.2): a pre-MLP on the valid
//! points, max-pool over points, concatenation of each point's feature with the pooled one, an
//! MLP, a second max-pool and an output MLP (Linear + ReLU, Linear, no norm) on valid polylines.
//! Invalid points and polylines are zero, as in MTR's gather/scatter code.

use super::mlp::{Mlp, MlpConfig};
use crate::backend::Backend;
use crate::tensor::{BoolTensor, Tensor};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolylineEncoderConfig {
    pub d_in: usize,
    pub hidden: usize,
    /// Total MLP layers before the output MLP (pre + post), MTR's `num_layers`.
    pub num_layers: usize,
    /// Layers of the pre-MLP, MTR's `num_pre_layers`.
    pub num_pre_layers: usize,
    /// Width of the output MLP; `None` = no output MLP (the output is the pooled feature).
    pub d_out: Option<usize>,
}

impl PolylineEncoderConfig {
    pub fn new(d_in: usize, hidden: usize, num_layers: usize, num_pre_layers: usize) -> Self {
        PolylineEncoderConfig {
            d_in,
            hidden,
            num_layers,
            num_pre_layers,
            d_out: None,
        }
    }
    pub fn with_d_out(mut self, d_out: usize) -> Self {
        self.d_out = Some(d_out);
        self
    }
    #[track_caller]
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> PolylineEncoder<B> {
        let h = self.hidden;
        assert!(
            self.num_pre_layers >= 1 && self.num_layers > self.num_pre_layers,
            "PolylineEncoderConfig: need 1 <= num_pre_layers < num_layers, got {} and {}",
            self.num_pre_layers,
            self.num_layers
        );
        let pre = MlpConfig::new(self.d_in, &vec![h; self.num_pre_layers])
            .with_ret_before_act(false)
            .init(device, rng);
        let post = MlpConfig::new(2 * h, &vec![h; self.num_layers - self.num_pre_layers])
            .with_ret_before_act(false)
            .init(device, rng);
        let out = self.d_out.map(|o| {
            MlpConfig::new(h, &[h, o])
                .with_norm(false)
                .init(device, rng)
        });
        PolylineEncoder {
            pre_mlps: pre,
            mlps: post,
            out_mlps: out,
        }
    }
}

#[derive(Clone, Debug)]
pub struct PolylineEncoder<B: Backend> {
    pub pre_mlps: Mlp<B>,
    pub mlps: Mlp<B>,
    pub out_mlps: Option<Mlp<B>>,
}

crate::impl_module!(PolylineEncoder {
    pre_mlps,
    mlps,
    out_mlps
});

impl<B: Backend> PolylineEncoder<B> {
    /// `x [b, p, t, c]`, `valid [b, p, t]` -> `[b, p, d_out]` (zero for polylines without a valid
    /// point).
    #[track_caller]
    pub fn forward(&self, x: &Tensor<B, 4>, valid: &BoolTensor<B, 3>) -> Tensor<B, 3> {
        let [b, p, t, _] = x.dims();
        assert_eq!(
            valid.dims(),
            [b, p, t],
            "PolylineEncoder::forward: mask {:?} vs input {:?}",
            valid.dims(),
            x.dims()
        );
        let vp: BoolTensor<B, 4> = valid.reshape([b, p, t, 1]);
        let f1 = self.pre_mlps.forward_masked(x, Some(&vp));
        let h = f1.dims()[3];
        // Features are >= 0 after ReLU and 0 at invalid points, so a plain max equals MTR's.
        let g = f1.max_dim(2).expand([b, p, t, h]);
        let f2 = self
            .mlps
            .forward_masked(&Tensor::cat(&[f1, g], 3), Some(&vp));
        let pooled: Tensor<B, 3> = f2.max_dim(2).reshape([b, p, h]);
        match &self.out_mlps {
            None => pooled,
            Some(out) => {
                let poly_valid: BoolTensor<B, 3> =
                    valid.int().sum_dim(2).cmp_scalar(0, crate::ops::CmpOp::Gt);
                out.forward_masked(&pooled, Some(&poly_valid))
            }
        }
    }
}
