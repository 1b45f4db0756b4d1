//! Batched, broadcasting, optionally transposed matmul: 64x64 output tiles per 256-thread
//! workgroup, 16-deep k slices staged in workgroup memory, 4x4 outputs per thread. Transposes and
//! broadcast batch dims are only strides in the info buffer, so `matmul_t` costs no copies.
//! Info: `[M, N, K, batch, a_rs, a_cs, b_rs, b_cs, brank, bshape[brank], a_bstr[brank], b_bstr[brank]]`.

use super::{words, PRELUDE};
use crate::context::ctx;
use crate::tensor::{broadcast_shape, broadcast_strides, DType, GpuTensor};

const TILE: usize = 64;

fn source() -> String {
    format!(
        "{PRELUDE}
@group(0) @binding(0) var<storage, read> info: array<u32>;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
var<workgroup> As: array<f32, 1024>;
var<workgroup> Bs: array<f32, 1024>;
@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {{
    let M = info[0];
    let N = info[1];
    let K = info[2];
    let nbatch = info[3];
    let a_rs = info[4];
    let a_cs = info[5];
    let b_rs = info[6];
    let b_cs = info[7];
    let brank = info[8];
    let tx = lid % 16u;
    let ty = lid / 16u;
    let row0 = wid.y * 64u;
    let col0 = wid.x * 64u;
    for (var bz = wid.z; bz < nbatch; bz += nwg.z) {{
        var rem = bz;
        var a_off = 0u;
        var b_off = 0u;
        for (var d = i32(brank) - 1; d >= 0; d--) {{
            let du = u32(d);
            let sz = info[9u + du];
            let co = rem % sz;
            rem = rem / sz;
            a_off += co * info[9u + brank + du];
            b_off += co * info[9u + 2u * brank + du];
        }}
        // One vec4 accumulator per output row of the thread's 4x4 block (registers, no
        // dynamically indexed private array).
        var acc0 = vec4<f32>(0.0);
        var acc1 = vec4<f32>(0.0);
        var acc2 = vec4<f32>(0.0);
        var acc3 = vec4<f32>(0.0);
        for (var k0 = 0u; k0 < K; k0 += 16u) {{
            for (var l = 0u; l < 4u; l++) {{
                let e = lid + l * 256u;
                // A tile: 64 rows x 16 k.
                let am = e / 16u;
                let ak = e % 16u;
                let gm = row0 + am;
                let gk = k0 + ak;
                var av = 0.0;
                if (gm < M && gk < K) {{ av = a[a_off + gm * a_rs + gk * a_cs]; }}
                As[ak * 64u + am] = av;
                // B tile: 16 k x 64 cols.
                let bn = e % 64u;
                let bk = e / 64u;
                let gn = col0 + bn;
                let gk2 = k0 + bk;
                var bv = 0.0;
                if (gn < N && gk2 < K) {{ bv = b[b_off + gk2 * b_rs + gn * b_cs]; }}
                Bs[bk * 64u + bn] = bv;
            }}
            workgroupBarrier();
            for (var kk = 0u; kk < 16u; kk++) {{
                let a4 = vec4<f32>(As[kk * 64u + ty * 4u], As[kk * 64u + ty * 4u + 1u],
                                   As[kk * 64u + ty * 4u + 2u], As[kk * 64u + ty * 4u + 3u]);
                let b4 = vec4<f32>(Bs[kk * 64u + tx * 4u], Bs[kk * 64u + tx * 4u + 1u],
                                   Bs[kk * 64u + tx * 4u + 2u], Bs[kk * 64u + tx * 4u + 3u]);
                acc0 += a4.x * b4;
                acc1 += a4.y * b4;
                acc2 += a4.z * b4;
                acc3 += a4.w * b4;
            }}
            workgroupBarrier();
        }}
        let o_off = bz * M * N;
        let rows = array<vec4<f32>, 4>(acc0, acc1, acc2, acc3);
        for (var i = 0u; i < 4u; i++) {{
            let r = row0 + ty * 4u + i;
            let v = rows[i];
            for (var j = 0u; j < 4u; j++) {{
                let cc = col0 + tx * 4u + j;
                if (r < M && cc < N) {{ out[o_off + r * N + cc] = v[j]; }}
            }}
        }}
    }}
}}
"
    )
}

/// `op(a) @ op(b)` for rank >= 2 tensors of equal rank with broadcast batch dims.
#[track_caller]
pub(crate) fn matmul(a: &GpuTensor, b: &GpuTensor, trans_a: bool, trans_b: bool) -> GpuTensor {
    let r = a.shape.len();
    assert!(
        r >= 2 && b.shape.len() == r,
        "matmul: shapes {:?} and {:?} need equal rank >= 2",
        a.shape,
        b.shape
    );
    let (m, ka) = if trans_a {
        (a.shape[r - 1], a.shape[r - 2])
    } else {
        (a.shape[r - 2], a.shape[r - 1])
    };
    let (kb, n) = if trans_b {
        (b.shape[r - 1], b.shape[r - 2])
    } else {
        (b.shape[r - 2], b.shape[r - 1])
    };
    assert_eq!(
        ka, kb,
        "matmul: inner dims differ for {:?} x {:?} (trans {trans_a}, {trans_b})",
        a.shape, b.shape
    );
    let k = ka;
    let ab = &a.shape[..r - 2];
    let bb = &b.shape[..r - 2];
    let batch_shape = if r > 2 {
        broadcast_shape(&[ab, bb], "matmul")
    } else {
        vec![]
    };
    let nbatch: usize = batch_shape.iter().product();
    let mut out_shape = batch_shape.clone();
    out_shape.extend([m, n]);
    let c = ctx();
    let out = GpuTensor::empty(c, &out_shape, DType::F32);
    if out.numel() == 0 {
        return out;
    }
    if k == 0 {
        return super::elementwise::fill(&out_shape, 0, DType::F32);
    }
    // Batch strides of a and b in elements (0 on broadcast dims).
    let scale = |s: Vec<usize>, mat: usize| s.into_iter().map(|x| x * mat).collect::<Vec<_>>();
    let a_bstr = scale(broadcast_strides(ab, &batch_shape, "matmul"), m * k);
    let b_bstr = scale(broadcast_strides(bb, &batch_shape, "matmul"), k * n);
    let (a_rs, a_cs) = if trans_a { (1, m) } else { (k, 1) };
    let (b_rs, b_cs) = if trans_b { (1, k) } else { (n, 1) };
    let mut info: Vec<u32> =
        words(&[m, n, k, nbatch, a_rs, a_cs, b_rs, b_cs, batch_shape.len()]).collect();
    info.extend(words(&batch_shape));
    info.extend(words(&a_bstr));
    info.extend(words(&b_bstr));
    let kern = c.kernel("matmul", 3, 1, source);
    let gx = n.div_ceil(TILE);
    let gy = m.div_ceil(TILE);
    assert!(
        gx <= 65535 && gy <= 65535,
        "matmul: output {m}x{n} too large for one dispatch"
    );
    let groups = [gx as u32, gy as u32, nbatch.min(65535) as u32];
    c.launch(&kern, &info, &[a.buf(), b.buf()], &[out.buf()], groups);
    out
}
