//! Shared helpers of the `nn_*` and `torch_parity_nn` tests: backend aliases, fixture access
//! (skip or fail rules of COMMON.md), a central-difference gradcheck over module parameters and
//! inputs, and closeness assertions.
#![allow(dead_code)]

use ptr_backend_cpu::{CpuBackend, CpuDevice};
use ptr_core::autodiff::Autodiff;
use ptr_core::nn::{AutodiffModule, Module};
use ptr_core::record::{
    load_tensors, module_to_tensors, read_safetensors, LoadOptions, TensorFile,
};
use ptr_core::tensor::Tensor;
use std::path::PathBuf;

pub type Cpu = CpuBackend<f32>;
pub type Ad = Autodiff<CpuBackend<f32>>;
pub type Cpu64 = CpuBackend<f64>;
pub type Ad64 = Autodiff<CpuBackend<f64>>;

pub fn dev() -> CpuDevice {
    CpuDevice
}

/// The shared fixtures directory, or `None` (see COMMON.md).
pub fn fixture_dir() -> Option<PathBuf> {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    [
        here.join("../../shared/data"),
        here.join("../shared/data"),
        PathBuf::from("/work/shared/data"),
    ]
    .into_iter()
    .find(|p| p.is_dir())
}

/// The PyTorch reference fixture (`PTR_TORCH_REFERENCE` overrides the path). `None` with a printed
/// reason when absent; panics instead when `PTR_REQUIRE_FIXTURES=1`.
pub fn torch_reference() -> Option<TensorFile> {
    let path = std::env::var_os("PTR_TORCH_REFERENCE")
        .map(PathBuf::from)
        .or_else(|| fixture_dir().map(|d| d.join("torch/reference_ops.safetensors")));
    let require = std::env::var("PTR_REQUIRE_FIXTURES").as_deref() == Ok("1");
    match path.filter(|p| p.is_file()) {
        Some(p) => Some(read_safetensors(&p).unwrap_or_else(|e| panic!("{e}"))),
        None => {
            if require {
                panic!("PyTorch reference fixture not found and PTR_REQUIRE_FIXTURES=1");
            }
            eprintln!("skipping: PyTorch reference fixture reference_ops.safetensors not found");
            None
        }
    }
}

/// The JSON metadata of a fixture case.
pub fn case_meta(file: &TensorFile, case: &str) -> serde_json::Value {
    file.metadata
        .get(case)
        .map(|s| serde_json::from_str(s).expect("fixture metadata is JSON"))
        .unwrap_or(serde_json::Value::Null)
}

/// Metadata value `key` of fixture case `case` as a number; panics (at the caller) naming the case
/// and the key when the case has no metadata, lacks the key or holds a non-number there.
#[track_caller]
pub fn meta_f64(file: &TensorFile, case: &str, key: &str) -> f64 {
    let meta = case_meta(file, case);
    let Some(v) = meta.get(key) else {
        panic!("fixture case `{case}`: metadata lacks `{key}` (has {meta})")
    };
    let Some(x) = v.as_f64() else {
        panic!("fixture case `{case}`: metadata `{key}` = {v} is not a number")
    };
    x
}

/// Metadata value `key` of fixture case `case` as a size (a non-negative integer); panics (at the
/// caller) naming the case and the key otherwise.
#[track_caller]
pub fn meta_usize(file: &TensorFile, case: &str, key: &str) -> usize {
    let meta = case_meta(file, case);
    let Some(v) = meta.get(key) else {
        panic!("fixture case `{case}`: metadata lacks `{key}` (has {meta})")
    };
    let Some(n) = v.as_u64() else {
        panic!("fixture case `{case}`: metadata `{key}` = {v} is not a size")
    };
    n as usize
}

/// Shape of fixture tensor `case.name`.
#[track_caller]
pub fn fx_shape(file: &TensorFile, case: &str, name: &str) -> Vec<usize> {
    let key = format!("{case}.{name}");
    file.get(&key)
        .unwrap_or_else(|| panic!("fixture lacks `{key}`"))
        .shape
        .clone()
}

/// Shape of fixture tensor `case.name`, which must have rank `D`.
#[track_caller]
pub fn fx_dims<const D: usize>(file: &TensorFile, case: &str, name: &str) -> [usize; D] {
    let s = fx_shape(file, case, name);
    s.as_slice()
        .try_into()
        .unwrap_or_else(|_| panic!("fixture `{case}.{name}`: shape {s:?} is not of rank {D}"))
}

/// Tensor `case.name` of the fixture as a backend tensor.
#[track_caller]
pub fn fx<B: ptr_core::backend::Backend, const D: usize>(
    file: &TensorFile,
    case: &str,
    name: &str,
) -> Tensor<B, D> {
    let key = format!("{case}.{name}");
    file.get(&key)
        .unwrap_or_else(|| panic!("fixture lacks `{key}`"))
        .to_tensor(&Default::default())
}

/// Host f64 values of fixture tensor `case.name`.
#[track_caller]
pub fn fxv(file: &TensorFile, case: &str, name: &str) -> Vec<f64> {
    let key = format!("{case}.{name}");
    file.get(&key)
        .unwrap_or_else(|| panic!("fixture lacks `{key}`"))
        .to_f64()
}

/// Asserts `|a - b| <= atol + rtol * |b|` elementwise, naming the first offender.
#[track_caller]
pub fn assert_close(what: &str, a: &[f64], b: &[f64], rtol: f64, atol: f64) {
    assert_eq!(
        a.len(),
        b.len(),
        "{what}: lengths {} vs {}",
        a.len(),
        b.len()
    );
    let mut worst = (0usize, 0.0f64);
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        let err = (x - y).abs();
        let lim = atol + rtol * y.abs();
        assert!(
            err <= lim && x.is_finite() == y.is_finite(),
            "{what}: element {i}: got {x}, expected {y} (|diff| {err:.3e} > {lim:.3e})"
        );
        if err > worst.1 {
            worst = (i, err);
        }
    }
    eprintln!("{what}: max |diff| {:.3e} at {}", worst.1, worst.0);
}

/// A deterministic pseudo-random vector in `[lo, hi)`.
pub fn rand_vec(n: usize, lo: f64, hi: f64, seed: u64) -> Vec<f64> {
    use rand::{Rng, SeedableRng};
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n).map(|_| r.random_range(lo..hi)).collect()
}

/// Central-difference gradcheck in f64 of `f(module, inputs) -> [1]` with respect to every
/// parameter of `module` (when `params`) and every input. Inputs are flat leaves; `f` reshapes them.
/// Step 1e-6: truncation error ~1e-12 and rounding ~1e-10 relative, so analytic and numeric
/// gradients of smooth functions agree to ~1e-6; we allow `1e-5 * |g| + 1e-6`.
pub fn gradcheck<M: Module<Ad64> + Clone>(
    name: &str,
    module: M,
    inputs: &[Vec<f64>],
    params: bool,
    f: impl Fn(&M, &[Tensor<Ad64, 1>]) -> Tensor<Ad64, 1>,
) {
    let d = dev();
    let m = module.require_grad();
    // Numeric evaluations start from this copy, so seeded dropout draws the same masks as the
    // analytic pass.
    let pristine = m.clone();
    let leaves: Vec<Tensor<Ad64, 1>> = inputs
        .iter()
        .map(|v| Tensor::<Ad64, 1>::from_vec(v.clone(), [v.len()], &d).require_grad())
        .collect();
    let y = f(&m, &leaves);
    let grads = y.backward();
    let plain = |vals: &[Vec<f64>], mm: &M| -> f64 {
        let xs: Vec<Tensor<Ad64, 1>> = vals
            .iter()
            .map(|v| Tensor::from_vec(v.clone(), [v.len()], &d))
            .collect();
        let mm = mm.clone();
        ptr_core::autodiff::no_grad(|| f(&mm, &xs).scalar_f64())
    };
    let h = 1e-6;
    let check = |what: String, analytic: &[f64], numeric: &[f64]| {
        assert_close(
            &format!("gradcheck {name}: {what}"),
            analytic,
            numeric,
            1e-5,
            1e-6,
        );
    };
    for (i, x) in inputs.iter().enumerate() {
        let a = leaves[i]
            .grad(&grads)
            .map(|g| g.to_vec_f64())
            .unwrap_or_else(|| vec![0.0; x.len()]);
        let mut num = Vec::with_capacity(x.len());
        for j in 0..x.len() {
            let mut vals = inputs.to_vec();
            vals[i][j] = x[j] + h;
            let fp = plain(&vals, &pristine);
            vals[i][j] = x[j] - h;
            let fm = plain(&vals, &pristine);
            num.push((fp - fm) / (2.0 * h));
        }
        check(format!("input {i}"), &a, &num);
    }
    if params {
        let base = module_to_tensors(&m);
        let buffers: std::collections::HashSet<String> = m.buffer_paths().into_iter().collect();
        for (path, g) in m.grads_host(&grads) {
            let t = &base[&path];
            let vals = t.to_f64();
            let a = g.unwrap_or_else(|| vec![0.0; vals.len()]);
            let mut num = Vec::with_capacity(vals.len());
            for j in 0..vals.len() {
                let eval = |delta: f64| {
                    let mut map = base.clone();
                    let mut v = vals.clone();
                    v[j] += delta;
                    map.insert(
                        path.clone(),
                        ptr_core::record::HostTensor::f64(t.shape.clone(), v),
                    );
                    for b in &buffers {
                        map.remove(b);
                    }
                    let mut mm = pristine.clone();
                    load_tensors(&mut mm, &map, LoadOptions::lenient(), "gradcheck".as_ref())
                        .expect("same shapes");
                    plain(inputs, &mm)
                };
                num.push((eval(h) - eval(-h)) / (2.0 * h));
            }
            check(format!("param {path}"), &a, &num);
        }
    }
}
