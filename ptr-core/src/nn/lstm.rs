//! Multi-layer LSTM with PyTorch's `nn.LSTM(d_in, d_hidden, num_layers, batch_first=True)`
//! semantics: gate blocks in the order i, f, g, o; `c' = f * c + i * g`, `h' = o * tanh(c')`; both
//! biases added; zero initial state unless one is given; every weight and bias drawn from
//! `U(-1/sqrt(h), 1/sqrt(h))` as PyTorch's `reset_parameters`. Parameters are named
//! `weight_ih_l{k}` `[4h, in]`, `weight_hh_l{k}` `[4h, h]`, `bias_ih_l{k}`, `bias_hh_l{k}` `[4h]`,
//! so a PyTorch state dict loads by name. Unidirectional, no inter-layer dropout, no projection
//! (GameFormer's AgentEncoder needs none of them).
//!
//! Built from existing tensor ops (matmul, narrow, sigmoid, tanh, stack), so autodiff needs no rule
//! of its own. As PyTorch does on the CPU, the input projection of a layer is one matmul over all
//! steps; only the recurrent `h W_hh^T` runs step by step.

use super::init::{fan_in_bound, uniform};
use super::module::{join_path, Module, ParamVisitor, ParamVisitorMut};
use super::param::Param;
use crate::backend::Backend;
use crate::tensor::Tensor;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LstmConfig {
    pub d_in: usize,
    pub d_hidden: usize,
    #[serde(default = "one")]
    pub num_layers: usize,
    #[serde(default = "yes")]
    pub bias: bool,
}

fn one() -> usize {
    1
}

fn yes() -> bool {
    true
}

impl LstmConfig {
    /// One layer with biases.
    pub fn new(d_in: usize, d_hidden: usize) -> Self {
        LstmConfig {
            d_in,
            d_hidden,
            num_layers: 1,
            bias: true,
        }
    }
    pub fn with_num_layers(mut self, num_layers: usize) -> Self {
        self.num_layers = num_layers;
        self
    }
    pub fn with_bias(mut self, bias: bool) -> Self {
        self.bias = bias;
        self
    }

    /// Draws the parameters in PyTorch's order (per layer: `weight_ih`, `weight_hh`, `bias_ih`,
    /// `bias_hh`), all from `U(-1/sqrt(h), 1/sqrt(h))`.
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> Lstm<B> {
        assert!(
            self.num_layers > 0 && self.d_hidden > 0,
            "LstmConfig: num_layers {} and d_hidden {} must be positive",
            self.num_layers,
            self.d_hidden
        );
        let (h, g) = (self.d_hidden, 4 * self.d_hidden);
        let bound = fan_in_bound(h);
        let layers = (0..self.num_layers)
            .map(|k| {
                let d_in = if k == 0 { self.d_in } else { h };
                let weight_ih = uniform([g, d_in], bound, device, rng);
                let weight_hh = uniform([g, h], bound, device, rng);
                let biases = self.bias.then(|| {
                    let b_ih = uniform([g], bound, device, rng);
                    (b_ih, uniform([g], bound, device, rng))
                });
                let (bias_ih, bias_hh) = biases.unzip();
                LstmLayer::from_tensors(weight_ih, weight_hh, bias_ih, bias_hh)
            })
            .collect();
        Lstm { layers }
    }
}

/// One layer's weights (`[4h, in]`, `[4h, h]`) and optional biases (`[4h]`).
#[derive(Clone, Debug)]
pub struct LstmLayer<B: Backend> {
    pub weight_ih: Param<B, 2>,
    pub weight_hh: Param<B, 2>,
    pub bias_ih: Option<Param<B, 1>>,
    pub bias_hh: Option<Param<B, 1>>,
}

impl<B: Backend> LstmLayer<B> {
    /// A layer from given tensors; panics naming the shapes when they do not fit together.
    #[track_caller]
    pub fn from_tensors(
        weight_ih: Tensor<B, 2>,
        weight_hh: Tensor<B, 2>,
        bias_ih: Option<Tensor<B, 1>>,
        bias_hh: Option<Tensor<B, 1>>,
    ) -> Self {
        let [g, _] = weight_ih.dims();
        let h = g / 4;
        assert!(
            g % 4 == 0 && weight_hh.dims() == [g, h],
            "LstmLayer::from_tensors: weight_ih {:?} and weight_hh {:?} are not [4h, in] and [4h, h]",
            weight_ih.dims(),
            weight_hh.dims()
        );
        for b in [&bias_ih, &bias_hh].into_iter().flatten() {
            assert_eq!(
                b.dims(),
                [g],
                "LstmLayer::from_tensors: bias {:?} vs {g} gate rows",
                b.dims()
            );
        }
        LstmLayer {
            weight_ih: Param::new(weight_ih),
            weight_hh: Param::new(weight_hh),
            bias_ih: bias_ih.map(Param::new),
            bias_hh: bias_hh.map(Param::new),
        }
    }

    pub fn d_in(&self) -> usize {
        self.weight_ih.dims()[1]
    }
    pub fn d_hidden(&self) -> usize {
        self.weight_hh.dims()[1]
    }

    /// `y = x W^T + b` over rows `[n, in] -> [n, 4h]`.
    fn affine(x: &Tensor<B, 2>, w: &Param<B, 2>, b: &Option<Param<B, 1>>) -> Tensor<B, 2> {
        let y = x.matmul_t(w.val(), false, true);
        match b {
            Some(b) => y + b.val().reshape([1, b.dims()[0]]),
            None => y,
        }
    }

    /// Runs the layer over `x [b, t, in]` from `state` (`(h, c)`, each `[b, h]`; `None` = zeros).
    /// Returns every step's `h` (`[b, t, h]`) and the final `(h, c)`.
    fn forward(
        &self,
        x: &Tensor<B, 3>,
        state: Option<(Tensor<B, 2>, Tensor<B, 2>)>,
    ) -> (Tensor<B, 3>, Tensor<B, 2>, Tensor<B, 2>) {
        let [b, t, d_in] = x.dims();
        let h = self.d_hidden();
        let xw = Self::affine(&x.reshape([b * t, d_in]), &self.weight_ih, &self.bias_ih).reshape([
            b,
            t,
            4 * h,
        ]);
        let mut hc = state;
        let mut outs = Vec::with_capacity(t);
        for s in 0..t {
            let xs: Tensor<B, 2> = xw.narrow(1, s, 1).reshape([b, 4 * h]);
            let gates = match &hc {
                Some((hp, _)) => Self::affine(hp, &self.weight_hh, &self.bias_hh) + xs,
                // A zero state contributes exactly `b_hh`, as PyTorch's `0 W^T + b_hh`.
                None => match &self.bias_hh {
                    Some(bh) => xs + bh.val().reshape([1, 4 * h]),
                    None => xs,
                },
            };
            let sig = gates.sigmoid();
            let i = sig.narrow(1, 0, h);
            let f = sig.narrow(1, h, h);
            let g = gates.narrow(1, 2 * h, h).tanh();
            let o = sig.narrow(1, 3 * h, h);
            let c = match &hc {
                Some((_, cp)) => f * cp + i * g,
                None => i * g,
            };
            let hn = o * c.tanh();
            outs.push(hn.clone());
            hc = Some((hn, c));
        }
        let (hn, cn) = hc.unwrap_or_else(|| {
            let z = Tensor::zeros([b, h], &x.device());
            (z.clone(), z)
        });
        let y = if t == 0 {
            Tensor::zeros([b, 0, h], &x.device())
        } else {
            Tensor::stack(&outs, 1)
        };
        (y, hn, cn)
    }
}

/// The output of [`Lstm::forward`], as PyTorch's `(output, (h_n, c_n))`.
#[derive(Clone, Debug)]
pub struct LstmOutput<B: Backend> {
    /// The top layer's `h` at every step, `[b, t, h]`.
    pub output: Tensor<B, 3>,
    /// Final `h` of each layer, `[num_layers, b, h]`.
    pub h: Tensor<B, 3>,
    /// Final `c` of each layer, `[num_layers, b, h]`.
    pub c: Tensor<B, 3>,
}

#[derive(Clone, Debug)]
pub struct Lstm<B: Backend> {
    pub layers: Vec<LstmLayer<B>>,
}

/// PyTorch's flat names: layer `k`'s tensors are `weight_ih_l{k}` and so on, not `layers.k.*`.
impl<B: Backend> Module<B> for Lstm<B> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        for (k, l) in self.layers.iter().enumerate() {
            let p = |n: &str| join_path(prefix, &format!("{n}_l{k}"));
            l.weight_ih.visit(&p("weight_ih"), v);
            l.weight_hh.visit(&p("weight_hh"), v);
            l.bias_ih.visit(&p("bias_ih"), v);
            l.bias_hh.visit(&p("bias_hh"), v);
        }
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        for (k, l) in self.layers.iter_mut().enumerate() {
            let p = |n: &str| join_path(prefix, &format!("{n}_l{k}"));
            l.weight_ih.visit_mut(&p("weight_ih"), v);
            l.weight_hh.visit_mut(&p("weight_hh"), v);
            l.bias_ih.visit_mut(&p("bias_ih"), v);
            l.bias_hh.visit_mut(&p("bias_hh"), v);
        }
    }
}

impl<B: Backend> Lstm<B> {
    pub fn d_in(&self) -> usize {
        self.layers[0].d_in()
    }
    pub fn d_hidden(&self) -> usize {
        self.layers[0].d_hidden()
    }
    pub fn num_layers(&self) -> usize {
        self.layers.len()
    }

    /// Runs `x [b, t, d_in]` (batch first) from a zero state.
    #[track_caller]
    pub fn forward(&self, x: &Tensor<B, 3>) -> LstmOutput<B> {
        self.forward_with_state(x, None)
    }

    /// Runs `x [b, t, d_in]` from `state = (h0, c0)`, each `[num_layers, b, h]` (`None` = zeros).
    #[track_caller]
    pub fn forward_with_state(
        &self,
        x: &Tensor<B, 3>,
        state: Option<(&Tensor<B, 3>, &Tensor<B, 3>)>,
    ) -> LstmOutput<B> {
        let [b, _, d_in] = x.dims();
        let (n, h) = (self.num_layers(), self.d_hidden());
        assert_eq!(
            d_in,
            self.d_in(),
            "Lstm::forward: input {:?} does not end in d_in = {}",
            x.dims(),
            self.d_in()
        );
        if let Some((h0, c0)) = state {
            for (name, s) in [("h0", h0), ("c0", c0)] {
                assert_eq!(
                    s.dims(),
                    [n, b, h],
                    "Lstm::forward: {name} {:?} is not [num_layers, b, h]",
                    s.dims()
                );
            }
        }
        let mut y = x.clone();
        let (mut hs, mut cs) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for (k, l) in self.layers.iter().enumerate() {
            let s = state.map(|(h0, c0)| {
                let at = |t: &Tensor<B, 3>| t.narrow(0, k, 1).reshape([b, h]);
                (at(h0), at(c0))
            });
            let (out, hn, cn) = l.forward(&y, s);
            y = out;
            hs.push(hn);
            cs.push(cn);
        }
        LstmOutput {
            output: y,
            h: Tensor::stack(&hs, 0),
            c: Tensor::stack(&cs, 0),
        }
    }
}
