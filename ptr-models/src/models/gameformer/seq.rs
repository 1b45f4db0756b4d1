//! A PyTorch `nn.Sequential` of Linear layers with one activation between them (and an optional
//! dropout after each hidden activation), visited under the Sequential's own indices
//! (`point_net.0`, `point_net.2`, `point_net.4`; `gaussian.0`, `gaussian.3`), so GameFormer's
//! official state_dict names load without renaming (`reference/gameformer_dipp.md` section 4).

use ptr_core::nn::{
    join_path, Dropout, Linear, LinearConfig, Module, ParamVisitor, ParamVisitorMut,
};
use ptr_core::prelude::*;
use rand::rngs::StdRng;

/// The activation between the Linear layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Act {
    Relu,
    /// ELU with alpha 1 (the GMM heads).
    Elu,
    /// Erf GELU (the transformer feed-forward blocks).
    Gelu,
}

impl Act {
    pub fn apply<B: Backend, const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        match self {
            Act::Relu => x.relu(),
            Act::Elu => x.elu(1.0),
            Act::Gelu => x.gelu(),
        }
    }
}

/// `Linear -> act [-> Dropout] -> Linear ...` with each Linear at its Sequential index.
#[derive(Clone, Debug)]
pub struct Seq<B: Backend> {
    /// `(Sequential index, layer)`.
    pub layers: Vec<(usize, Linear<B>)>,
    pub act: Act,
    /// One per hidden activation when the Sequential has dropout there.
    pub dropout: Vec<Dropout>,
}

impl<B: Backend> Seq<B> {
    /// Widths `dims[0] -> dims[1] -> ..`; with `dropout = Some(p)` each hidden activation is
    /// followed by a Dropout (Sequential stride 3 instead of 2).
    pub fn new(
        dims: &[usize],
        act: Act,
        dropout: Option<f64>,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> Self {
        let stride = if dropout.is_some() { 3 } else { 2 };
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(k, w)| (k * stride, LinearConfig::new(w[0], w[1]).init(device, rng)))
            .collect::<Vec<_>>();
        let dropout = match dropout {
            Some(p) => (1..layers.len()).map(|_| Dropout::new(p, rng)).collect(),
            None => Vec::new(),
        };
        Seq {
            layers,
            act,
            dropout,
        }
    }

    pub fn d_out(&self) -> usize {
        self.layers.last().map_or(0, |(_, l)| l.d_out())
    }

    #[track_caller]
    pub fn forward<const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        let n = self.layers.len();
        let mut y = x.clone();
        for (k, (_, l)) in self.layers.iter().enumerate() {
            y = l.forward(&y);
            if k + 1 < n {
                y = self.act.apply(&y);
                if let Some(d) = self.dropout.get(k) {
                    y = d.forward(&y);
                }
            }
        }
        y
    }
}

impl<B: Backend> Module<B> for Seq<B> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        for (i, l) in &self.layers {
            l.visit(&join_path(prefix, &i.to_string()), v);
        }
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        for (i, l) in &mut self.layers {
            l.visit_mut(&join_path(prefix, &i.to_string()), v);
        }
        for (k, d) in self.dropout.iter_mut().enumerate() {
            Module::<B>::visit_mut(d, &join_path(prefix, &format!("dropout{k}")), v);
        }
    }
}
