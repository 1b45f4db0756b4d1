//! f64 central finite-difference gradient checks for `Autodiff<B>`.
//!
//! For a function `f` of flat inputs, the analytic gradient of `L = sum(f(x) * u)` (fixed pseudo-
//! random `u`) from `backward` is compared per element with `(L(x + h) - L(x - h)) / 2h`,
//! `h = 1e-6`. In f64 the central difference has truncation error ~h^2 |f'''| ~ 1e-12 and rounding
//! error ~eps |L| / h ~ 1e-10, so `|analytic - numeric| <= 1e-6 + 1e-5 |numeric|` leaves a wide
//! margin while any wrong rule (a missing factor, a sign, a lost broadcast reduction) fails by
//! orders of magnitude. Inputs must stay away from kinks (relu at 0, ties in max/sort).
//! The check also returns which backward rules ran, so a suite can prove every rule is covered.

use super::{assert_close, lcg_values};
use crate::autodiff::{record_executed_rules, Autodiff};
use crate::backend::Backend;
use crate::tensor::Tensor;
use std::collections::HashSet;

/// Step of the central difference.
pub const STEP: f64 = 1e-6;
/// Relative tolerance (see the module docs).
pub const RTOL: f64 = 1e-5;
/// Absolute tolerance (see the module docs).
pub const ATOL: f64 = 1e-6;

/// One input: its shape and its values.
#[derive(Clone, Debug)]
pub struct Input {
    pub shape: Vec<usize>,
    pub values: Vec<f64>,
}

impl Input {
    /// Pseudo-random values in `[lo, hi)`.
    pub fn random(shape: &[usize], seed: u64, lo: f64, hi: f64) -> Self {
        Input {
            shape: shape.to_vec(),
            values: lcg_values(shape.iter().product(), seed, lo, hi),
        }
    }
    /// Given values.
    pub fn values(shape: &[usize], values: Vec<f64>) -> Self {
        assert_eq!(values.len(), shape.iter().product::<usize>());
        Input {
            shape: shape.to_vec(),
            values,
        }
    }
}

/// Flat input tensors as handed to the function under test (reshape them inside).
pub type Flat<B> = Tensor<Autodiff<B>, 1>;

fn loss<B: Backend<FloatElem = f64>>(
    f: &dyn Fn(&[Flat<B>]) -> Flat<B>,
    xs: &[Flat<B>],
    u: &mut Option<Flat<B>>,
    dev: &B::Device,
) -> Flat<B> {
    let y = f(xs);
    let n = y.numel();
    let up = u
        .get_or_insert_with(|| Tensor::from_vec(lcg_values(n, 7, -1.0, 1.0), [n], dev))
        .clone();
    (y * up).sum()
}

/// Checks `f`'s gradients w.r.t. every input; panics naming `name`, the input and the element on
/// a mismatch. Returns the backward rules that ran.
#[track_caller]
pub fn check<B: Backend<FloatElem = f64>>(
    name: &str,
    inputs: &[Input],
    dev: &B::Device,
    f: impl Fn(&[Flat<B>]) -> Flat<B>,
) -> HashSet<&'static str> {
    let mut u = None;
    let leaves: Vec<Flat<B>> = inputs
        .iter()
        .map(|i| {
            Tensor::<Autodiff<B>, 1>::from_vec(i.values.clone(), [i.values.len()], dev)
                .require_grad()
        })
        .collect();
    let l = loss::<B>(&f, &leaves, &mut u, dev);
    let (grads, executed) = record_executed_rules(|| l.backward());
    for (k, inp) in inputs.iter().enumerate() {
        let analytic = match leaves[k].grad(&grads) {
            Some(g) => g.to_vec_f64(),
            None => vec![0.0; inp.values.len()],
        };
        let mut numeric = Vec::with_capacity(inp.values.len());
        for j in 0..inp.values.len() {
            let eval = |delta: f64| {
                let xs: Vec<Flat<B>> = inputs
                    .iter()
                    .enumerate()
                    .map(|(m, i)| {
                        let mut v = i.values.clone();
                        if m == k {
                            v[j] += delta;
                        }
                        Tensor::<Autodiff<B>, 1>::from_vec(v, [i.values.len()], dev)
                    })
                    .collect();
                loss::<B>(&f, &xs, &mut u.clone(), dev).scalar_f64()
            };
            numeric.push((eval(STEP) - eval(-STEP)) / (2.0 * STEP));
        }
        assert_close(
            &format!("gradcheck `{name}` input {k} (shape {:?})", inp.shape),
            &analytic,
            &numeric,
            RTOL,
            ATOL,
        );
    }
    executed
}
