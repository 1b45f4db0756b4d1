//! Embedding table `[n, d]` (PyTorch default init `N(0, 1)`; an optional padding index whose row
//! is zero and receives no gradient).

use super::init::normal;
use super::param::Param;
use crate::backend::Backend;
use crate::tensor::{IntTensor, Tensor};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmbeddingConfig {
    pub n: usize,
    pub d: usize,
    #[serde(default)]
    pub padding_idx: Option<usize>,
}

impl EmbeddingConfig {
    pub fn new(n: usize, d: usize) -> Self {
        EmbeddingConfig {
            n,
            d,
            padding_idx: None,
        }
    }
    pub fn with_padding_idx(mut self, idx: usize) -> Self {
        self.padding_idx = Some(idx);
        self
    }
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> Embedding<B> {
        let mut w: Tensor<B, 2> = normal([self.n, self.d], 0.0, 1.0, device, rng);
        if let Some(p) = self.padding_idx {
            assert!(
                p < self.n,
                "EmbeddingConfig: padding_idx {p} >= n {}",
                self.n
            );
            w = w.slice_assign(&[p..p + 1, 0..self.d], &Tensor::zeros([1, self.d], device));
        }
        Embedding {
            weight: Param::new(w),
            padding_idx: self.padding_idx,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Embedding<B: Backend> {
    pub weight: Param<B, 2>,
    pub padding_idx: Option<usize>,
}

crate::impl_module!(Embedding { weight });

impl<B: Backend> Embedding<B> {
    /// Looks up `ids` (any rank `D`, values in `[0, n)`): output rank `D2 = D + 1`, `[.., d]`.
    #[track_caller]
    pub fn forward<const D: usize, const D2: usize>(&self, ids: &IntTensor<B, D>) -> Tensor<B, D2> {
        assert!(
            D2 == D + 1,
            "Embedding::forward: output rank {D2} must be {}",
            D + 1
        );
        let d = self.weight.dims()[1];
        let s = ids.dims();
        let flat: IntTensor<B, 1> = ids.reshape([ids.numel()]);
        let mut out = self.weight.val().index_select(0, &flat);
        if let Some(p) = self.padding_idx {
            let pad = flat
                .equal_elem(p as i64)
                .reshape([s.iter().product::<usize>(), 1]);
            out = out.mask_fill(&pad, 0.0);
        }
        let mut shape = [0usize; D2];
        shape[..D].copy_from_slice(&s);
        shape[D] = d;
        out.reshape(shape)
    }
}
