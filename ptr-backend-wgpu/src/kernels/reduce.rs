//! Reductions along one dim, the tensor viewed as `[outer, n, inner]`: sum (f32 or i32), max with
//! first-argmax, and cumsum. Long rows reduce with one 256-thread workgroup per output and a tree
//! in workgroup memory; short rows (n <= 32) use one thread per output.
//! Info buffer: `[outputs, n, inner]`.

use super::{words, PRELUDE};
use crate::context::{ctx, grid1d};
use crate::tensor::{DType, GpuTensor};

const WG: usize = 256;
const SHORT: usize = 32;

fn wgsl_ty(dtype: DType) -> &'static str {
    match dtype {
        DType::F32 => "f32",
        DType::I32 => "i32",
        DType::Bool => panic!("reduce: bool tensors are not reduced"),
    }
}

/// `(outer, n, inner)` of `shape` around `dim`.
#[track_caller]
pub(crate) fn split(shape: &[usize], dim: usize, op: &str) -> (usize, usize, usize) {
    assert!(dim < shape.len(), "{op}: dim {dim} for shape {shape:?}");
    let outer = shape[..dim].iter().product();
    let inner = shape[dim + 1..].iter().product();
    (outer, shape[dim], inner)
}

const HEADER: &str = "
@group(0) @binding(0) var<storage, read> info: array<u32>;
";

fn sum_source(ty: &str, short: bool) -> String {
    let bindings = format!(
        "{HEADER}@group(0) @binding(1) var<storage, read> x: array<{ty}>;
@group(0) @binding(2) var<storage, read_write> out: array<{ty}>;
"
    );
    if short {
        format!(
            "{PRELUDE}{bindings}
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let o = lin_gid(wid, nwg, lid, {WG}u);
    if (o >= info[0]) {{ return; }}
    let n = info[1];
    let inner = info[2];
    let base = (o / inner) * n * inner + o % inner;
    var acc: {ty} = {ty}(0);
    for (var j = 0u; j < n; j++) {{ acc += x[base + j * inner]; }}
    out[o] = acc;
}}
"
        )
    } else {
        format!(
            "{PRELUDE}{bindings}
var<workgroup> sh: array<{ty}, {WG}>;
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let o = wid.x + wid.y * nwg.x;
    let valid = o < info[0];
    let n = info[1];
    let inner = info[2];
    let base = (o / inner) * n * inner + o % inner;
    var acc: {ty} = {ty}(0);
    if (valid) {{
        for (var j = lid; j < n; j += {WG}u) {{ acc += x[base + j * inner]; }}
    }}
    sh[lid] = acc;
    workgroupBarrier();
    for (var s = {half}u; s > 0u; s = s >> 1u) {{
        if (lid < s) {{ sh[lid] += sh[lid + s]; }}
        workgroupBarrier();
    }}
    if (lid == 0u && valid) {{ out[o] = sh[0]; }}
}}
",
            half = WG / 2
        )
    }
}

/// Sum along `dim` (keepdim) of an f32 or i32 tensor.
#[track_caller]
pub(crate) fn sum_dim(x: &GpuTensor, dim: usize) -> GpuTensor {
    let (outer, n, inner) = split(&x.shape, dim, "sum_dim");
    let mut shape = x.shape.clone();
    shape[dim] = 1;
    let c = ctx();
    let out = GpuTensor::empty(c, &shape, x.dtype);
    let outputs = outer * inner;
    if outputs == 0 {
        return out;
    }
    let ty = wgsl_ty(x.dtype);
    let short = n <= SHORT;
    let key = format!("sum_dim:{ty}:{short}");
    let k = c.kernel(&key, 2, 1, || sum_source(ty, short));
    let groups = if short { outputs.div_ceil(WG) } else { outputs };
    let info: Vec<u32> = words(&[outputs, n, inner]).collect();
    c.launch(&k, &info, &[x.buf()], &[out.buf()], grid1d(groups));
    out
}

fn max_source() -> String {
    format!(
        "{PRELUDE}{HEADER}@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> vals: array<f32>;
@group(0) @binding(3) var<storage, read_write> idxs: array<i32>;
const INV: u32 = 0xffffffffu;
var<workgroup> shv: array<f32, {WG}>;
var<workgroup> shi: array<u32, {WG}>;
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let o = wid.x + wid.y * nwg.x;
    let valid = o < info[0];
    let n = info[1];
    let inner = info[2];
    let base = (o / inner) * n * inner + o % inner;
    var bv = 0.0;
    var bi = INV;
    if (valid) {{
        for (var j = lid; j < n; j += {WG}u) {{
            let v = x[base + j * inner];
            if (bi == INV || v > bv) {{ bv = v; bi = j; }}
        }}
    }}
    shv[lid] = bv;
    shi[lid] = bi;
    workgroupBarrier();
    for (var s = {half}u; s > 0u; s = s >> 1u) {{
        if (lid < s) {{
            let ov = shv[lid + s];
            let oi = shi[lid + s];
            let mv = shv[lid];
            let mi = shi[lid];
            if (oi != INV && (mi == INV || ov > mv || (ov == mv && oi < mi))) {{
                shv[lid] = ov;
                shi[lid] = oi;
            }}
        }}
        workgroupBarrier();
    }}
    if (lid == 0u && valid) {{
        vals[o] = shv[0];
        idxs[o] = select(i32(shi[0]), 0, shi[0] == INV);
    }}
}}
",
        half = WG / 2
    )
}

/// Max along `dim` (keepdim) and the index of the first maximum.
#[track_caller]
pub(crate) fn max_dim(x: &GpuTensor, dim: usize) -> (GpuTensor, GpuTensor) {
    let (outer, n, inner) = split(&x.shape, dim, "max_dim");
    assert!(n > 0, "max_dim: empty dim {dim} of {:?}", x.shape);
    let mut shape = x.shape.clone();
    shape[dim] = 1;
    let c = ctx();
    let vals = GpuTensor::empty(c, &shape, DType::F32);
    let idxs = GpuTensor::empty(c, &shape, DType::I32);
    let outputs = outer * inner;
    if outputs == 0 {
        return (vals, idxs);
    }
    let k = c.kernel("max_dim", 2, 2, max_source);
    let info: Vec<u32> = words(&[outputs, n, inner]).collect();
    c.launch(
        &k,
        &info,
        &[x.buf()],
        &[vals.buf(), idxs.buf()],
        grid1d(outputs),
    );
    (vals, idxs)
}

fn cumsum_source(ty: &str) -> String {
    format!(
        "{PRELUDE}{HEADER}@group(0) @binding(1) var<storage, read> x: array<{ty}>;
@group(0) @binding(2) var<storage, read_write> out: array<{ty}>;
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let o = lin_gid(wid, nwg, lid, {WG}u);
    if (o >= info[0]) {{ return; }}
    let n = info[1];
    let inner = info[2];
    let base = (o / inner) * n * inner + o % inner;
    var acc: {ty} = {ty}(0);
    for (var j = 0u; j < n; j++) {{
        acc += x[base + j * inner];
        out[base + j * inner] = acc;
    }}
}}
"
    )
}

/// Inclusive prefix sum along `dim` (one thread per line; lines are short in our models).
#[track_caller]
pub(crate) fn cumsum(x: &GpuTensor, dim: usize) -> GpuTensor {
    let (outer, n, inner) = split(&x.shape, dim, "cumsum");
    let c = ctx();
    let out = GpuTensor::empty(c, &x.shape, x.dtype);
    let lines = outer * inner;
    if lines == 0 || n == 0 {
        return out;
    }
    let ty = wgsl_ty(x.dtype);
    let k = c.kernel(&format!("cumsum:{ty}"), 2, 1, || cumsum_source(ty));
    let info: Vec<u32> = words(&[lines, n, inner]).collect();
    c.launch(
        &k,
        &info,
        &[x.buf()],
        &[out.buf()],
        grid1d(lines.div_ceil(WG)),
    );
    out
}
