//! PyTorch parity of ops in f32 on the CPU backend (`Autodiff<CpuBackend<f32>>`): forward values and
//! gradients of `L = sum(y * upstream)` against `reference_ops.safetensors` (see
//! shared/data/README.md; made by PyTorch in f64 and stored as f32). Path: env `PTR_TORCH_REFERENCE`
//! or `<fixtures>/torch/reference_ops.safetensors`. A missing fixture skips with a message, or
//! fails when `PTR_REQUIRE_FIXTURES=1`.
//!
//! Tolerance: 1e-5 relative plus 1e-5 absolute (`TOL`): the inputs are exact f32 values, our f32
//! kernels add a few ulps (~1e-7 relative) per op, and a handful of ops chained with sums of a few
//! dozen terms stay well inside 1e-5; the absolute part covers results that cancel to near zero.

use ptr_backend_cpu::{CpuAutodiff, CpuBackend, CpuDevice};
use ptr_core::prelude::*;
use ptr_core::testing::assert_close;
use safetensors::{Dtype, SafeTensors};
use std::collections::HashMap;
use std::path::PathBuf;

type A = CpuAutodiff<f32>;
const DEV: CpuDevice = CpuDevice;
const RTOL: f64 = 1e-5;
const ATOL: f64 = 1e-5;

fn fixture_path() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("PTR_TORCH_REFERENCE") {
        return Some(PathBuf::from(p));
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    [
        root.join("../../shared/data"),
        root.join("../shared/data"),
        PathBuf::from("/work/shared/data"),
    ]
    .into_iter()
    .map(|d| d.join("torch/reference_ops.safetensors"))
    .find(|p| p.exists())
}

/// The fixture bytes, or `None` (after printing why) when absent and not required.
fn load() -> Option<Vec<u8>> {
    let required = std::env::var("PTR_REQUIRE_FIXTURES").is_ok_and(|v| v == "1");
    match fixture_path().map(|p| (std::fs::read(&p), p)) {
        Some((Ok(b), _)) => Some(b),
        Some((Err(e), p)) if required => panic!("cannot read {}: {e}", p.display()),
        None if required => {
            panic!("reference_ops.safetensors not found and PTR_REQUIRE_FIXTURES=1")
        }
        other => {
            eprintln!(
                "skipping torch parity: fixture unavailable ({:?})",
                other.map(|(_, p)| p)
            );
            None
        }
    }
}

struct Case<'a> {
    name: &'a str,
    st: SafeTensors<'a>,
    meta: serde_json::Value,
}

impl<'a> Case<'a> {
    fn new(bytes: &'a [u8], name: &'a str) -> Self {
        let st = SafeTensors::deserialize(bytes).expect("fixture parses as safetensors");
        let (_, md) = SafeTensors::read_metadata(bytes).expect("metadata");
        let meta = md
            .metadata()
            .as_ref()
            .and_then(|m: &HashMap<String, String>| m.get(name))
            .map(|s| serde_json::from_str(s).expect("case metadata is JSON"))
            .unwrap_or(serde_json::Value::Null);
        Case { name, st, meta }
    }

    fn raw(&self, field: &str) -> (Vec<f64>, Vec<usize>) {
        let key = format!("{}.{}", self.name, field);
        let t = self
            .st
            .tensor(&key)
            .unwrap_or_else(|e| panic!("{key}: {e}"));
        let shape = t.shape().to_vec();
        let d = t.data();
        let v = match t.dtype() {
            Dtype::F32 => d
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64)
                .collect(),
            Dtype::I64 => d
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f64)
                .collect(),
            other => panic!("{key}: unexpected dtype {other:?}"),
        };
        (v, shape)
    }

    fn f<const D: usize>(&self, field: &str) -> Tensor<A, D> {
        let (v, s) = self.raw(field);
        Tensor::from_vec(
            v,
            s.try_into()
                .unwrap_or_else(|s| panic!("{field}: rank of {s:?} is not {D}")),
            &DEV,
        )
    }

    fn param<const D: usize>(&self, field: &str) -> Tensor<A, D> {
        self.f::<D>(field).require_grad()
    }

    fn int<const D: usize>(&self, field: &str) -> IntTensor<A, D> {
        let (v, s) = self.raw(field);
        IntTensor::from_vec(
            v.into_iter().map(|x| x as i64).collect(),
            s.try_into().unwrap(),
            &DEV,
        )
    }

    fn meta_f64(&self, key: &str) -> f64 {
        self.meta[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{}: metadata `{key}` missing", self.name))
    }

    #[track_caller]
    fn expect<const D: usize>(&self, what: &str, got: &Tensor<A, D>, field: &str) {
        let (want, shape) = self.raw(field);
        assert_eq!(got.shape(), shape, "{}: {what} shape", self.name);
        assert_close(
            &format!("{} {what}", self.name),
            &got.to_vec_f64(),
            &want,
            RTOL,
            ATOL,
        );
    }

    #[track_caller]
    fn expect_grad<const D: usize>(
        &self,
        grads: &Gradients<CpuBackend<f32>>,
        x: &Tensor<A, D>,
        field: &str,
    ) {
        let g = x
            .grad(grads)
            .unwrap_or_else(|| panic!("{}: no gradient for {field}", self.name));
        self.expect(field, &Tensor::<A, D>::from_inner(g), field);
    }

    /// `L = sum(y * upstream)`, backpropagated.
    fn backward<const D: usize>(&self, y: &Tensor<A, D>) -> Gradients<CpuBackend<f32>> {
        let up = self.f::<D>("upstream");
        (y.clone() * up).sum().backward()
    }
}

/// A pointwise case `y = f(x)` with `grad_x`.
fn pointwise(name: &str, f: impl Fn(&Tensor<A, 2>) -> Tensor<A, 2>) {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, name);
    let x = c.param::<2>("x");
    let y = f(&x);
    c.expect("y", &y, "y");
    let g = c.backward(&y);
    c.expect_grad(&g, &x, "grad_x");
}

macro_rules! pointwise_cases {
    ($($name:ident => $f:expr),* $(,)?) => {$(
        #[test]
        fn $name() {
            pointwise(stringify!($name), $f);
        }
    )*};
}

pointwise_cases! {
    relu => |x| x.relu(),
    gelu => |x| x.gelu(),
    elu => |x| x.elu(1.0),
    sigmoid => |x| x.sigmoid(),
    tanh => |x| x.tanh(),
    softplus => |x| x.softplus(),
    exp => |x| x.exp(),
    log => |x| x.log(),
    sqrt => |x| x.sqrt(),
    sin => |x| x.sin(),
    cos => |x| x.cos(),
    abs => |x| x.abs(),
}

#[test]
fn clamp() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "clamp");
    let (lo, hi) = (c.meta_f64("min"), c.meta_f64("max"));
    let x = c.param::<2>("x");
    let y = x.clamp(lo, hi);
    c.expect("y", &y, "y");
    c.expect_grad(&c.backward(&y), &x, "grad_x");
}

#[test]
fn atan2() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "atan2");
    let (yi, xi) = (c.param::<2>("y_in"), c.param::<2>("x_in"));
    let y = yi.atan2(&xi);
    c.expect("y", &y, "y");
    let g = c.backward(&y);
    c.expect_grad(&g, &yi, "grad_y_in");
    c.expect_grad(&g, &xi, "grad_x_in");
}

#[test]
fn linear() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "linear");
    let (x, w, b) = (
        c.param::<2>("x"),
        c.param::<2>("weight"),
        c.param::<1>("bias"),
    );
    // PyTorch Linear: y = x W^T + b with W [out, in].
    let y = x.matmul_t(&w, false, true) + b.unsqueeze::<2>();
    c.expect("y", &y, "y");
    let g = c.backward(&y);
    c.expect_grad(&g, &x, "grad_x");
    c.expect_grad(&g, &w, "grad_weight");
    c.expect_grad(&g, &b, "grad_bias");
}

#[test]
fn matmul() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "matmul");
    let (a, b) = (c.param::<4>("a"), c.param::<4>("b"));
    let y = a.matmul(&b);
    c.expect("y", &y, "y");
    let g = c.backward(&y);
    c.expect_grad(&g, &a, "grad_a");
    c.expect_grad(&g, &b, "grad_b");
}

#[test]
fn layer_norm_case() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "layer_norm");
    let (x, gm, bt) = (
        c.param::<3>("x"),
        c.param::<1>("gamma"),
        c.param::<1>("beta"),
    );
    let y = layer_norm(&x, Some(&gm), Some(&bt), c.meta_f64("eps"));
    c.expect("y", &y, "y");
    let g = c.backward(&y);
    c.expect_grad(&g, &x, "grad_x");
    c.expect_grad(&g, &gm, "grad_gamma");
    c.expect_grad(&g, &bt, "grad_beta");
}

#[test]
fn softmax() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "softmax");
    // The mask marks excluded entries with 1.0 (the stored y is 0 there): masked_fill(-inf) then
    // softmax over the last dim.
    let x = c.param::<3>("x");
    let mask = c.f::<3>("mask").greater_elem(0.5);
    let y = x.masked_softmax(&mask, 2);
    c.expect("y", &y, "y");
    c.expect_grad(&c.backward(&y), &x, "grad_x");
}

#[test]
fn log_softmax() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "log_softmax");
    let x = c.param::<3>("x");
    let y = x.log_softmax(2);
    c.expect("y", &y, "y");
    c.expect_grad(&c.backward(&y), &x, "grad_x");
}

#[test]
fn cumsum() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "cumsum");
    let x = c.param::<3>("x");
    let y = x.cumsum(c.meta_f64("dim") as usize);
    c.expect("y", &y, "y");
    c.expect_grad(&c.backward(&y), &x, "grad_x");
}

#[test]
fn sum_dim1() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "sum_dim1");
    let x = c.param::<3>("x");
    let y = x.sum_dim(1).squeeze::<2>(1);
    c.expect("y", &y, "y");
    c.expect_grad(&c.backward(&y), &x, "grad_x");
}

#[test]
fn mean_dim2() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "mean_dim2");
    let x = c.param::<3>("x");
    let y = x.mean_dim(2).squeeze::<2>(2);
    c.expect("y", &y, "y");
    c.expect_grad(&c.backward(&y), &x, "grad_x");
}

#[test]
fn max_dim2() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "max_dim2");
    let x = c.param::<4>("x");
    let y = x.max_dim(2).squeeze::<3>(2);
    c.expect("y", &y, "y");
    c.expect_grad(&c.backward(&y), &x, "grad_x");
}

#[test]
fn gather_dim1() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "gather_dim1");
    let x = c.param::<3>("x");
    let y = x.gather(1, &c.int::<3>("index"));
    c.expect("y", &y, "y");
    c.expect_grad(&c.backward(&y), &x, "grad_x");
}

#[test]
fn topk_smallest() {
    let Some(bytes) = load() else { return };
    let c = Case::new(&bytes, "topk_smallest");
    let x = c.f::<2>("x");
    let (v, i) = x.topk(c.meta_f64("k") as usize, c.meta_f64("dim") as usize, false);
    c.expect("values", &v, "values");
    let (want, _) = c.raw("indices");
    assert_eq!(
        i.to_vec().iter().map(|&v| v as f64).collect::<Vec<_>>(),
        want,
        "topk_smallest indices"
    );
}
