//! The backend conformance suite: generic checks over the `Backend` trait only, run by every
//! backend crate through `backend_conformance_tests!(BackendType, device_expr)`. Each check
//! compares a backend against the f64 host reference in `reference.rs` with the tolerance from
//! `tolerance::<B::FloatElem>()` (1e-5 relative + 1e-6 absolute for f32: a few ulps of rounding
//! per op on values of order one), over regular, empty, singleton and broadcast shapes. Composite
//! overrides are also compared against the trait's default composites.

// `x.slice(&[a..b])` (leading-dim ranges) is the intended API, not a mistaken Vec of a range.
#![allow(clippy::single_range_in_vec_init)]

use super::reference::{self as r, Host};
use super::{assert_close, lcg_values, tolerance};
use crate::backend::{AttnMask, Backend};
use crate::composite;
use crate::element::FloatElement;
use crate::ops::{BinaryOp, CmpOp, IntBinaryOp, ScalarOp, UnaryOp};
use crate::tensor::{attention, knn, layer_norm, BoolTensor, IntTensor, Mask, Tensor};

mod local;
mod optim;
pub use local::gather_attention_check;
pub use optim::optimiser_check;

fn ten<B: Backend, const D: usize>(h: &Host, dev: &B::Device) -> Tensor<B, D> {
    let mut s = [0usize; D];
    s.copy_from_slice(&h.shape);
    Tensor::from_vec(h.data.clone(), s, dev)
}

fn host<B: Backend, const D: usize>(t: &Tensor<B, D>) -> Host {
    Host::new(t.to_vec_f64(), &t.shape())
}

fn rnd(shape: &[usize], seed: u64, lo: f64, hi: f64) -> Host {
    Host::new(lcg_values(shape.iter().product(), seed, lo, hi), shape)
}

#[track_caller]
fn close<B: Backend>(what: &str, got: &Host, want: &Host) {
    assert_eq!(
        got.shape, want.shape,
        "{what}: shape {:?}, expected {:?}",
        got.shape, want.shape
    );
    let (rt, at) = tolerance::<B::FloatElem>();
    assert_close(
        &format!("{} {what}", B::name()),
        &got.data,
        &want.data,
        rt,
        at,
    );
}

#[track_caller]
fn close_prim<B: Backend>(what: &str, got: &B::FloatPrim, want: &B::FloatPrim) {
    let g = Host::new(
        B::float_to_vec(got)
            .iter()
            .map(|v| v.to_f64_lossy())
            .collect(),
        &B::float_shape(got),
    );
    let w = Host::new(
        B::float_to_vec(want)
            .iter()
            .map(|v| v.to_f64_lossy())
            .collect(),
        &B::float_shape(want),
    );
    close::<B>(what, &g, &w);
}

/// Rounds a host array to the backend's precision (so references start from the same inputs).
fn rounded<B: Backend>(h: &Host) -> Host {
    Host::new(
        h.data
            .iter()
            .map(|&v| B::FloatElem::from_f64_lossy(v).to_f64_lossy())
            .collect(),
        &h.shape,
    )
}

pub fn creation_and_io<B: Backend>(dev: &B::Device) {
    let x = Tensor::<B, 2>::from_vec(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [2, 3], dev);
    assert_eq!(x.dims(), [2, 3]);
    assert_eq!(x.to_vec_f64(), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    let e = Tensor::<B, 2>::zeros([0, 3], dev);
    assert_eq!(e.dims(), [0, 3]);
    assert!(e.to_vec().is_empty());
    let s = Tensor::<B, 2>::full([1, 1], 2.5, dev);
    assert_eq!(s.to_vec_f64(), vec![2.5]);
    assert_eq!(s.scalar_f64(), 2.5);
    let i = IntTensor::<B, 2>::from_vec(vec![1, -2, 3, 4], [2, 2], dev);
    assert_eq!(i.to_vec(), vec![1, -2, 3, 4]);
    let b = BoolTensor::<B, 1>::from_vec(vec![true, false], [2], dev);
    assert_eq!(b.to_vec(), vec![true, false]);
    assert_eq!(B::float_device(x.primitive()), *dev);
}

pub fn unary_ops<B: Backend>(dev: &B::Device) {
    for (k, op) in UnaryOp::ALL.into_iter().enumerate() {
        let (lo, hi) = match op {
            UnaryOp::Log | UnaryOp::Sqrt | UnaryOp::Recip => (0.1, 3.0),
            UnaryOp::Log1p => (-0.9, 3.0),
            _ => (-3.0, 3.0),
        };
        for shape in [vec![3, 5], vec![0, 4], vec![1, 1]] {
            let h = rounded::<B>(&rnd(&shape, 10 + k as u64, lo, hi));
            let got = host(&ten::<B, 2>(&h, dev).unary(op));
            let want = Host::new(h.data.iter().map(|&v| op.apply_f64(v)).collect(), &h.shape);
            close::<B>(op.name(), &got, &want);
        }
    }
}

pub fn binary_ops_broadcast<B: Backend>(dev: &B::Device) {
    let shapes: [(&[usize], &[usize]); 5] = [
        (&[2, 3], &[2, 3]),
        (&[2, 1], &[1, 3]),
        (&[1, 1], &[2, 3]),
        (&[0, 3], &[1, 3]),
        (&[2, 3, 4], &[2, 1, 4]),
    ];
    for (k, op) in BinaryOp::ALL.into_iter().enumerate() {
        for (sa, sb) in shapes {
            let (lo, hi) = if op == BinaryOp::Pow {
                (0.5, 2.0)
            } else {
                (-2.0, 2.0)
            };
            let a = rounded::<B>(&rnd(sa, 20 + k as u64, lo, hi));
            let mut b = rounded::<B>(&rnd(sb, 40 + k as u64, lo, hi));
            if op == BinaryOp::Div {
                b.data
                    .iter_mut()
                    .for_each(|v| *v = if v.abs() < 0.3 { 0.5 } else { *v });
            }
            let want = r::zip(&a, &b, |x, y| op.apply_f64(x, y));
            let got = match sa.len() {
                2 => host(&ten::<B, 2>(&a, dev).binary(&ten::<B, 2>(&b, dev), op)),
                _ => host(&ten::<B, 3>(&a, dev).binary(&ten::<B, 3>(&b, dev), op)),
            };
            close::<B>(&format!("{} {sa:?} {sb:?}", op.name()), &got, &want);
            // Swapped operand order exercises the other broadcast side.
            let want = r::zip(&b, &a, |x, y| op.apply_f64(x, y));
            let got = match sa.len() {
                2 => host(&ten::<B, 2>(&b, dev).binary(&ten::<B, 2>(&a, dev), op)),
                _ => host(&ten::<B, 3>(&b, dev).binary(&ten::<B, 3>(&a, dev), op)),
            };
            if op != BinaryOp::Div && op != BinaryOp::Pow {
                close::<B>(&format!("{} {sb:?} {sa:?}", op.name()), &got, &want);
            }
        }
    }
    // Large enough to take the parallel path.
    let a = rounded::<B>(&rnd(&[64, 1024], 1, -1.0, 1.0));
    let b = rounded::<B>(&rnd(&[1, 1024], 2, -1.0, 1.0));
    close::<B>(
        "add large",
        &host(&(ten::<B, 2>(&a, dev) + ten::<B, 2>(&b, dev))),
        &r::zip(&a, &b, |x, y| x + y),
    );
}

pub fn scalar_ops_and_clamp<B: Backend>(dev: &B::Device) {
    let h = rounded::<B>(&rnd(&[4, 3], 3, 0.2, 2.0));
    let x = ten::<B, 2>(&h, dev);
    for op in ScalarOp::ALL {
        let got = host(&x.scalar_op(1.5, op));
        let want = Host::new(
            h.data.iter().map(|&v| op.apply_f64(v, 1.5)).collect(),
            &h.shape,
        );
        close::<B>(op.name(), &got, &want);
    }
    let got = host(&x.clamp(0.5, 1.5));
    let want = Host::new(
        h.data.iter().map(|&v| v.clamp(0.5, 1.5)).collect(),
        &h.shape,
    );
    close::<B>("clamp", &got, &want);
    let got = host(&x.clamp_min(1.0));
    close::<B>(
        "clamp_min",
        &got,
        &Host::new(h.data.iter().map(|&v| v.max(1.0)).collect(), &h.shape),
    );
    // Operators.
    close::<B>(
        "x*2+1",
        &host(&(x.clone() * 2.0 + 1.0)),
        &Host::new(h.data.iter().map(|&v| v * 2.0 + 1.0).collect(), &h.shape),
    );
    close::<B>(
        "1-x",
        &host(&(1.0 - &x)),
        &Host::new(h.data.iter().map(|&v| 1.0 - v).collect(), &h.shape),
    );
    close::<B>(
        "-x",
        &host(&(-&x)),
        &Host::new(h.data.iter().map(|&v| -v).collect(), &h.shape),
    );
}

pub fn compare_where_mask<B: Backend>(dev: &B::Device) {
    let a = Tensor::<B, 2>::from_vec(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [2, 3], dev);
    let b = Tensor::<B, 2>::from_vec(vec![3.0, 2.0, 1.0], [1, 3], dev);
    let want = |op: CmpOp| -> Vec<bool> {
        let av = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let bv = [3.0, 2.0, 1.0];
        (0..6).map(|i| op.apply(av[i], bv[i % 3])).collect()
    };
    for op in CmpOp::ALL {
        assert_eq!(a.cmp(&b, op).to_vec(), want(op), "{} cmp {op:?}", B::name());
    }
    assert_eq!(
        a.greater_elem(3.0).to_vec(),
        vec![false, false, false, true, true, true]
    );
    assert_eq!(
        a.lower_equal_elem(2.0).to_vec(),
        vec![true, true, false, false, false, false]
    );
    let cond = BoolTensor::<B, 2>::from_vec(vec![true, false], [2, 1], dev);
    let w = Tensor::where_cond(&cond, &a, &b);
    assert_eq!(w.to_vec_f64(), vec![1.0, 2.0, 3.0, 3.0, 2.0, 1.0]);
    let m = BoolTensor::<B, 2>::from_vec(vec![false, true, false], [1, 3], dev);
    assert_eq!(
        a.mask_fill(&m, -1.0).to_vec_f64(),
        vec![1.0, -1.0, 3.0, 4.0, -1.0, 6.0]
    );
    let full =
        BoolTensor::<B, 2>::from_vec(vec![true, false, false, false, false, true], [2, 3], dev);
    assert_eq!(
        a.mask_fill(&full, 0.0).to_vec_f64(),
        vec![0.0, 2.0, 3.0, 4.0, 5.0, 0.0]
    );
    let nan = Tensor::<B, 1>::from_vec(vec![f64::NAN, 1.0], [2], dev);
    assert_eq!(nan.is_nan().to_vec(), vec![true, false]);
}

pub fn matmul_batched<B: Backend>(dev: &B::Device) {
    let cases: [(&[usize], &[usize]); 6] = [
        (&[2, 3], &[3, 4]),
        (&[1, 1], &[1, 1]),
        (&[2, 0], &[0, 3]),
        (&[33, 17], &[17, 65]),
        (&[2, 1, 3, 4], &[1, 3, 4, 5]),
        (&[3, 4, 5, 6], &[1, 1, 6, 2]),
    ];
    for (k, (sa, sb)) in cases.into_iter().enumerate() {
        let a = rounded::<B>(&rnd(sa, 60 + k as u64, -1.0, 1.0));
        let b = rounded::<B>(&rnd(sb, 70 + k as u64, -1.0, 1.0));
        let want = r::matmul(&a, &b);
        let got = if sa.len() == 2 {
            host(&ten::<B, 2>(&a, dev).matmul(&ten::<B, 2>(&b, dev)))
        } else {
            host(&ten::<B, 4>(&a, dev).matmul(&ten::<B, 4>(&b, dev)))
        };
        close::<B>(&format!("matmul {sa:?} @ {sb:?}"), &got, &want);
    }
    // Transposed operands.
    let a = rounded::<B>(&rnd(&[2, 5, 3], 80, -1.0, 1.0));
    let b = rounded::<B>(&rnd(&[2, 4, 5], 81, -1.0, 1.0));
    let (ta, tb) = (ten::<B, 3>(&a, dev), ten::<B, 3>(&b, dev));
    let want = host(&ta.transpose().matmul(&tb.transpose()));
    close::<B>(
        "matmul_t(T, T)",
        &host(&ta.matmul_t(&tb, true, true)),
        &want,
    );
    let c = rounded::<B>(&rnd(&[2, 3, 5], 82, -1.0, 1.0));
    let tc = ten::<B, 3>(&c, dev);
    close::<B>(
        "matmul_t(T, N)",
        &host(&ta.matmul_t(&tb.transpose(), true, false)),
        &want,
    );
    close::<B>(
        "matmul_t(N, T)",
        &host(&tc.matmul_t(&tb, false, true)),
        &host(&tc.matmul(&tb.transpose())),
    );
    // Composite default agrees.
    let d = composite::matmul_t::<B>(ta.primitive().clone(), tb.primitive().clone(), true, true);
    close_prim::<B>(
        "composite matmul_t",
        &d,
        ta.matmul_t(&tb, true, true).primitive(),
    );
}

pub fn layout_ops<B: Backend>(dev: &B::Device) {
    let h = rnd(&[2, 3, 4], 90, -1.0, 1.0);
    let h = rounded::<B>(&h);
    let x = ten::<B, 3>(&h, dev);
    // permute
    let p = x.permute([2, 0, 1]);
    assert_eq!(p.dims(), [4, 2, 3]);
    let pv = p.to_vec_f64();
    for (i, j, k) in (0..2).flat_map(|i| (0..3).flat_map(move |j| (0..4).map(move |k| (i, j, k)))) {
        assert_eq!(pv[k * 6 + i * 3 + j], h.data[i * 12 + j * 4 + k], "permute");
    }
    // reshape with inference
    assert_eq!(x.reshape([6, usize::MAX]).dims(), [6, 4]);
    // slice
    let s = x.slice(&[0..2, 1..3, 2..4]);
    let want: Vec<f64> = (0..2)
        .flat_map(|i| (1..3).flat_map(move |j| (2..4).map(move |k| (i, j, k))))
        .map(|(i, j, k)| h.data[i * 12 + j * 4 + k])
        .collect();
    assert_eq!(s.to_vec_f64(), want, "slice");
    assert_eq!(x.slice(&[0..0]).dims(), [0, 3, 4]);
    // slice_assign
    let v = Tensor::<B, 3>::full([1, 2, 2], 9.0, dev);
    let a = x.slice_assign(&[1..2, 0..2, 1..3], &v);
    let av = a.to_vec_f64();
    for (idx, val) in av.iter().enumerate() {
        let (i, j, k) = (idx / 12, idx / 4 % 3, idx % 4);
        let inside = i == 1 && j < 2 && (1..3).contains(&k);
        assert_eq!(
            *val,
            if inside { 9.0 } else { h.data[idx] },
            "slice_assign at {idx}"
        );
    }
    // cat, including an empty part
    let e = Tensor::<B, 3>::zeros([2, 0, 4], dev);
    let c = Tensor::cat(&[x.clone(), e, x.slice(&[0..2, 0..1])], 1);
    assert_eq!(c.dims(), [2, 4, 4]);
    let cv = c.to_vec_f64();
    assert_eq!(&cv[..12], &h.data[..12]);
    assert_eq!(&cv[12..16], &h.data[..4]);
    // expand
    let b = Tensor::<B, 3>::from_vec(vec![1.0, 2.0], [2, 1, 1], dev).expand([2, 2, 3]);
    assert_eq!(
        b.to_vec_f64(),
        vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    );
    // stack, squeeze, unsqueeze, flatten, transpose
    let st = Tensor::<B, 2>::stack::<3>(
        &[
            x.slice(&[0..1]).squeeze::<2>(0),
            x.slice(&[1..2]).squeeze::<2>(0),
        ],
        0,
    );
    assert_eq!(st.to_vec_f64(), h.data);
    assert_eq!(x.flatten::<2>(0, 1).dims(), [6, 4]);
    assert_eq!(x.unsqueeze_dim::<4>(1).dims(), [2, 1, 3, 4]);
    assert_eq!(x.transpose().dims(), [2, 4, 3]);
    // int and bool layout
    let i = IntTensor::<B, 2>::from_vec(vec![0, 1, 2, 3, 4, 5], [2, 3], dev);
    assert_eq!(i.permute([1, 0]).to_vec(), vec![0, 3, 1, 4, 2, 5]);
    assert_eq!(i.slice(&[1..2, 1..3]).to_vec(), vec![4, 5]);
    assert_eq!(IntTensor::cat(&[i.clone(), i.clone()], 0).dims(), [4, 3]);
    assert_eq!(
        i.slice(&[0..1]).expand([3, 3]).to_vec(),
        vec![0, 1, 2, 0, 1, 2, 0, 1, 2]
    );
    let bt = BoolTensor::<B, 2>::from_vec(vec![true, false, false, true, true, false], [2, 3], dev);
    assert_eq!(
        bt.permute([1, 0]).to_vec(),
        vec![true, true, false, true, false, false]
    );
    assert_eq!(bt.slice(&[0..1, 0..2]).to_vec(), vec![true, false]);
    assert_eq!(BoolTensor::cat(&[bt.clone(), bt.clone()], 1).dims(), [2, 6]);
    assert_eq!(
        bt.slice(&[0..1]).expand([2, 3]).to_vec(),
        vec![true, false, false, true, false, false]
    );
    assert_eq!(bt.reshape([3, 2]).dims(), [3, 2]);
}

pub fn reductions<B: Backend>(dev: &B::Device) {
    let h = rounded::<B>(&rnd(&[2, 3, 4], 100, -2.0, 2.0));
    let x = ten::<B, 3>(&h, dev);
    for dim in 0..3 {
        close::<B>(
            &format!("sum_dim {dim}"),
            &host(&x.sum_dim(dim)),
            &r::reduce(&h, dim, |l| l.iter().sum()),
        );
        close::<B>(
            &format!("mean_dim {dim}"),
            &host(&x.mean_dim(dim)),
            &r::reduce(&h, dim, |l| l.iter().sum::<f64>() / l.len() as f64),
        );
        let (m, i) = x.max_dim_with_indices(dim);
        close::<B>(
            &format!("max_dim {dim}"),
            &host(&m),
            &r::reduce(&h, dim, |l| {
                l.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            }),
        );
        let wi = r::reduce(&h, dim, |l| {
            let m = l.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            l.iter().position(|&v| v == m).unwrap() as f64
        });
        assert_eq!(
            i.to_vec().iter().map(|&v| v as f64).collect::<Vec<_>>(),
            wi.data,
            "argmax dim {dim}"
        );
        close::<B>(
            &format!("cumsum {dim}"),
            &host(&x.cumsum(dim)),
            &r::lanewise(&h, dim, |l| {
                let mut s = 0.0;
                l.iter()
                    .map(|v| {
                        s += v;
                        s
                    })
                    .collect()
            }),
        );
        close::<B>(
            &format!("min_dim {dim}"),
            &host(&x.min_dim(dim)),
            &r::reduce(&h, dim, |l| l.iter().cloned().fold(f64::INFINITY, f64::min)),
        );
    }
    close::<B>(
        "sum",
        &host(&x.sum()),
        &Host::new(vec![h.data.iter().sum()], &[1]),
    );
    close::<B>(
        "mean",
        &host(&x.mean()),
        &Host::new(vec![h.data.iter().sum::<f64>() / 24.0], &[1]),
    );
    // First index among ties.
    let t = Tensor::<B, 2>::from_vec(vec![1.0, 3.0, 3.0, 0.0], [1, 4], dev);
    assert_eq!(t.argmax(1).to_vec(), vec![1]);
    // Empty reduced dim sums to 0.
    let e = Tensor::<B, 2>::zeros([3, 0], dev);
    assert_eq!(e.sum_dim(1).to_vec_f64(), vec![0.0, 0.0, 0.0]);
    // Large reduction along the last dim and a middle dim (parallel paths).
    let big = rounded::<B>(&rnd(&[64, 600], 101, -1.0, 1.0));
    let bt = ten::<B, 2>(&big, dev);
    let (rt, _) = tolerance::<B::FloatElem>();
    let want = r::reduce(&big, 1, |l| l.iter().sum());
    assert_close(
        "sum large",
        &host(&bt.sum_dim(1)).data,
        &want.data,
        rt * 10.0,
        1e-4,
    );
    let want = r::reduce(&big, 0, |l| l.iter().sum());
    assert_close(
        "sum large dim0",
        &host(&bt.sum_dim(0)).data,
        &want.data,
        rt * 10.0,
        1e-4,
    );
    // Int reductions.
    let i = IntTensor::<B, 2>::from_vec(vec![1, 2, 3, 4, 5, 6], [2, 3], dev);
    assert_eq!(i.sum_dim(0).to_vec(), vec![5, 7, 9]);
    assert_eq!(i.cumsum(1).to_vec(), vec![1, 3, 6, 4, 9, 15]);
}

pub fn indexing<B: Backend>(dev: &B::Device) {
    let h = rounded::<B>(&rnd(&[2, 4, 3], 110, -1.0, 1.0));
    let x = ten::<B, 3>(&h, dev);
    let idx = IntTensor::<B, 3>::from_vec(vec![3, 0, 1, 1, 1, 2, 0, 3, 3, 2, 2, 0], [2, 2, 3], dev);
    let g = x.gather(1, &idx).to_vec_f64();
    let iv = idx.to_vec();
    for a in 0..2 {
        for b in 0..2 {
            for c in 0..3 {
                let j = iv[a * 6 + b * 3 + c] as usize;
                assert_eq!(g[a * 6 + b * 3 + c], h.data[a * 12 + j * 3 + c], "gather");
            }
        }
    }
    // scatter_add with duplicate indices accumulates.
    let z = Tensor::<B, 3>::zeros([2, 4, 3], dev);
    let src = Tensor::<B, 3>::ones([2, 2, 3], dev);
    let s = z.scatter_add(1, &idx, &src).to_vec_f64();
    let mut want = [0.0; 24];
    for a in 0..2 {
        for b in 0..2 {
            for c in 0..3 {
                want[a * 12 + iv[a * 6 + b * 3 + c] as usize * 3 + c] += 1.0;
            }
        }
    }
    assert_eq!(s, want.to_vec(), "scatter_add");
    // index_select along each dim.
    let sel = IntTensor::<B, 1>::from_vec(vec![2, 0, 2], [3], dev);
    let y = x.index_select(1, &sel);
    assert_eq!(y.dims(), [2, 3, 3]);
    let yv = y.to_vec_f64();
    for a in 0..2 {
        for (j, &s) in [2usize, 0, 2].iter().enumerate() {
            for c in 0..3 {
                assert_eq!(
                    yv[a * 9 + j * 3 + c],
                    h.data[a * 12 + s * 3 + c],
                    "index_select"
                );
            }
        }
    }
    let y2 = x.index_select(2, &IntTensor::<B, 1>::from_vec(vec![1], [1], dev));
    assert_eq!(y2.dims(), [2, 4, 1]);
    assert_eq!(y2.to_vec_f64()[1], h.data[4]);
    // Empty index.
    let y3 = x.index_select(0, &IntTensor::<B, 1>::from_vec(vec![], [0], dev));
    assert_eq!(y3.dims(), [0, 4, 3]);
    // Int gather / index_select.
    let it = IntTensor::<B, 2>::from_vec(vec![10, 11, 12, 13], [2, 2], dev);
    assert_eq!(
        it.gather(1, &IntTensor::from_vec(vec![1, 1, 0, 1], [2, 2], dev))
            .to_vec(),
        vec![11, 11, 12, 13]
    );
    assert_eq!(
        it.index_select(0, &IntTensor::from_vec(vec![1], [1], dev))
            .to_vec(),
        vec![12, 13]
    );
}

pub fn sort_and_topk<B: Backend>(dev: &B::Device) {
    let x = Tensor::<B, 2>::from_vec(vec![3.0, 1.0, 2.0, 1.0, 5.0, 0.0, 0.0, -1.0], [2, 4], dev);
    let (v, i) = x.sort(1, false);
    assert_eq!(
        v.to_vec_f64(),
        vec![1.0, 1.0, 2.0, 3.0, -1.0, 0.0, 0.0, 5.0]
    );
    assert_eq!(
        i.to_vec(),
        vec![1, 3, 2, 0, 3, 1, 2, 0],
        "stable ascending sort"
    );
    let (v, i) = x.sort(1, true);
    assert_eq!(
        v.to_vec_f64(),
        vec![3.0, 2.0, 1.0, 1.0, 5.0, 0.0, 0.0, -1.0]
    );
    assert_eq!(
        i.to_vec(),
        vec![0, 2, 1, 3, 0, 1, 2, 3],
        "stable descending sort"
    );
    let (v, i) = x.sort(0, false);
    assert_eq!(
        v.to_vec_f64(),
        vec![3.0, 0.0, 0.0, -1.0, 5.0, 1.0, 2.0, 1.0]
    );
    assert_eq!(i.to_vec(), vec![0, 1, 1, 1, 1, 0, 0, 0]);
    let (v, i) = x.topk(2, 1, true);
    assert_eq!(v.to_vec_f64(), vec![3.0, 2.0, 5.0, 0.0]);
    assert_eq!(i.to_vec(), vec![0, 2, 0, 1]);
    let (v, i) = x.topk(3, 1, false);
    assert_eq!(v.to_vec_f64(), vec![1.0, 1.0, 2.0, -1.0, 0.0, 0.0]);
    assert_eq!(i.to_vec(), vec![1, 3, 2, 3, 1, 2]);
    let (v, _) = x.topk(0, 1, true);
    assert_eq!(v.dims(), [2, 0]);
    // Composite default agrees with the backend's topk.
    let h = rounded::<B>(&rnd(&[3, 20], 120, -1.0, 1.0));
    let t = ten::<B, 2>(&h, dev);
    let (cv, ci) = composite::topk::<B>(t.primitive().clone(), 5, 1, false);
    let (bv, bi) = t.topk(5, 1, false);
    close_prim::<B>("topk vs composite", &cv, bv.primitive());
    assert_eq!(B::int_to_vec(&ci), bi.to_vec());
}

pub fn casts_int_bool<B: Backend>(dev: &B::Device) {
    let x = Tensor::<B, 1>::from_vec(vec![-1.7, -0.2, 0.0, 2.9], [4], dev);
    assert_eq!(
        x.int().to_vec(),
        vec![-1, 0, 0, 2],
        "float -> int truncates"
    );
    assert_eq!(x.bool().to_vec(), vec![true, true, false, true]);
    let i = IntTensor::<B, 1>::from_vec(vec![-2, 0, 5], [3], dev);
    assert_eq!(i.float().to_vec_f64(), vec![-2.0, 0.0, 5.0]);
    assert_eq!(i.bool().to_vec(), vec![true, false, true]);
    let b = BoolTensor::<B, 1>::from_vec(vec![true, false, true], [3], dev);
    assert_eq!(b.int().to_vec(), vec![1, 0, 1]);
    assert_eq!(b.float().to_vec_f64(), vec![1.0, 0.0, 1.0]);
    assert_eq!(b.not().to_vec(), vec![false, true, false]);
    let c = BoolTensor::<B, 1>::from_vec(vec![true, true, false], [3], dev);
    assert_eq!(b.and(&c).to_vec(), vec![true, false, false]);
    assert_eq!(b.or(&c).to_vec(), vec![true, true, true]);
    assert_eq!(
        b.binary(&c, crate::ops::BoolBinaryOp::Xor).to_vec(),
        vec![false, true, true]
    );
    assert!(b.any() && !b.all());
    // Int arithmetic with broadcasting.
    let a = IntTensor::<B, 2>::from_vec(vec![7, -7, 8, 9], [2, 2], dev);
    let d = IntTensor::<B, 2>::from_vec(vec![2, 3], [1, 2], dev);
    for op in IntBinaryOp::ALL {
        let got = a.binary(&d, op).to_vec();
        let want: Vec<i64> = [7i64, -7, 8, 9]
            .iter()
            .enumerate()
            .map(|(k, &v)| op.apply(v, [2i64, 3][k % 2]))
            .collect();
        assert_eq!(got, want, "int {op:?}");
    }
    assert_eq!(a.add_scalar(1).to_vec(), vec![8, -6, 9, 10]);
    assert_eq!(a.cmp(&d, CmpOp::Gt).to_vec(), vec![true, false, true, true]);
    assert_eq!(a.equal_elem(8).to_vec(), vec![false, false, true, false]);
    let cond = BoolTensor::<B, 2>::from_vec(vec![true, false], [1, 2], dev);
    assert_eq!(
        IntTensor::where_cond(&cond, &a, &d).to_vec(),
        vec![7, 3, 8, 3]
    );
    assert_eq!(IntTensor::<B, 1>::arange(2..5, dev).to_vec(), vec![2, 3, 4]);
}

pub fn activations<B: Backend>(dev: &B::Device) {
    let h = rounded::<B>(&rnd(&[5, 7], 130, -4.0, 4.0));
    let x = ten::<B, 2>(&h, dev);
    let p = x.primitive().clone();
    let m = |f: fn(f64) -> f64| Host::new(h.data.iter().map(|&v| f(v)).collect(), &h.shape);
    close::<B>("tanh", &host(&x.tanh()), &m(f64::tanh));
    close::<B>(
        "sigmoid",
        &host(&x.sigmoid()),
        &m(|v| 1.0 / (1.0 + (-v).exp())),
    );
    close::<B>("relu", &host(&x.relu()), &m(|v| v.max(0.0)));
    close::<B>("gelu", &host(&x.gelu()), &m(r::gelu));
    close::<B>(
        "elu",
        &host(&x.elu(1.0)),
        &m(|v| if v > 0.0 { v } else { v.exp_m1() }),
    );
    close::<B>("softplus", &host(&x.softplus()), &m(r::softplus));
    // Backend overrides agree with the default composites.
    let e1 = B::FloatElem::from_f64_lossy(1.0);
    close_prim::<B>(
        "tanh composite",
        &composite::tanh::<B>(p.clone()),
        &B::float_tanh(p.clone()),
    );
    close_prim::<B>(
        "sigmoid composite",
        &composite::sigmoid::<B>(p.clone()),
        &B::float_sigmoid(p.clone()),
    );
    close_prim::<B>(
        "relu composite",
        &composite::relu::<B>(p.clone()),
        &B::float_relu(p.clone()),
    );
    close_prim::<B>(
        "gelu composite",
        &composite::gelu::<B>(p.clone()),
        &B::float_gelu(p.clone()),
    );
    close_prim::<B>(
        "elu composite",
        &composite::elu::<B>(p.clone(), e1),
        &B::float_elu(p.clone(), e1),
    );
    close_prim::<B>(
        "softplus composite",
        &composite::softplus::<B>(p.clone()),
        &B::float_softplus(p.clone()),
    );
    // Extremes stay finite where they should.
    let ext = Tensor::<B, 1>::from_vec(vec![-80.0, 80.0], [2], dev);
    let s = ext.sigmoid().to_vec_f64();
    assert!(
        s[0] >= 0.0 && s[0] < 1e-30 && (s[1] - 1.0).abs() < 1e-6,
        "sigmoid extremes {s:?}"
    );
    let sp = ext.softplus().to_vec_f64();
    assert!(
        sp[0] >= 0.0 && sp[0] < 1e-30 && (sp[1] - 80.0).abs() < 1e-4,
        "softplus extremes {sp:?}"
    );
}

pub fn softmax_family<B: Backend>(dev: &B::Device) {
    let h = rounded::<B>(&rnd(&[2, 3, 5], 140, -3.0, 3.0));
    let x = ten::<B, 3>(&h, dev);
    for dim in 0..3 {
        let want = r::lanewise(&h, dim, r::softmax_lane);
        close::<B>(&format!("softmax {dim}"), &host(&x.softmax(dim)), &want);
        let lwant = Host::new(want.data.iter().map(|v| v.ln()).collect(), &want.shape);
        close::<B>(
            &format!("log_softmax {dim}"),
            &host(&x.log_softmax(dim)),
            &lwant,
        );
        close_prim::<B>(
            "softmax composite",
            &composite::softmax::<B>(x.primitive().clone(), dim),
            x.softmax(dim).primitive(),
        );
        close_prim::<B>(
            "log_softmax composite",
            &composite::log_softmax::<B>(x.primitive().clone(), dim),
            x.log_softmax(dim).primitive(),
        );
        // Backward kernel vs composite.
        let y = x.softmax(dim);
        let g = ten::<B, 3>(&rounded::<B>(&rnd(&[2, 3, 5], 141, -1.0, 1.0)), dev);
        let kb = B::float_softmax_backward(y.primitive().clone(), g.primitive().clone(), dim);
        let cb =
            composite::softmax_backward::<B>(y.primitive().clone(), g.primitive().clone(), dim);
        close_prim::<B>("softmax_backward", &kb, &cb);
    }
    // Large logits do not overflow.
    let big = Tensor::<B, 2>::from_vec(vec![1000.0, 1000.0, -1000.0], [1, 3], dev);
    close::<B>(
        "softmax large",
        &host(&big.softmax(1)),
        &Host::new(vec![0.5, 0.5, 0.0], &[1, 3]),
    );
    // Masked softmax: true = excluded; the second row is fully excluded and gives zeros.
    let mask_v = vec![false, true, false, true, true, true];
    let xm = Tensor::<B, 2>::from_vec(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [2, 3], dev);
    let mask = BoolTensor::<B, 2>::from_vec(mask_v, [2, 3], dev);
    let e = (1f64.exp(), 3f64.exp());
    let want = Host::new(
        vec![e.0 / (e.0 + e.1), 0.0, e.1 / (e.0 + e.1), 0.0, 0.0, 0.0],
        &[2, 3],
    );
    close::<B>("masked_softmax", &host(&xm.masked_softmax(&mask, 1)), &want);
    let cm = composite::masked_softmax::<B>(xm.primitive().clone(), mask.primitive().clone(), 1);
    close_prim::<B>(
        "masked_softmax composite",
        &cm,
        xm.masked_softmax(&mask, 1).primitive(),
    );
    // Broadcast mask [1, 3].
    let bm = BoolTensor::<B, 2>::from_vec(vec![false, false, true], [1, 3], dev);
    let s = xm.masked_softmax(&bm, 1).to_vec_f64();
    assert!(
        (s[0] + s[1] - 1.0).abs() < 1e-6 && s[2] == 0.0 && s[5] == 0.0,
        "broadcast mask {s:?}"
    );
}

pub fn layer_norm_check<B: Backend>(dev: &B::Device) {
    let h = rounded::<B>(&rnd(&[3, 4, 8], 150, -2.0, 2.0));
    let gh = rounded::<B>(&rnd(&[8], 151, 0.5, 1.5));
    let bh = rounded::<B>(&rnd(&[8], 152, -0.5, 0.5));
    let x = ten::<B, 3>(&h, dev);
    let (g, b) = (ten::<B, 1>(&gh, dev), ten::<B, 1>(&bh, dev));
    let eps = 1e-5;
    let norm = r::lanewise(&h, 2, |l| {
        let n = l.len() as f64;
        let mu = l.iter().sum::<f64>() / n;
        let var = l.iter().map(|v| (v - mu) * (v - mu)).sum::<f64>() / n;
        l.iter().map(|v| (v - mu) / (var + eps).sqrt()).collect()
    });
    let want = Host::new(
        norm.data
            .iter()
            .enumerate()
            .map(|(i, v)| v * gh.data[i % 8] + bh.data[i % 8])
            .collect(),
        &h.shape,
    );
    close::<B>(
        "layer_norm affine",
        &host(&layer_norm(&x, Some(&g), Some(&b), eps)),
        &want,
    );
    close::<B>(
        "layer_norm plain",
        &host(&layer_norm(&x, None, None, eps)),
        &norm,
    );
    let c = composite::layer_norm::<B>(
        x.primitive().clone(),
        Some(g.primitive().clone()),
        Some(b.primitive().clone()),
        eps,
    );
    close_prim::<B>(
        "layer_norm composite",
        &c,
        layer_norm(&x, Some(&g), Some(&b), eps).primitive(),
    );
    // Backward kernel vs composite backward.
    let up = ten::<B, 3>(&rounded::<B>(&rnd(&[3, 4, 8], 153, -1.0, 1.0)), dev);
    for gamma in [Some(g.primitive().clone()), None] {
        let (dx, dg, db) = B::float_layer_norm_backward(
            x.primitive().clone(),
            gamma.clone(),
            up.primitive().clone(),
            eps,
        );
        let (cx, cg, cb) = composite::layer_norm_backward::<B>(
            x.primitive().clone(),
            gamma.clone(),
            up.primitive().clone(),
            eps,
        );
        close_prim::<B>("layer_norm_backward dx", &dx, &cx);
        assert_eq!(dg.is_some(), cg.is_some());
        if let (Some(dg), Some(cg), Some(db), Some(cb)) = (dg, cg, db, cb) {
            close_prim::<B>("layer_norm_backward dgamma", &dg, &cg);
            close_prim::<B>("layer_norm_backward dbeta", &db, &cb);
        }
    }
}

fn attention_reference(
    q: &Host,
    k: &Host,
    v: &Host,
    kp: Option<&[bool]>,
    add: Option<&Host>,
    scale: f64,
) -> Host {
    let (b, h, nq, d) = (q.shape[0], q.shape[1], q.shape[2], q.shape[3]);
    let (nk, dv) = (k.shape[2], v.shape[3]);
    let mut out = vec![0.0; b * h * nq * dv];
    for bi in 0..b {
        for hi in 0..h {
            for i in 0..nq {
                let mut s: Vec<f64> = (0..nk)
                    .map(|j| {
                        let dot: f64 = (0..d)
                            .map(|t| {
                                q.data[((bi * h + hi) * nq + i) * d + t]
                                    * k.data[((bi * h + hi) * nk + j) * d + t]
                            })
                            .sum();
                        let a = add.map(|a| a.at_broadcast(&[bi, hi, i, j])).unwrap_or(0.0);
                        dot * scale + a
                    })
                    .collect();
                let valid: Vec<bool> = (0..nk)
                    .map(|j| !kp.is_some_and(|m| m[bi * nk + j]) && s[j] != f64::NEG_INFINITY)
                    .collect();
                if !valid.iter().any(|&v| v) {
                    continue;
                }
                let m = (0..nk)
                    .filter(|&j| valid[j])
                    .map(|j| s[j])
                    .fold(f64::NEG_INFINITY, f64::max);
                for j in 0..nk {
                    s[j] = if valid[j] { (s[j] - m).exp() } else { 0.0 };
                }
                let z: f64 = s.iter().sum();
                for t in 0..dv {
                    out[((bi * h + hi) * nq + i) * dv + t] = (0..nk)
                        .map(|j| s[j] / z * v.data[((bi * h + hi) * nk + j) * dv + t])
                        .sum();
                }
            }
        }
    }
    Host::new(out, &[b, h, nq, dv])
}

pub fn attention_check<B: Backend>(dev: &B::Device) {
    attention_check_probed::<B>(dev, &|_| {});
}

/// [`attention_check`] with `after_fused(call)` run after each fused call of the multi-block case
/// ([`attention_blocks_check`]), for a backend test to check what its kernel ran.
pub fn attention_check_probed<B: Backend>(dev: &B::Device, after_fused: &dyn Fn(&str)) {
    let (b, h, nq, nk, d) = (2, 2, 3, 4, 5);
    let qh = rounded::<B>(&rnd(&[b, h, nq, d], 160, -1.0, 1.0));
    let kh = rounded::<B>(&rnd(&[b, h, nk, d], 161, -1.0, 1.0));
    let vh = rounded::<B>(&rnd(&[b, h, nk, 6], 162, -1.0, 1.0));
    let (q, k, v) = (
        ten::<B, 4>(&qh, dev),
        ten::<B, 4>(&kh, dev),
        ten::<B, 4>(&vh, dev),
    );
    let scale = 1.0 / (d as f64).sqrt();
    close::<B>(
        "attention",
        &host(&attention(&q, &k, &v, Mask::None, None)),
        &attention_reference(&qh, &kh, &vh, None, None, scale),
    );
    // Key padding; batch 1 has every key padded -> zeros.
    let kp_v = vec![false, true, false, true, true, true, true, true];
    let kp = BoolTensor::<B, 2>::from_vec(kp_v.clone(), [b, nk], dev);
    let got = host(&attention(&q, &k, &v, Mask::KeyPadding(&kp), None));
    close::<B>(
        "attention key padding",
        &got,
        &attention_reference(&qh, &kh, &vh, Some(&kp_v), None, scale),
    );
    // Additive mask broadcast over batch and heads, with a -inf entry.
    let mut ah = rnd(&[1, 1, nq, nk], 163, -1.0, 1.0);
    ah.data[1] = f64::NEG_INFINITY;
    let ah = rounded::<B>(&ah);
    let a = ten::<B, 4>(&ah, dev);
    let got = host(&attention(&q, &k, &v, Mask::Additive(&a), Some(0.7)));
    close::<B>(
        "attention additive",
        &got,
        &attention_reference(&qh, &kh, &vh, None, Some(&ah), 0.7),
    );
    let kp2_v = vec![false, true, false, false, false, false, true, false];
    let kp2 = BoolTensor::<B, 2>::from_vec(kp2_v.clone(), [b, nk], dev);
    let got = host(&attention(&q, &k, &v, Mask::Both(&kp2, &a), None));
    close::<B>(
        "attention both masks",
        &got,
        &attention_reference(&qh, &kh, &vh, Some(&kp2_v), Some(&ah), scale),
    );
    // Composite default agrees with the backend.
    let c = composite::attention::<B>(
        q.primitive().clone(),
        k.primitive().clone(),
        v.primitive().clone(),
        AttnMask::KeyPadding(kp2.primitive().clone()),
        scale,
    );
    close_prim::<B>(
        "attention composite",
        &c,
        attention(&q, &k, &v, Mask::KeyPadding(&kp2), None).primitive(),
    );
    attention_blocks_check::<B>(dev, after_fused);
}

/// The backend's attention forward and backward against the composites, for every mask kind,
/// with a fully padded batch entry, at a size where a fused kernel that tiles the queries splits
/// them into several blocks (so the backward accumulates dk and dv across blocks): the CPU
/// backend takes `131072 / n_k` = 119 query rows per block at n_k = 1100, i.e. 3 blocks of the
/// 300 queries, the last one partial. `after_fused(call)` runs after each fused call, named
/// `"forward (mask)"` / `"backward (mask)"`; the CPU tests assert there that >= 2 blocks ran.
pub fn attention_blocks_check<B: Backend>(dev: &B::Device, after_fused: &dyn Fn(&str)) {
    let (b, h, nq, nk, d, dv) = (2, 2, 300, 1100, 3, 2);
    let p = |shape: &[usize], seed| ten::<B, 4>(&rounded::<B>(&rnd(shape, seed, -1.0, 1.0)), dev);
    let (q, k, v) = (
        p(&[b, h, nq, d], 170),
        p(&[b, h, nk, d], 171),
        p(&[b, h, nk, dv], 172),
    );
    let g = p(&[b, h, nq, dv], 173);
    let kp: Vec<bool> = (0..b * nk).map(|i| i % 3 == 1 || i >= nk).collect();
    let kp = BoolTensor::<B, 2>::from_vec(kp, [b, nk], dev);
    let mut ah = rnd(&[1, h, nq, nk], 174, -1.0, 1.0);
    for i in (0..ah.data.len()).step_by(7) {
        ah.data[i] = f64::NEG_INFINITY;
    }
    let add = ten::<B, 4>(&rounded::<B>(&ah), dev);
    let masks: [(&str, AttnMask<B>); 4] = [
        ("none", AttnMask::None),
        ("key padding", AttnMask::KeyPadding(kp.primitive().clone())),
        ("additive", AttnMask::Additive(add.primitive().clone())),
        (
            "both",
            AttnMask::Both(kp.primitive().clone(), add.primitive().clone()),
        ),
    ];
    let (qp, kp_, vp, gp) = (
        q.primitive().clone(),
        k.primitive().clone(),
        v.primitive().clone(),
        g.primitive().clone(),
    );
    for (name, m) in masks {
        let y = B::float_attention(qp.clone(), kp_.clone(), vp.clone(), m.clone(), 0.6);
        after_fused(&format!("forward ({name})"));
        let yc = composite::attention::<B>(qp.clone(), kp_.clone(), vp.clone(), m.clone(), 0.6);
        close_prim::<B>(&format!("attention forward ({name})"), &y, &yc);
        let got = B::float_attention_backward(
            qp.clone(),
            kp_.clone(),
            vp.clone(),
            m.clone(),
            0.6,
            gp.clone(),
        );
        after_fused(&format!("backward ({name})"));
        let want = composite::attention_backward::<B>(
            qp.clone(),
            kp_.clone(),
            vp.clone(),
            m,
            0.6,
            gp.clone(),
        );
        close_prim::<B>(&format!("attention backward dq ({name})"), &got.0, &want.0);
        close_prim::<B>(&format!("attention backward dk ({name})"), &got.1, &want.1);
        close_prim::<B>(&format!("attention backward dv ({name})"), &got.2, &want.2);
    }
}

pub fn masked_max_and_knn<B: Backend>(dev: &B::Device) {
    let x = Tensor::<B, 3>::from_vec(
        vec![1.0, -5.0, 3.0, 2.0, -1.0, 0.5, 7.0, 8.0],
        [2, 2, 2],
        dev,
    );
    let valid = BoolTensor::<B, 3>::from_vec(vec![true, false, false, false], [2, 2, 1], dev);
    // batch 0: only point 0 valid -> [1, -5]; batch 1: none valid -> [0, 0].
    let m = x.masked_max(&valid, 1);
    assert_eq!(m.dims(), [2, 1, 2]);
    assert_eq!(m.to_vec_f64(), vec![1.0, -5.0, 0.0, 0.0]);
    let c = composite::masked_max::<B>(x.primitive().clone(), valid.primitive().clone(), 1);
    close_prim::<B>("masked_max composite", &c, m.primitive());
    // k-NN: 1-D points along x, queries at 0 and 10.
    let pts = Tensor::<B, 3>::from_vec(
        vec![5.0, 0.0, 1.0, 0.0, 9.0, 0.0, -2.0, 0.0],
        [1, 4, 2],
        dev,
    );
    let q = Tensor::<B, 3>::from_vec(vec![0.0, 0.0, 10.0, 0.0], [1, 2, 2], dev);
    let (d, i) = knn(&q, &pts, None, 2);
    assert_eq!(i.to_vec(), vec![1, 3, 2, 0]);
    close::<B>(
        "knn dist",
        &host(&d),
        &Host::new(vec![1.0, 4.0, 1.0, 25.0], &[1, 2, 2]),
    );
    let valid = BoolTensor::<B, 2>::from_vec(vec![true, false, true, true], [1, 4], dev);
    let (d, i) = knn(&q, &pts, Some(&valid), 4);
    assert_eq!(i.to_vec(), vec![3, 0, 2, 1, 2, 0, 3, 1]);
    let dv = d.to_vec_f64();
    assert!(
        dv[3].is_infinite() && dv[7].is_infinite(),
        "invalid points rank last at +inf: {dv:?}"
    );
}

/// Defines one `#[test]` per conformance check for a backend type and a device expression.
/// `fused_attention_probe = CLOSURE` (a `Fn(&str)`) is run after each fused call of the
/// multi-block attention case (see [`attention_blocks_check`]).
#[macro_export]
macro_rules! backend_conformance_tests {
    ($backend:ty, $device:expr) => {
        $crate::backend_conformance_tests!($backend, $device, fused_attention_probe = |_: &str| {});
    };
    ($backend:ty, $device:expr, fused_attention_probe = $probe:expr) => {
        mod backend_conformance {
            #[allow(unused_imports)]
            use super::*;
            $crate::backend_conformance_tests!(@tests $backend, $device,
                creation_and_io, unary_ops, binary_ops_broadcast, scalar_ops_and_clamp,
                compare_where_mask, matmul_batched, layout_ops, reductions, indexing, sort_and_topk,
                casts_int_bool, activations, softmax_family, layer_norm_check, masked_max_and_knn,
                gather_attention_check, optimiser_check);

            #[test]
            fn attention_check() {
                let device = $device;
                $crate::testing::conformance::attention_check_probed::<$backend>(&device, &$probe);
            }
        }
    };
    (@tests $backend:ty, $device:expr, $($name:ident),*) => {
        $(
            #[test]
            fn $name() {
                let device = $device;
                $crate::testing::conformance::$name::<$backend>(&device);
            }
        )*
    };
}
