//! `impl Backend for Autodiff<B>`: every float primitive runs on the inner backend and, when an
//! input is tracked and recording is on, records a node with its backward rule. The rules of the
//! primitives are here; those of fused composites are in `ops_fused.rs`. Int and bool ops pass
//! straight through (they carry no gradient).

use super::graph::{grad_enabled, Node, NodeRef};
use super::{ops_fused, ops_local_attention, AdTensor, Autodiff};
use crate::backend::{AttnMask, Backend};
use crate::composite::{self, sum_to_shape};
use crate::element::FloatElement;
use crate::ops::{BinaryOp, BoolBinaryOp, CmpOp, IntBinaryOp, ScalarOp, UnaryOp};
use std::ops::Range;

pub(crate) type P<B> = <B as Backend>::FloatPrim;

/// Parent links when recording is on and at least one input is tracked.
pub(crate) fn track<B: Backend>(inputs: &[&AdTensor<B>]) -> Option<Vec<Option<NodeRef<B>>>> {
    if !grad_enabled() || inputs.iter().all(|t| t.node.is_none()) {
        return None;
    }
    Some(inputs.iter().map(|t| t.node.clone()).collect())
}

/// Wraps `out` with a node for `op`.
pub(crate) fn tracked<B: Backend>(
    op: &'static str,
    parents: Vec<Option<NodeRef<B>>>,
    out: P<B>,
    rule: impl FnOnce(P<B>, &[bool]) -> Vec<Option<P<B>>> + Send + 'static,
) -> AdTensor<B> {
    AdTensor {
        inner: out,
        node: Some(Node::op(op, parents, Box::new(rule))),
    }
}

// Small inner-backend helpers for the rules.
pub(crate) fn el<B: Backend>(v: f64) -> B::FloatElem {
    B::FloatElem::from_f64_lossy(v)
}
pub(crate) fn mul<B: Backend>(a: P<B>, b: P<B>) -> P<B> {
    B::float_binary(a, b, BinaryOp::Mul)
}
pub(crate) fn div<B: Backend>(a: P<B>, b: P<B>) -> P<B> {
    B::float_binary(a, b, BinaryOp::Div)
}
pub(crate) fn add<B: Backend>(a: P<B>, b: P<B>) -> P<B> {
    B::float_binary(a, b, BinaryOp::Add)
}
pub(crate) fn sub<B: Backend>(a: P<B>, b: P<B>) -> P<B> {
    B::float_binary(a, b, BinaryOp::Sub)
}
pub(crate) fn neg<B: Backend>(a: P<B>) -> P<B> {
    B::float_unary(a, UnaryOp::Neg)
}
pub(crate) fn sc<B: Backend>(a: P<B>, s: f64, op: ScalarOp) -> P<B> {
    B::float_scalar(a, el::<B>(s), op)
}
pub(crate) fn zeros_of<B: Backend>(like: &P<B>) -> P<B> {
    composite::zeros::<B>(&B::float_shape(like), &B::float_device(like))
}

fn unary_saves(op: UnaryOp) -> (bool, bool) {
    // (save input, save output)
    match op {
        UnaryOp::Exp | UnaryOp::Sqrt | UnaryOp::Recip => (false, true),
        UnaryOp::Neg | UnaryOp::Sign | UnaryOp::Floor | UnaryOp::Ceil | UnaryOp::Round => {
            (false, false)
        }
        _ => (true, false),
    }
}

fn unary_grad<B: Backend>(op: UnaryOp, x: Option<P<B>>, y: Option<P<B>>, g: P<B>) -> P<B> {
    let x = || x.clone().expect("saved input");
    let y = || y.clone().expect("saved output");
    match op {
        UnaryOp::Neg => neg::<B>(g),
        UnaryOp::Exp => mul::<B>(g, y()),
        UnaryOp::Log => div::<B>(g, x()),
        UnaryOp::Log1p => div::<B>(g, sc::<B>(x(), 1.0, ScalarOp::Add)),
        UnaryOp::Sqrt => div::<B>(g, sc::<B>(y(), 2.0, ScalarOp::Mul)),
        UnaryOp::Sin => mul::<B>(g, B::float_unary(x(), UnaryOp::Cos)),
        UnaryOp::Cos => neg::<B>(mul::<B>(g, B::float_unary(x(), UnaryOp::Sin))),
        UnaryOp::Abs => mul::<B>(g, B::float_unary(x(), UnaryOp::Sign)),
        UnaryOp::Erf => {
            let x = x();
            let e = B::float_unary(neg::<B>(mul::<B>(x.clone(), x)), UnaryOp::Exp);
            mul::<B>(
                g,
                sc::<B>(e, std::f64::consts::FRAC_2_SQRT_PI, ScalarOp::Mul),
            )
        }
        UnaryOp::Recip => {
            let y = y();
            neg::<B>(mul::<B>(g, mul::<B>(y.clone(), y)))
        }
        UnaryOp::Sign | UnaryOp::Floor | UnaryOp::Ceil | UnaryOp::Round => zeros_of::<B>(&g),
    }
}

fn binary_grads<B: Backend>(
    op: BinaryOp,
    a: P<B>,
    b: P<B>,
    y: P<B>,
    g: P<B>,
    needs: &[bool],
) -> Vec<Option<P<B>>> {
    let (sa, sb) = (B::float_shape(&a), B::float_shape(&b));
    let (ga, gb): (Option<P<B>>, Option<P<B>>) = match op {
        BinaryOp::Add => (Some(g.clone()), Some(g)),
        BinaryOp::Sub => (Some(g.clone()), Some(neg::<B>(g))),
        BinaryOp::Mul => (
            needs[0].then(|| mul::<B>(g.clone(), b.clone())),
            needs[1].then(|| mul::<B>(g.clone(), a.clone())),
        ),
        BinaryOp::Div => (
            needs[0].then(|| div::<B>(g.clone(), b.clone())),
            needs[1].then(|| neg::<B>(div::<B>(mul::<B>(g.clone(), y.clone()), b.clone()))),
        ),
        BinaryOp::Pow => (
            needs[0].then(|| {
                let am1 = B::float_binary(
                    a.clone(),
                    sc::<B>(b.clone(), 1.0, ScalarOp::Sub),
                    BinaryOp::Pow,
                );
                mul::<B>(g.clone(), mul::<B>(b.clone(), am1))
            }),
            needs[1].then(|| {
                mul::<B>(
                    mul::<B>(g.clone(), y.clone()),
                    B::float_unary(a.clone(), UnaryOp::Log),
                )
            }),
        ),
        BinaryOp::Atan2 => {
            let r2 = add::<B>(
                mul::<B>(a.clone(), a.clone()),
                mul::<B>(b.clone(), b.clone()),
            );
            (
                needs[0].then(|| div::<B>(mul::<B>(g.clone(), b.clone()), r2.clone())),
                needs[1].then(|| neg::<B>(div::<B>(mul::<B>(g.clone(), a.clone()), r2.clone()))),
            )
        }
        BinaryOp::Max | BinaryOp::Min => {
            // Ties send the gradient to `a`.
            let a_wins = if op == BinaryOp::Max {
                B::float_cmp(a.clone(), b.clone(), CmpOp::Ge)
            } else {
                B::float_cmp(a.clone(), b.clone(), CmpOp::Le)
            };
            (
                needs[0].then(|| {
                    B::float_mask_fill(g.clone(), B::bool_not(a_wins.clone()), el::<B>(0.0))
                }),
                needs[1].then(|| B::float_mask_fill(g.clone(), a_wins.clone(), el::<B>(0.0))),
            )
        }
    };
    vec![
        ga.filter(|_| needs[0]).map(|g| sum_to_shape::<B>(g, &sa)),
        gb.filter(|_| needs[1]).map(|g| sum_to_shape::<B>(g, &sb)),
    ]
}

fn scalar_grad<B: Backend>(
    op: ScalarOp,
    s: f64,
    x: Option<P<B>>,
    y: Option<P<B>>,
    g: P<B>,
) -> P<B> {
    match op {
        ScalarOp::Add | ScalarOp::Sub => g,
        ScalarOp::RSub => neg::<B>(g),
        ScalarOp::Mul => sc::<B>(g, s, ScalarOp::Mul),
        ScalarOp::Div => sc::<B>(g, s, ScalarOp::Div),
        ScalarOp::RDiv => {
            // y = s / x: dy/dx = -y / x.
            let (x, y) = (x.expect("saved input"), y.expect("saved output"));
            neg::<B>(div::<B>(mul::<B>(g, y), x))
        }
        ScalarOp::Pow => {
            let x = x.expect("saved input");
            mul::<B>(
                g,
                sc::<B>(sc::<B>(x, s - 1.0, ScalarOp::Pow), s, ScalarOp::Mul),
            )
        }
    }
}

/// Inverse of a permutation.
fn inverse_perm(perm: &[usize]) -> Vec<usize> {
    let mut inv = vec![0; perm.len()];
    for (i, &p) in perm.iter().enumerate() {
        inv[p] = i;
    }
    inv
}

/// Gradient of an op that picked entries `idx` along `dim` from `x` of shape `shape`.
fn scatter_back<B: Backend>(
    g: P<B>,
    dim: usize,
    idx: B::IntPrim,
    shape: &[usize],
    device: &B::Device,
) -> P<B> {
    B::float_scatter_add(composite::zeros::<B>(shape, device), dim, idx, g)
}

impl<B: Backend> Backend for Autodiff<B> {
    type Device = B::Device;
    type FloatElem = B::FloatElem;
    type FloatPrim = AdTensor<B>;
    type IntPrim = B::IntPrim;
    type BoolPrim = B::BoolPrim;

    fn name() -> String {
        format!("autodiff<{}>", B::name())
    }

    fn sync(device: &Self::Device) {
        B::sync(device)
    }

    fn float_from_vec(
        data: Vec<Self::FloatElem>,
        shape: &[usize],
        device: &Self::Device,
    ) -> AdTensor<B> {
        AdTensor::untracked(B::float_from_vec(data, shape, device))
    }
    fn float_to_vec(x: &AdTensor<B>) -> Vec<Self::FloatElem> {
        B::float_to_vec(&x.inner)
    }
    fn float_shape(x: &AdTensor<B>) -> Vec<usize> {
        B::float_shape(&x.inner)
    }
    fn float_device(x: &AdTensor<B>) -> Self::Device {
        B::float_device(&x.inner)
    }
    fn float_full(shape: &[usize], value: Self::FloatElem, device: &Self::Device) -> AdTensor<B> {
        AdTensor::untracked(B::float_full(shape, value, device))
    }
    fn float_detach(x: AdTensor<B>) -> AdTensor<B> {
        AdTensor::untracked(x.inner)
    }

    fn float_unary(x: AdTensor<B>, op: UnaryOp) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_unary(x.inner, op));
        };
        let (sx, sy) = unary_saves(op);
        let xs = sx.then(|| x.inner.clone());
        let y = B::float_unary(x.inner, op);
        let ys = sy.then(|| y.clone());
        tracked(op.name(), parents, y, move |g, _| {
            vec![Some(unary_grad::<B>(op, xs, ys, g))]
        })
    }

    fn float_binary(a: AdTensor<B>, b: AdTensor<B>, op: BinaryOp) -> AdTensor<B> {
        let Some(parents) = track(&[&a, &b]) else {
            return AdTensor::untracked(B::float_binary(a.inner, b.inner, op));
        };
        if matches!(op, BinaryOp::Add | BinaryOp::Sub) {
            // The rule needs only the shapes; holding the inputs would keep their buffers alive
            // and stop the backend from writing the result into one of them.
            let (sa, sb) = (B::float_shape(&a.inner), B::float_shape(&b.inner));
            let y = B::float_binary(a.inner, b.inner, op);
            return tracked(op.name(), parents, y, move |g, needs| {
                let gb = needs[1].then(|| {
                    let g = g.clone();
                    let g = if op == BinaryOp::Sub { neg::<B>(g) } else { g };
                    sum_to_shape::<B>(g, &sb)
                });
                let ga = needs[0].then(|| sum_to_shape::<B>(g, &sa));
                vec![ga, gb]
            });
        }
        let (ai, bi) = (a.inner.clone(), b.inner.clone());
        let y = B::float_binary(a.inner, b.inner, op);
        let ys = y.clone();
        tracked(op.name(), parents, y, move |g, needs| {
            binary_grads::<B>(op, ai, bi, ys, g, needs)
        })
    }

    fn float_scalar(x: AdTensor<B>, s: Self::FloatElem, op: ScalarOp) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_scalar(x.inner, s, op));
        };
        let keep = matches!(op, ScalarOp::RDiv | ScalarOp::Pow);
        let xs = keep.then(|| x.inner.clone());
        let y = B::float_scalar(x.inner, s, op);
        let ys = (op == ScalarOp::RDiv).then(|| y.clone());
        let sf = s.to_f64_lossy();
        tracked(op.name(), parents, y, move |g, _| {
            vec![Some(scalar_grad::<B>(op, sf, xs, ys, g))]
        })
    }

    fn float_clamp(x: AdTensor<B>, lo: Self::FloatElem, hi: Self::FloatElem) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_clamp(x.inner, lo, hi));
        };
        let xs = x.inner.clone();
        let y = B::float_clamp(x.inner, lo, hi);
        tracked("clamp", parents, y, move |g, _| {
            let out = B::bool_binary(
                B::float_cmp_scalar(xs.clone(), lo, CmpOp::Lt),
                B::float_cmp_scalar(xs, hi, CmpOp::Gt),
                BoolBinaryOp::Or,
            );
            vec![Some(B::float_mask_fill(g, out, el::<B>(0.0)))]
        })
    }

    fn float_cmp(a: AdTensor<B>, b: AdTensor<B>, op: CmpOp) -> B::BoolPrim {
        B::float_cmp(a.inner, b.inner, op)
    }
    fn float_cmp_scalar(a: AdTensor<B>, s: Self::FloatElem, op: CmpOp) -> B::BoolPrim {
        B::float_cmp_scalar(a.inner, s, op)
    }

    fn float_where(cond: B::BoolPrim, a: AdTensor<B>, b: AdTensor<B>) -> AdTensor<B> {
        let Some(parents) = track(&[&a, &b]) else {
            return AdTensor::untracked(B::float_where(cond, a.inner, b.inner));
        };
        let (sa, sb) = (B::float_shape(&a.inner), B::float_shape(&b.inner));
        let c = cond.clone();
        let y = B::float_where(cond, a.inner, b.inner);
        tracked("where", parents, y, move |g, needs| {
            let zero = el::<B>(0.0);
            let ga = needs[0].then(|| {
                sum_to_shape::<B>(
                    B::float_mask_fill(g.clone(), B::bool_not(c.clone()), zero),
                    &sa,
                )
            });
            let gb = needs[1]
                .then(|| sum_to_shape::<B>(B::float_mask_fill(g.clone(), c.clone(), zero), &sb));
            vec![ga, gb]
        })
    }

    fn float_mask_fill(x: AdTensor<B>, mask: B::BoolPrim, value: Self::FloatElem) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_mask_fill(x.inner, mask, value));
        };
        let m = mask.clone();
        let y = B::float_mask_fill(x.inner, mask, value);
        tracked("mask_fill", parents, y, move |g, _| {
            vec![Some(B::float_mask_fill(g, m, el::<B>(0.0)))]
        })
    }

    fn float_matmul(a: AdTensor<B>, b: AdTensor<B>) -> AdTensor<B> {
        Self::float_matmul_t(a, b, false, false)
    }

    fn float_matmul_t(a: AdTensor<B>, b: AdTensor<B>, ta: bool, tb: bool) -> AdTensor<B> {
        let Some(parents) = track(&[&a, &b]) else {
            return AdTensor::untracked(B::float_matmul_t(a.inner, b.inner, ta, tb));
        };
        let (ai, bi) = (a.inner.clone(), b.inner.clone());
        let y = B::float_matmul_t(a.inner, b.inner, ta, tb);
        tracked("matmul", parents, y, move |g, needs| {
            let (sa, sb) = (B::float_shape(&ai), B::float_shape(&bi));
            // y = A B with A = op(a), B = op(b): dA = g B^T, dB = A^T g; transpose back where needed.
            let ga = needs[0].then(|| {
                let d = if ta {
                    B::float_matmul_t(bi.clone(), g.clone(), tb, true)
                } else {
                    B::float_matmul_t(g.clone(), bi.clone(), false, !tb)
                };
                sum_to_shape::<B>(d, &sa)
            });
            let gb = needs[1].then(|| {
                let d = if tb {
                    B::float_matmul_t(g.clone(), ai.clone(), true, ta)
                } else {
                    B::float_matmul_t(ai.clone(), g.clone(), !ta, false)
                };
                sum_to_shape::<B>(d, &sb)
            });
            vec![ga, gb]
        })
    }

    fn float_reshape(x: AdTensor<B>, shape: &[usize]) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_reshape(x.inner, shape));
        };
        let orig = B::float_shape(&x.inner);
        let y = B::float_reshape(x.inner, shape);
        tracked("reshape", parents, y, move |g, _| {
            vec![Some(B::float_reshape(g, &orig))]
        })
    }

    fn float_permute(x: AdTensor<B>, perm: &[usize]) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_permute(x.inner, perm));
        };
        let inv = inverse_perm(perm);
        let y = B::float_permute(x.inner, perm);
        tracked("permute", parents, y, move |g, _| {
            vec![Some(B::float_permute(g, &inv))]
        })
    }

    fn float_slice(x: AdTensor<B>, ranges: &[Range<usize>]) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_slice(x.inner, ranges));
        };
        let orig = B::float_shape(&x.inner);
        let dev = B::float_device(&x.inner);
        let r = ranges.to_vec();
        let y = B::float_slice(x.inner, ranges);
        tracked("slice", parents, y, move |g, _| {
            vec![Some(B::float_slice_assign(
                composite::zeros::<B>(&orig, &dev),
                &r,
                g,
            ))]
        })
    }

    fn float_slice_assign(
        x: AdTensor<B>,
        ranges: &[Range<usize>],
        values: AdTensor<B>,
    ) -> AdTensor<B> {
        let Some(parents) = track(&[&x, &values]) else {
            return AdTensor::untracked(B::float_slice_assign(x.inner, ranges, values.inner));
        };
        let r = ranges.to_vec();
        let vshape = B::float_shape(&values.inner);
        let y = B::float_slice_assign(x.inner, ranges, values.inner);
        tracked("slice_assign", parents, y, move |g, needs| {
            let gv = needs[1].then(|| B::float_slice(g.clone(), &r));
            let gx = needs[0].then(|| {
                let z = composite::zeros::<B>(&vshape, &B::float_device(&g));
                B::float_slice_assign(g.clone(), &r, z)
            });
            vec![gx, gv]
        })
    }

    fn float_cat(xs: Vec<AdTensor<B>>, dim: usize) -> AdTensor<B> {
        let refs: Vec<&AdTensor<B>> = xs.iter().collect();
        let Some(parents) = track(&refs) else {
            return AdTensor::untracked(B::float_cat(
                xs.into_iter().map(|t| t.inner).collect(),
                dim,
            ));
        };
        let sizes: Vec<usize> = xs.iter().map(|t| B::float_shape(&t.inner)[dim]).collect();
        let y = B::float_cat(xs.into_iter().map(|t| t.inner).collect(), dim);
        tracked("cat", parents, y, move |g, needs| {
            let shape = B::float_shape(&g);
            let mut start = 0;
            let mut out = Vec::with_capacity(sizes.len());
            for (i, &n) in sizes.iter().enumerate() {
                let r: Vec<Range<usize>> = shape
                    .iter()
                    .enumerate()
                    .map(|(d, &s)| if d == dim { start..start + n } else { 0..s })
                    .collect();
                out.push(needs[i].then(|| B::float_slice(g.clone(), &r)));
                start += n;
            }
            out
        })
    }

    fn float_expand(x: AdTensor<B>, shape: &[usize]) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_expand(x.inner, shape));
        };
        let orig = B::float_shape(&x.inner);
        let y = B::float_expand(x.inner, shape);
        tracked("expand", parents, y, move |g, _| {
            vec![Some(sum_to_shape::<B>(g, &orig))]
        })
    }

    fn float_sum_dim(x: AdTensor<B>, dim: usize) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_sum_dim(x.inner, dim));
        };
        let orig = B::float_shape(&x.inner);
        let y = B::float_sum_dim(x.inner, dim);
        tracked("sum_dim", parents, y, move |g, _| {
            vec![Some(B::float_expand(g, &orig))]
        })
    }

    fn float_max_dim(x: AdTensor<B>, dim: usize) -> (AdTensor<B>, B::IntPrim) {
        let Some(parents) = track(&[&x]) else {
            let (v, i) = B::float_max_dim(x.inner, dim);
            return (AdTensor::untracked(v), i);
        };
        let orig = B::float_shape(&x.inner);
        let dev = B::float_device(&x.inner);
        let (v, i) = B::float_max_dim(x.inner, dim);
        let is = i.clone();
        let t = tracked("max_dim", parents, v, move |g, _| {
            vec![Some(scatter_back::<B>(g, dim, is, &orig, &dev))]
        });
        (t, i)
    }

    fn float_cumsum(x: AdTensor<B>, dim: usize) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_cumsum(x.inner, dim));
        };
        let y = B::float_cumsum(x.inner, dim);
        tracked("cumsum", parents, y, move |g, _| {
            // Reverse cumsum: total - cumsum + g.
            let total = B::float_sum_dim(g.clone(), dim);
            let c = B::float_cumsum(g.clone(), dim);
            vec![Some(add::<B>(B::float_binary(total, c, BinaryOp::Sub), g))]
        })
    }

    fn float_gather(x: AdTensor<B>, dim: usize, idx: B::IntPrim) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_gather(x.inner, dim, idx));
        };
        let orig = B::float_shape(&x.inner);
        let dev = B::float_device(&x.inner);
        let is = idx.clone();
        let y = B::float_gather(x.inner, dim, idx);
        tracked("gather", parents, y, move |g, _| {
            vec![Some(scatter_back::<B>(g, dim, is, &orig, &dev))]
        })
    }

    fn float_scatter_add(
        x: AdTensor<B>,
        dim: usize,
        idx: B::IntPrim,
        src: AdTensor<B>,
    ) -> AdTensor<B> {
        let Some(parents) = track(&[&x, &src]) else {
            return AdTensor::untracked(B::float_scatter_add(x.inner, dim, idx, src.inner));
        };
        let is = idx.clone();
        let y = B::float_scatter_add(x.inner, dim, idx, src.inner);
        tracked("scatter_add", parents, y, move |g, needs| {
            let gs = needs[1].then(|| B::float_gather(g.clone(), dim, is));
            vec![Some(g), gs]
        })
    }

    fn float_index_select(x: AdTensor<B>, dim: usize, idx: B::IntPrim) -> AdTensor<B> {
        let Some(parents) = track(&[&x]) else {
            return AdTensor::untracked(B::float_index_select(x.inner, dim, idx));
        };
        let orig = B::float_shape(&x.inner);
        let dev = B::float_device(&x.inner);
        let is = idx.clone();
        let y = B::float_index_select(x.inner, dim, idx);
        tracked("index_select", parents, y, move |g, _| {
            let full = composite::expand_index::<B>(is, dim, &B::float_shape(&g));
            vec![Some(scatter_back::<B>(g, dim, full, &orig, &dev))]
        })
    }

    fn float_sort(x: AdTensor<B>, dim: usize, descending: bool) -> (AdTensor<B>, B::IntPrim) {
        let Some(parents) = track(&[&x]) else {
            let (v, i) = B::float_sort(x.inner, dim, descending);
            return (AdTensor::untracked(v), i);
        };
        let orig = B::float_shape(&x.inner);
        let dev = B::float_device(&x.inner);
        let (v, i) = B::float_sort(x.inner, dim, descending);
        let is = i.clone();
        let t = tracked("sort", parents, v, move |g, _| {
            vec![Some(scatter_back::<B>(g, dim, is, &orig, &dev))]
        });
        (t, i)
    }

    fn float_topk(
        x: AdTensor<B>,
        k: usize,
        dim: usize,
        largest: bool,
    ) -> (AdTensor<B>, B::IntPrim) {
        let Some(parents) = track(&[&x]) else {
            let (v, i) = B::float_topk(x.inner, k, dim, largest);
            return (AdTensor::untracked(v), i);
        };
        let orig = B::float_shape(&x.inner);
        let dev = B::float_device(&x.inner);
        let (v, i) = B::float_topk(x.inner, k, dim, largest);
        let is = i.clone();
        let t = tracked("topk", parents, v, move |g, _| {
            vec![Some(scatter_back::<B>(g, dim, is, &orig, &dev))]
        });
        (t, i)
    }

    fn float_to_int(x: AdTensor<B>) -> B::IntPrim {
        B::float_to_int(x.inner)
    }
    fn float_to_bool(x: AdTensor<B>) -> B::BoolPrim {
        B::float_to_bool(x.inner)
    }

    // ------------------------------------------------------------ composites with their own rules
    fn float_tanh(x: AdTensor<B>) -> AdTensor<B> {
        ops_fused::tanh(x)
    }
    fn float_sigmoid(x: AdTensor<B>) -> AdTensor<B> {
        ops_fused::sigmoid(x)
    }
    fn float_relu(x: AdTensor<B>) -> AdTensor<B> {
        ops_fused::relu(x)
    }
    fn float_gelu(x: AdTensor<B>) -> AdTensor<B> {
        ops_fused::gelu(x)
    }
    fn float_elu(x: AdTensor<B>, alpha: Self::FloatElem) -> AdTensor<B> {
        ops_fused::elu(x, alpha)
    }
    fn float_softplus(x: AdTensor<B>) -> AdTensor<B> {
        ops_fused::softplus(x)
    }
    fn float_softmax(x: AdTensor<B>, dim: usize) -> AdTensor<B> {
        ops_fused::softmax(x, dim)
    }
    fn float_log_softmax(x: AdTensor<B>, dim: usize) -> AdTensor<B> {
        ops_fused::log_softmax(x, dim)
    }
    fn float_masked_softmax(x: AdTensor<B>, mask: B::BoolPrim, dim: usize) -> AdTensor<B> {
        ops_fused::masked_softmax(x, mask, dim)
    }
    fn float_layer_norm(
        x: AdTensor<B>,
        gamma: Option<AdTensor<B>>,
        beta: Option<AdTensor<B>>,
        eps: f64,
    ) -> AdTensor<B> {
        ops_fused::layer_norm(x, gamma, beta, eps)
    }
    fn float_gather_attention(
        q: AdTensor<B>,
        k: AdTensor<B>,
        v: AdTensor<B>,
        index: B::IntPrim,
        scale: f64,
        drop: Option<AdTensor<B>>,
    ) -> AdTensor<B> {
        ops_local_attention::gather_attention(q, k, v, index, scale, drop)
    }
    fn float_attention(
        q: AdTensor<B>,
        k: AdTensor<B>,
        v: AdTensor<B>,
        mask: AttnMask<Self>,
        scale: f64,
    ) -> AdTensor<B> {
        ops_fused::attention(q, k, v, mask, scale)
    }

    // ------------------------------------------------------------ int: pass-through
    fn int_from_vec(data: Vec<i64>, shape: &[usize], device: &Self::Device) -> B::IntPrim {
        B::int_from_vec(data, shape, device)
    }
    fn int_to_vec(x: &B::IntPrim) -> Vec<i64> {
        B::int_to_vec(x)
    }
    fn int_shape(x: &B::IntPrim) -> Vec<usize> {
        B::int_shape(x)
    }
    fn int_device(x: &B::IntPrim) -> Self::Device {
        B::int_device(x)
    }
    fn int_reshape(x: B::IntPrim, shape: &[usize]) -> B::IntPrim {
        B::int_reshape(x, shape)
    }
    fn int_permute(x: B::IntPrim, perm: &[usize]) -> B::IntPrim {
        B::int_permute(x, perm)
    }
    fn int_slice(x: B::IntPrim, ranges: &[Range<usize>]) -> B::IntPrim {
        B::int_slice(x, ranges)
    }
    fn int_cat(xs: Vec<B::IntPrim>, dim: usize) -> B::IntPrim {
        B::int_cat(xs, dim)
    }
    fn int_expand(x: B::IntPrim, shape: &[usize]) -> B::IntPrim {
        B::int_expand(x, shape)
    }
    fn int_binary(a: B::IntPrim, b: B::IntPrim, op: IntBinaryOp) -> B::IntPrim {
        B::int_binary(a, b, op)
    }
    fn int_scalar(a: B::IntPrim, s: i64, op: IntBinaryOp) -> B::IntPrim {
        B::int_scalar(a, s, op)
    }
    fn int_cmp(a: B::IntPrim, b: B::IntPrim, op: CmpOp) -> B::BoolPrim {
        B::int_cmp(a, b, op)
    }
    fn int_cmp_scalar(a: B::IntPrim, s: i64, op: CmpOp) -> B::BoolPrim {
        B::int_cmp_scalar(a, s, op)
    }
    fn int_where(cond: B::BoolPrim, a: B::IntPrim, b: B::IntPrim) -> B::IntPrim {
        B::int_where(cond, a, b)
    }
    fn int_sum_dim(x: B::IntPrim, dim: usize) -> B::IntPrim {
        B::int_sum_dim(x, dim)
    }
    fn int_cumsum(x: B::IntPrim, dim: usize) -> B::IntPrim {
        B::int_cumsum(x, dim)
    }
    fn int_gather(x: B::IntPrim, dim: usize, idx: B::IntPrim) -> B::IntPrim {
        B::int_gather(x, dim, idx)
    }
    fn int_index_select(x: B::IntPrim, dim: usize, idx: B::IntPrim) -> B::IntPrim {
        B::int_index_select(x, dim, idx)
    }
    fn int_to_float(x: B::IntPrim) -> AdTensor<B> {
        AdTensor::untracked(B::int_to_float(x))
    }
    fn int_to_bool(x: B::IntPrim) -> B::BoolPrim {
        B::int_to_bool(x)
    }

    // ------------------------------------------------------------ bool: pass-through
    fn bool_from_vec(data: Vec<bool>, shape: &[usize], device: &Self::Device) -> B::BoolPrim {
        B::bool_from_vec(data, shape, device)
    }
    fn bool_to_vec(x: &B::BoolPrim) -> Vec<bool> {
        B::bool_to_vec(x)
    }
    fn bool_shape(x: &B::BoolPrim) -> Vec<usize> {
        B::bool_shape(x)
    }
    fn bool_device(x: &B::BoolPrim) -> Self::Device {
        B::bool_device(x)
    }
    fn bool_reshape(x: B::BoolPrim, shape: &[usize]) -> B::BoolPrim {
        B::bool_reshape(x, shape)
    }
    fn bool_permute(x: B::BoolPrim, perm: &[usize]) -> B::BoolPrim {
        B::bool_permute(x, perm)
    }
    fn bool_slice(x: B::BoolPrim, ranges: &[Range<usize>]) -> B::BoolPrim {
        B::bool_slice(x, ranges)
    }
    fn bool_cat(xs: Vec<B::BoolPrim>, dim: usize) -> B::BoolPrim {
        B::bool_cat(xs, dim)
    }
    fn bool_expand(x: B::BoolPrim, shape: &[usize]) -> B::BoolPrim {
        B::bool_expand(x, shape)
    }
    fn bool_not(x: B::BoolPrim) -> B::BoolPrim {
        B::bool_not(x)
    }
    fn bool_binary(a: B::BoolPrim, b: B::BoolPrim, op: BoolBinaryOp) -> B::BoolPrim {
        B::bool_binary(a, b, op)
    }
    fn bool_to_int(x: B::BoolPrim) -> B::IntPrim {
        B::bool_to_int(x)
    }
    fn bool_to_float(x: B::BoolPrim) -> AdTensor<B> {
        AdTensor::untracked(B::bool_to_float(x))
    }
}
