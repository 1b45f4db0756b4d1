//! Fused row kernels, one workgroup per row: softmax / log-softmax / masked softmax along any dim
//! (rows addressed as `[outer, n, inner]`), the softmax backward `y * (g - sum(g * y))`, and layer
//! norm over the last dim with its backward (`dx`, plus `g * xhat` rows that a column sum turns
//! into `dgamma`). Each saves the several launches and intermediates of the composite versions.

use super::reduce::{split, sum_dim};
use super::{words, PRELUDE};
use crate::context::{ctx, grid1d};
use crate::tensor::{DType, GpuTensor};

const WG: usize = 128;

/// Workgroup tree reductions over `red` (f32) shared by the row kernels.
fn reducers() -> String {
    format!(
        "
var<workgroup> red: array<f32, {WG}>;
fn wg_sum(v: f32, lid: u32) -> f32 {{
    red[lid] = v;
    workgroupBarrier();
    for (var s = {half}u; s > 0u; s = s >> 1u) {{
        if (lid < s) {{ red[lid] += red[lid + s]; }}
        workgroupBarrier();
    }}
    let r = red[0];
    workgroupBarrier();
    return r;
}}
fn wg_max(v: f32, lid: u32) -> f32 {{
    red[lid] = v;
    workgroupBarrier();
    for (var s = {half}u; s > 0u; s = s >> 1u) {{
        if (lid < s) {{ red[lid] = max(red[lid], red[lid + s]); }}
        workgroupBarrier();
    }}
    let r = red[0];
    workgroupBarrier();
    return r;
}}
",
        half = WG / 2
    )
}

/// mode 0 softmax, 1 log-softmax, 2 masked softmax (binding 2 is the mask, expanded to x).
fn softmax_source(mode: u32) -> String {
    let mask_binding = if mode == 2 {
        "@group(0) @binding(2) var<storage, read> mask: array<u32>;\n@group(0) @binding(3) var<storage, read_write> out: array<f32>;"
    } else {
        "@group(0) @binding(2) var<storage, read_write> out: array<f32>;"
    };
    let excluded = if mode == 2 { "mask[p] != 0u" } else { "false" };
    let write = match mode {
        0 => "out[p] = exp(x[p] - m) / s;",
        1 => "out[p] = x[p] - m - log(s);",
        _ => "out[p] = select(exp(x[p] - m) / s, 0.0, mask[p] != 0u || m == NEG_INF);",
    };
    format!(
        "{PRELUDE}
@group(0) @binding(0) var<storage, read> info: array<u32>;
@group(0) @binding(1) var<storage, read> x: array<f32>;
{mask_binding}
{red}
// Finite stand-in for -inf (WGSL constants must be finite); data below it does not occur.
const NEG_INF: f32 = -3.4028235e38;
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let o = wid.x + wid.y * nwg.x;
    let valid = o < info[0];
    let n = info[1];
    let inner = info[2];
    let base = (o / inner) * n * inner + o % inner;
    var lm = NEG_INF;
    if (valid) {{
        for (var j = lid; j < n; j += {WG}u) {{
            let p = base + j * inner;
            if (!({excluded})) {{ lm = max(lm, x[p]); }}
        }}
    }}
    let m = wg_max(lm, lid);
    var ls = 0.0;
    if (valid && m != NEG_INF) {{
        for (var j = lid; j < n; j += {WG}u) {{
            let p = base + j * inner;
            if (!({excluded})) {{ ls += exp(x[p] - m); }}
        }}
    }}
    let s = wg_sum(ls, lid);
    if (valid) {{
        for (var j = lid; j < n; j += {WG}u) {{
            let p = base + j * inner;
            {write}
        }}
    }}
}}
",
        red = reducers()
    )
}

fn launch_rows(
    key: &str,
    src: impl FnOnce() -> String,
    x: &GpuTensor,
    dim: usize,
    extra_in: &[&GpuTensor],
) -> GpuTensor {
    let (outer, n, inner) = split(&x.shape, dim, key);
    let c = ctx();
    let out = GpuTensor::empty(c, &x.shape, DType::F32);
    let rows = outer * inner;
    if rows == 0 || n == 0 {
        return out;
    }
    let k = c.kernel(key, 2 + extra_in.len(), 1, src);
    let info: Vec<u32> = words(&[rows, n, inner]).collect();
    let mut ins = vec![x.buf()];
    ins.extend(extra_in.iter().map(|t| t.buf()));
    c.launch(&k, &info, &ins, &[out.buf()], grid1d(rows));
    out
}

pub(crate) fn softmax(x: &GpuTensor, dim: usize) -> GpuTensor {
    launch_rows("softmax", || softmax_source(0), x, dim, &[])
}

pub(crate) fn log_softmax(x: &GpuTensor, dim: usize) -> GpuTensor {
    launch_rows("log_softmax", || softmax_source(1), x, dim, &[])
}

/// `mask` must already have x's shape.
pub(crate) fn masked_softmax(x: &GpuTensor, mask: &GpuTensor, dim: usize) -> GpuTensor {
    launch_rows("masked_softmax", || softmax_source(2), x, dim, &[mask])
}

fn softmax_bwd_source() -> String {
    format!(
        "{PRELUDE}
@group(0) @binding(0) var<storage, read> info: array<u32>;
@group(0) @binding(1) var<storage, read> y: array<f32>;
@group(0) @binding(2) var<storage, read> g: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
{red}
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let o = wid.x + wid.y * nwg.x;
    let valid = o < info[0];
    let n = info[1];
    let inner = info[2];
    let base = (o / inner) * n * inner + o % inner;
    var acc = 0.0;
    if (valid) {{
        for (var j = lid; j < n; j += {WG}u) {{
            let p = base + j * inner;
            acc += g[p] * y[p];
        }}
    }}
    let dt = wg_sum(acc, lid);
    if (valid) {{
        for (var j = lid; j < n; j += {WG}u) {{
            let p = base + j * inner;
            out[p] = y[p] * (g[p] - dt);
        }}
    }}
}}
",
        red = reducers()
    )
}

/// `y` and `g` of equal shape.
#[track_caller]
pub(crate) fn softmax_backward(y: &GpuTensor, g: &GpuTensor, dim: usize) -> GpuTensor {
    assert_eq!(
        y.shape, g.shape,
        "softmax_backward: y {:?} vs g {:?}",
        y.shape, g.shape
    );
    launch_rows("softmax_backward", softmax_bwd_source, y, dim, &[g])
}

/// Info: `[rows, d, has_gamma, has_beta, eps bits]`.
fn ln_source() -> String {
    format!(
        "{PRELUDE}
@group(0) @binding(0) var<storage, read> info: array<u32>;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> gamma: array<f32>;
@group(0) @binding(3) var<storage, read> beta: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;
{red}
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let r = wid.x + wid.y * nwg.x;
    let valid = r < info[0];
    let d = info[1];
    let base = r * d;
    let eps = bitcast<f32>(info[4]);
    var acc = 0.0;
    if (valid) {{ for (var j = lid; j < d; j += {WG}u) {{ acc += x[base + j]; }} }}
    let mean = wg_sum(acc, lid) / f32(d);
    var acc2 = 0.0;
    if (valid) {{ for (var j = lid; j < d; j += {WG}u) {{ let t = x[base + j] - mean; acc2 += t * t; }} }}
    let rstd = inverseSqrt(wg_sum(acc2, lid) / f32(d) + eps);
    if (valid) {{
        for (var j = lid; j < d; j += {WG}u) {{
            var v = (x[base + j] - mean) * rstd;
            if (info[2] != 0u) {{ v = v * gamma[j]; }}
            if (info[3] != 0u) {{ v = v + beta[j]; }}
            out[base + j] = v;
        }}
    }}
}}
",
        red = reducers()
    )
}

#[track_caller]
pub(crate) fn layer_norm(
    x: &GpuTensor,
    gamma: Option<&GpuTensor>,
    beta: Option<&GpuTensor>,
    eps: f64,
) -> GpuTensor {
    let d = *x.shape.last().expect("layer_norm: rank-0 input");
    for (name, p) in [("gamma", gamma), ("beta", beta)] {
        if let Some(p) = p {
            assert_eq!(
                p.numel(),
                d,
                "layer_norm: {name} {:?} for x {:?}",
                p.shape,
                x.shape
            );
        }
    }
    let c = ctx();
    let out = GpuTensor::empty(c, &x.shape, DType::F32);
    let rows = x.numel().checked_div(d).unwrap_or(0);
    if rows == 0 {
        return out;
    }
    let k = c.kernel("layer_norm", 4, 1, ln_source);
    let mut info: Vec<u32> = words(&[rows, d]).collect();
    info.extend([
        gamma.is_some() as u32,
        beta.is_some() as u32,
        (eps as f32).to_bits(),
    ]);
    let gb = gamma.unwrap_or(x).buf();
    let bb = beta.unwrap_or(x).buf();
    c.launch(&k, &info, &[x.buf(), gb, bb], &[out.buf()], grid1d(rows));
    out
}

/// Info: `[rows, d, has_gamma, 0, eps bits]`. Outputs dx and `g * xhat`.
fn ln_bwd_source() -> String {
    format!(
        "{PRELUDE}
@group(0) @binding(0) var<storage, read> info: array<u32>;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> gamma: array<f32>;
@group(0) @binding(3) var<storage, read> g: array<f32>;
@group(0) @binding(4) var<storage, read_write> dx: array<f32>;
@group(0) @binding(5) var<storage, read_write> gxhat: array<f32>;
{red}
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let r = wid.x + wid.y * nwg.x;
    let valid = r < info[0];
    let d = info[1];
    let base = r * d;
    let eps = bitcast<f32>(info[4]);
    let has_gamma = info[2] != 0u;
    var acc = 0.0;
    if (valid) {{ for (var j = lid; j < d; j += {WG}u) {{ acc += x[base + j]; }} }}
    let mean = wg_sum(acc, lid) / f32(d);
    var acc2 = 0.0;
    if (valid) {{ for (var j = lid; j < d; j += {WG}u) {{ let t = x[base + j] - mean; acc2 += t * t; }} }}
    let rstd = inverseSqrt(wg_sum(acc2, lid) / f32(d) + eps);
    var s1 = 0.0;
    var s2 = 0.0;
    if (valid) {{
        for (var j = lid; j < d; j += {WG}u) {{
            let xh = (x[base + j] - mean) * rstd;
            var dxh = g[base + j];
            if (has_gamma) {{ dxh = dxh * gamma[j]; }}
            s1 += dxh;
            s2 += dxh * xh;
        }}
    }}
    let m1 = wg_sum(s1, lid) / f32(d);
    let m2 = wg_sum(s2, lid) / f32(d);
    if (valid) {{
        for (var j = lid; j < d; j += {WG}u) {{
            let xh = (x[base + j] - mean) * rstd;
            var dxh = g[base + j];
            if (has_gamma) {{ dxh = dxh * gamma[j]; }}
            dx[base + j] = rstd * (dxh - m1 - xh * m2);
            gxhat[base + j] = g[base + j] * xh;
        }}
    }}
}}
",
        red = reducers()
    )
}

/// `(dx, dgamma, dbeta)`; the last two only with `gamma`, shaped like it.
#[track_caller]
pub(crate) fn layer_norm_backward(
    x: &GpuTensor,
    gamma: Option<&GpuTensor>,
    g: &GpuTensor,
    eps: f64,
) -> (GpuTensor, Option<GpuTensor>, Option<GpuTensor>) {
    assert_eq!(
        x.shape, g.shape,
        "layer_norm_backward: x {:?} vs g {:?}",
        x.shape, g.shape
    );
    let d = *x.shape.last().expect("layer_norm_backward: rank-0 input");
    let c = ctx();
    let dx = GpuTensor::empty(c, &x.shape, DType::F32);
    let gxh = GpuTensor::empty(c, &x.shape, DType::F32);
    let rows = x.numel().checked_div(d).unwrap_or(0);
    if rows > 0 {
        let k = c.kernel("layer_norm_backward", 4, 2, ln_bwd_source);
        let mut info: Vec<u32> = words(&[rows, d]).collect();
        info.extend([gamma.is_some() as u32, 0, (eps as f32).to_bits()]);
        let gb = gamma.unwrap_or(x).buf();
        c.launch(
            &k,
            &info,
            &[x.buf(), gb, g.buf()],
            &[dx.buf(), gxh.buf()],
            grid1d(rows),
        );
    }
    match gamma {
        Some(gm) => {
            let col_sum = |t: GpuTensor| sum_dim(&t.reshaped(&[rows, d]), 0).reshaped(&gm.shape);
            let dgamma = col_sum(gxh);
            let dbeta = col_sum(g.clone());
            (dx, Some(dgamma), Some(dbeta))
        }
        None => (dx, None, None),
    }
}
