//! Indexing kernels: gather and index-select (dtype-agnostic, raw words), scatter-add (each output
//! element sums its matching sources in index order: deterministic, no float atomics, which WGSL
//! lacks), and a stable sort by rank counting (each element counts the elements that sort before
//! it: O(n^2) per line, fine for the line lengths our models sort, e.g. modes or candidates).
//! Indices outside their dim are not checked on the GPU (reads then return an unspecified value).

use super::reduce::split;
use super::{words, PRELUDE};
use crate::context::{ctx, grid1d};
use crate::tensor::{strides, DType, GpuTensor};

const WG: usize = 256;

const HEAD: &str = "
@group(0) @binding(0) var<storage, read> info: array<u32>;
";

/// Shared body: decode `gid` over `shape` (at info[4..]) and build the source offset from the
/// strides at info[4 + rank..], skipping `dim` whose coordinate is `sel`.
fn select_source(sel: &str) -> String {
    format!(
        "{PRELUDE}{HEAD}@group(0) @binding(1) var<storage, read> x: array<u32>;
@group(0) @binding(2) var<storage, read> idx: array<i32>;
@group(0) @binding(3) var<storage, read_write> out: array<u32>;
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let gid = lin_gid(wid, nwg, lid, {WG}u);
    if (gid >= info[0]) {{ return; }}
    let rank = info[1];
    let dim = info[2];
    var rem = gid;
    var xi = 0u;
    for (var d = i32(rank) - 1; d >= 0; d--) {{
        let du = u32(d);
        let sz = info[4u + du];
        let co = rem % sz;
        rem = rem / sz;
        var cd = co;
        if (du == dim) {{ cd = u32({sel}); }}
        xi += cd * info[4u + rank + du];
    }}
    out[gid] = x[xi];
}}
"
    )
}

fn launch_select(
    key: &str,
    sel: &str,
    x: &GpuTensor,
    dim: usize,
    idx: &GpuTensor,
    out_shape: &[usize],
) -> GpuTensor {
    let c = ctx();
    let out = GpuTensor::empty(c, out_shape, x.dtype);
    let n = out.numel();
    if n == 0 {
        return out;
    }
    let mut info: Vec<u32> = words(&[n, out_shape.len(), dim, 0]).collect();
    info.extend(words(out_shape));
    info.extend(words(&strides(&x.shape)));
    let k = c.kernel(key, 3, 1, || select_source(sel));
    c.launch(
        &k,
        &info,
        &[x.buf(), idx.buf()],
        &[out.buf()],
        grid1d(n.div_ceil(WG)),
    );
    out
}

/// `out[..j..] = x[..idx[..j..]..]` along `dim`; out has idx's shape.
#[track_caller]
pub(crate) fn gather(x: &GpuTensor, dim: usize, idx: &GpuTensor) -> GpuTensor {
    let r = x.shape.len();
    assert!(
        dim < r && idx.shape.len() == r,
        "gather: dim {dim}, x {:?}, idx {:?}",
        x.shape,
        idx.shape
    );
    for d in 0..r {
        assert!(
            d == dim || idx.shape[d] <= x.shape[d],
            "gather: idx {:?} larger than x {:?} outside dim {dim}",
            idx.shape,
            x.shape
        );
    }
    launch_select("gather", "idx[gid]", x, dim, idx, &idx.shape.clone())
}

/// Rows `idx` (1-D) of `x` along `dim`.
#[track_caller]
pub(crate) fn index_select(x: &GpuTensor, dim: usize, idx: &GpuTensor) -> GpuTensor {
    assert!(
        dim < x.shape.len() && idx.shape.len() == 1,
        "index_select: dim {dim}, x {:?}, idx {:?}",
        x.shape,
        idx.shape
    );
    let mut shape = x.shape.clone();
    shape[dim] = idx.shape[0];
    launch_select("index_select", "idx[co]", x, dim, idx, &shape)
}

/// Info: `[n, rank, dim, m, x_shape[r], idx_strides[r], idx_shape[r]]`.
fn scatter_source() -> String {
    format!(
        "{PRELUDE}{HEAD}@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> idx: array<i32>;
@group(0) @binding(3) var<storage, read> src: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let gid = lin_gid(wid, nwg, lid, {WG}u);
    if (gid >= info[0]) {{ return; }}
    let rank = info[1];
    let dim = info[2];
    let m = info[3];
    var rem = gid;
    var base = 0u;
    var tgt = 0;
    var inb = true;
    for (var d = i32(rank) - 1; d >= 0; d--) {{
        let du = u32(d);
        let sz = info[4u + du];
        let co = rem % sz;
        rem = rem / sz;
        if (du == dim) {{
            tgt = i32(co);
        }} else {{
            if (co >= info[4u + 2u * rank + du]) {{ inb = false; }}
            base += co * info[4u + rank + du];
        }}
    }}
    var acc = x[gid];
    if (inb) {{
        let st = info[4u + rank + dim];
        for (var j = 0u; j < m; j++) {{
            let p = base + j * st;
            if (idx[p] == tgt) {{ acc += src[p]; }}
        }}
    }}
    out[gid] = acc;
}}
"
    )
}

#[track_caller]
pub(crate) fn scatter_add(
    x: &GpuTensor,
    dim: usize,
    idx: &GpuTensor,
    src: &GpuTensor,
) -> GpuTensor {
    let r = x.shape.len();
    assert!(
        dim < r && idx.shape.len() == r && idx.shape == src.shape,
        "scatter_add: dim {dim}, x {:?}, idx {:?}, src {:?}",
        x.shape,
        idx.shape,
        src.shape
    );
    let c = ctx();
    let out = GpuTensor::empty(c, &x.shape, DType::F32);
    let n = out.numel();
    if n == 0 {
        return out;
    }
    let mut info: Vec<u32> = words(&[n, r, dim, idx.shape[dim]]).collect();
    info.extend(words(&x.shape));
    info.extend(words(&strides(&idx.shape)));
    info.extend(words(&idx.shape));
    let k = c.kernel("scatter_add", 4, 1, scatter_source);
    c.launch(
        &k,
        &info,
        &[x.buf(), idx.buf(), src.buf()],
        &[out.buf()],
        grid1d(n.div_ceil(WG)),
    );
    out
}

/// Info: `[numel, n, inner, descending]`.
fn sort_source() -> String {
    format!(
        "{PRELUDE}{HEAD}@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> vals: array<f32>;
@group(0) @binding(3) var<storage, read_write> idxs: array<i32>;
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let p = lin_gid(wid, nwg, lid, {WG}u);
    if (p >= info[0]) {{ return; }}
    let n = info[1];
    let inner = info[2];
    let desc = info[3] != 0u;
    let jj = (p / inner) % n;
    let base = (p / (n * inner)) * n * inner + p % inner;
    let v = x[p];
    var rank = 0u;
    for (var j = 0u; j < n; j++) {{
        let w = x[base + j * inner];
        let bef = select((w < v), (w > v), desc) || (w == v && j < jj);
        if (bef) {{ rank++; }}
    }}
    vals[base + rank * inner] = v;
    idxs[base + rank * inner] = i32(jj);
}}
"
    )
}

/// Stable sort along `dim`: values and source indices.
#[track_caller]
pub(crate) fn sort(x: &GpuTensor, dim: usize, descending: bool) -> (GpuTensor, GpuTensor) {
    let (_, n, inner) = split(&x.shape, dim, "sort");
    let c = ctx();
    let vals = GpuTensor::empty(c, &x.shape, DType::F32);
    let idxs = GpuTensor::empty(c, &x.shape, DType::I32);
    let total = x.numel();
    if total == 0 {
        return (vals, idxs);
    }
    let info: Vec<u32> = words(&[total, n, inner, descending as usize]).collect();
    let k = c.kernel("sort", 2, 2, sort_source);
    c.launch(
        &k,
        &info,
        &[x.buf()],
        &[vals.buf(), idxs.buf()],
        grid1d(total.div_ceil(WG)),
    );
    (vals, idxs)
}
