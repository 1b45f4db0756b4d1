//! Layout ops as one dtype-agnostic strided copy: `dst[dst_off + c . dst_str] = src[src_off + c .
//! src_str]` over a region shape. Permute, slice, expand, slice-assign and cat are all instances.
//! Info buffer: `[n, rank, src_off, dst_off, shape[rank], src_str[rank], dst_str[rank]]`.

use super::{words, PRELUDE};
use crate::context::{ctx, grid1d};
use crate::pool::PooledBuffer;
use crate::tensor::{strides, GpuTensor};
use std::ops::Range;
use std::sync::Arc;

const WG: usize = 256;

fn source() -> String {
    format!(
        "{PRELUDE}
@group(0) @binding(0) var<storage, read> info: array<u32>;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;
@compute @workgroup_size({WG})
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let gid = lin_gid(wid, nwg, lid, {WG}u);
    if (gid >= info[0]) {{ return; }}
    let rank = info[1];
    var rem = gid;
    var si = info[2];
    var di = info[3];
    for (var d = i32(rank) - 1; d >= 0; d--) {{
        let du = u32(d);
        let sz = info[4u + du];
        let co = rem % sz;
        rem = rem / sz;
        si += co * info[4u + rank + du];
        di += co * info[4u + 2u * rank + du];
    }}
    dst[di] = src[si];
}}
"
    )
}

/// Copies the region `shape` of `src` (offset/strides in words) into `dst` (offset/strides);
/// `pre_copy` first copies that many bytes of `src_init` into `dst` (for slice-assign).
fn strided_copy(
    src: &Arc<PooledBuffer>,
    src_off: usize,
    src_str: &[usize],
    dst: &Arc<PooledBuffer>,
    dst_off: usize,
    dst_str: &[usize],
    shape: &[usize],
    pre_copy: Option<(&Arc<PooledBuffer>, u64)>,
) {
    let c = ctx();
    let n: usize = shape.iter().product();
    let mut info: Vec<u32> = words(&[n, shape.len(), src_off, dst_off]).collect();
    info.extend(words(shape));
    info.extend(words(src_str));
    info.extend(words(dst_str));
    let k = c.kernel("strided_copy", 2, 1, source);
    c.launch_with(&k, &info, &[src], &[dst], grid1d(n.div_ceil(WG)), |enc| {
        if let Some((init, bytes)) = pre_copy {
            if bytes > 0 {
                enc.copy_buffer_to_buffer(init.raw(), 0, dst.raw(), 0, bytes);
            }
        }
    });
}

/// A contiguous copy of `x` viewed through `shape`, `str` and `off` (words).
pub(crate) fn view_copy(x: &GpuTensor, shape: &[usize], str: &[usize], off: usize) -> GpuTensor {
    let c = ctx();
    let out = GpuTensor::empty(c, shape, x.dtype);
    if out.numel() > 0 {
        strided_copy(
            x.buf(),
            off,
            str,
            out.buf(),
            0,
            &strides(shape),
            shape,
            None,
        );
    }
    out
}

#[track_caller]
pub(crate) fn permute(x: GpuTensor, perm: &[usize]) -> GpuTensor {
    let r = x.shape.len();
    assert_eq!(
        perm.len(),
        r,
        "permute: perm {perm:?} for shape {:?}",
        x.shape
    );
    let mut seen = vec![false; r];
    for &p in perm {
        assert!(p < r && !seen[p], "permute: {perm:?} is not a permutation");
        seen[p] = true;
    }
    if perm.iter().enumerate().all(|(i, &p)| i == p) {
        return x;
    }
    let st = strides(&x.shape);
    let shape: Vec<usize> = perm.iter().map(|&p| x.shape[p]).collect();
    let s: Vec<usize> = perm.iter().map(|&p| st[p]).collect();
    view_copy(&x, &shape, &s, 0)
}

#[track_caller]
fn check_ranges(op: &str, shape: &[usize], ranges: &[Range<usize>]) {
    assert_eq!(
        ranges.len(),
        shape.len(),
        "{op}: {ranges:?} for shape {shape:?}"
    );
    for (r, &s) in ranges.iter().zip(shape) {
        assert!(
            r.start <= r.end && r.end <= s,
            "{op}: range {r:?} out of bounds for shape {shape:?}"
        );
    }
}

#[track_caller]
pub(crate) fn slice(x: GpuTensor, ranges: &[Range<usize>]) -> GpuTensor {
    check_ranges("slice", &x.shape, ranges);
    if ranges
        .iter()
        .zip(&x.shape)
        .all(|(r, &s)| r.start == 0 && r.end == s)
    {
        return x;
    }
    let st = strides(&x.shape);
    let off: usize = ranges.iter().zip(&st).map(|(r, s)| r.start * s).sum();
    let shape: Vec<usize> = ranges.iter().map(|r| r.end - r.start).collect();
    view_copy(&x, &shape, &st, off)
}

#[track_caller]
pub(crate) fn slice_assign(x: GpuTensor, ranges: &[Range<usize>], v: GpuTensor) -> GpuTensor {
    check_ranges("slice_assign", &x.shape, ranges);
    let region: Vec<usize> = ranges.iter().map(|r| r.end - r.start).collect();
    assert_eq!(
        v.shape, region,
        "slice_assign: values {:?} for region {ranges:?}",
        v.shape
    );
    let c = ctx();
    let out = GpuTensor::empty(c, &x.shape, x.dtype);
    let bytes = (x.numel() * 4) as u64;
    let st = strides(&x.shape);
    let off: usize = ranges.iter().zip(&st).map(|(r, s)| r.start * s).sum();
    if v.numel() == 0 {
        c.copy(x.buf(), out.buf(), bytes);
        return out;
    }
    strided_copy(
        v.buf(),
        0,
        &strides(&region),
        out.buf(),
        off,
        &st,
        &region,
        Some((x.buf(), bytes)),
    );
    out
}

#[track_caller]
pub(crate) fn cat(xs: Vec<GpuTensor>, dim: usize) -> GpuTensor {
    assert!(!xs.is_empty(), "cat: no tensors");
    let first = xs[0].shape.clone();
    assert!(dim < first.len(), "cat: dim {dim} for shape {first:?}");
    let mut shape = first.clone();
    shape[dim] = 0;
    for x in &xs {
        assert!(
            x.shape.len() == first.len()
                && x.shape
                    .iter()
                    .zip(&first)
                    .enumerate()
                    .all(|(d, (a, b))| d == dim || a == b),
            "cat: shape {:?} does not match {first:?} outside dim {dim}",
            x.shape
        );
        shape[dim] += x.shape[dim];
    }
    if xs.len() == 1 {
        return xs.into_iter().next().expect("one tensor");
    }
    let c = ctx();
    let out = GpuTensor::empty(c, &shape, xs[0].dtype);
    let ost = strides(&shape);
    let mut at = 0;
    for x in &xs {
        if x.numel() > 0 {
            strided_copy(
                x.buf(),
                0,
                &strides(&x.shape),
                out.buf(),
                at * ost[dim],
                &ost,
                &x.shape,
                None,
            );
        }
        at += x.shape[dim];
    }
    out
}

#[track_caller]
pub(crate) fn expand(x: GpuTensor, shape: &[usize]) -> GpuTensor {
    if x.shape == shape {
        return x;
    }
    let s = crate::tensor::broadcast_strides(&x.shape, shape, "expand");
    view_copy(&x, shape, &s, 0)
}
