//! The one elementwise kernel family: 0 to 3 broadcast inputs, a WGSL expression over their raw
//! words `a`, `b`, `c` and two scalar words `s0`, `s1`, written to a contiguous output. Every
//! unary, binary, scalar, comparison, select, cast and fill op is an instance (the pipeline cache
//! key is the arity plus the expression). Indexing goes through the per-op info buffer:
//! `[n, rank, s0, s1, out_shape[rank], strides_in0[rank], ..]`.

use super::{words, PRELUDE};
use crate::context::{ctx, grid1d};
use crate::pool::PooledBuffer;
use crate::tensor::{broadcast_strides, DType, GpuTensor};
use std::sync::Arc;

const WG: usize = 256;

fn source(arity: usize, expr: &str) -> String {
    let mut s = String::from(PRELUDE);
    s.push_str("@group(0) @binding(0) var<storage, read> info: array<u32>;\n");
    for k in 0..arity {
        s.push_str(&format!(
            "@group(0) @binding({}) var<storage, read> in{k}: array<u32>;\n",
            k + 1
        ));
    }
    s.push_str(&format!(
        "@group(0) @binding({}) var<storage, read_write> out: array<u32>;\n",
        arity + 1
    ));
    s.push_str(&format!(
        "@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let gid = lin_gid(wid, nwg, lid, {WG}u);
    let n = info[0];
    if (gid >= n) {{ return; }}
    let rank = info[1];
    let s0 = info[2];
    let s1 = info[3];
    var rem = gid;
    var i0 = 0u; var i1 = 0u; var i2 = 0u;
    for (var d = i32(rank) - 1; d >= 0; d--) {{
        let du = u32(d);
        let sz = info[4u + du];
        let co = rem % sz;
        rem = rem / sz;
        i0 += co * info[4u + rank + du];
        i1 += co * info[4u + 2u * rank + du];
        i2 += co * info[4u + 3u * rank + du];
    }}
"
    ));
    for (k, v) in ["a", "b", "c"].iter().enumerate().take(arity) {
        s.push_str(&format!("    let {v} = in{k}[i{k}];\n"));
    }
    s.push_str(&format!("    out[gid] = {expr};\n}}\n"));
    s
}

/// `out = expr(inputs...)` over the broadcast of the inputs' shapes to `out_shape`.
#[track_caller]
pub(crate) fn map(
    op: &str,
    inputs: &[&GpuTensor],
    out_shape: &[usize],
    out_dtype: DType,
    expr: &str,
    scalars: [u32; 2],
) -> GpuTensor {
    assert!(inputs.len() <= 3, "map: at most three inputs");
    let c = ctx();
    let out = GpuTensor::empty(c, out_shape, out_dtype);
    let n = out.numel();
    if n == 0 {
        return out;
    }
    let all_same = inputs.iter().all(|t| t.shape == out_shape);
    let mut info: Vec<u32> = vec![0, 0, scalars[0], scalars[1]];
    if all_same {
        // Contiguous fast path: one dim, unit strides.
        info[1] = 1;
        info.extend(words(&[n]));
        info.extend([1, 1, 1]);
    } else {
        info[1] = out_shape.len() as u32;
        info.extend(words(out_shape));
        for k in 0..3 {
            match inputs.get(k) {
                Some(t) => info.extend(words(&broadcast_strides(&t.shape, out_shape, op))),
                None => info.extend(std::iter::repeat_n(0, out_shape.len())),
            }
        }
    }
    info[0] = words(&[n]).next().unwrap_or(0);
    let arity = inputs.len();
    let key = format!("ew{arity}:{expr}");
    let k = c.kernel(&key, arity + 1, 1, || source(arity, expr));
    let bufs: Vec<&Arc<PooledBuffer>> = inputs.iter().map(|t| t.buf()).collect();
    c.launch(&k, &info, &bufs, &[out.buf()], grid1d(n.div_ceil(WG)));
    out
}

/// A tensor of `shape` with every word `value`.
pub(crate) fn fill(shape: &[usize], value: u32, dtype: DType) -> GpuTensor {
    map("full", &[], shape, dtype, "s0", [value, 0])
}
