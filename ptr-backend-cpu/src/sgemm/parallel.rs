//! Splitting one GEMM over the rayon pool: `C` is cut recursively along its longer side into
//! `parts` blocks (on multiples of the micro-tile so that tiles stay full), each an independent
//! sequential GEMM with its own packing. Packing is repeated per block, which costs `O(k n)` or
//! `O(m k)` against `O(m n k)` of arithmetic; in exchange no thread ever waits on another.

use super::kernel::{MR, NR};
use super::pack::View;

/// A block of the product: views of its operands and the corner of `C`.
#[derive(Clone, Copy)]
pub struct Block {
    pub m: usize,
    pub n: usize,
    pub a: View,
    pub b: View,
    pub c: *mut f32,
    pub ldc: usize,
}

// SAFETY: blocks of one product write disjoint parts of `C` and only read `A` and `B`.
unsafe impl Send for Block {}
// SAFETY: as above.
unsafe impl Send for View {}
// SAFETY: as above.
unsafe impl Sync for View {}

/// Runs `run` on `parts` disjoint blocks of `whole`, in parallel where `parts > 1`.
pub fn split(whole: Block, parts: usize, run: &(dyn Fn(Block) + Sync)) {
    if parts <= 1 || (whole.m < 2 * MR && whole.n < 2 * NR) {
        run(whole);
        return;
    }
    let p0 = parts / 2;
    // The longer side, in tiles; but with `A` read in place and `n >= m`, cut `n`: row blocks
    // would each pack all of `B`, column blocks pack only their share (measured: 1024^3 ~146 ->
    // ~184 GFLOP/s). For `m > n` (the encoder's shapes) rows stay faster: column blocks then
    // both stream all of `A`.
    let by_rows = if whole.a.cs == 1 && whole.n >= whole.m && whole.n >= 4 * NR {
        false
    } else {
        whole.m * NR >= whole.n * MR
    };
    let (first, second) = if by_rows {
        let mid = cut(whole.m, p0, parts, MR * 4);
        let mut lo = whole;
        lo.m = mid;
        let mut hi = whole;
        hi.m = whole.m - mid;
        hi.a.ptr = whole.a.ptr.wrapping_add(mid * whole.a.rs);
        hi.c = whole.c.wrapping_add(mid * whole.ldc);
        (lo, hi)
    } else {
        let mid = cut(whole.n, p0, parts, NR);
        let mut lo = whole;
        lo.n = mid;
        let mut hi = whole;
        hi.n = whole.n - mid;
        hi.b.ptr = whole.b.ptr.wrapping_add(mid * whole.b.cs);
        hi.c = whole.c.wrapping_add(mid);
        (lo, hi)
    };
    rayon::join(
        move || split(first, p0, run),
        move || split(second, parts - p0, run),
    );
}

/// The split point of `len` for `p0` of `parts` shares, rounded to a multiple of `unit`.
fn cut(len: usize, p0: usize, parts: usize, unit: usize) -> usize {
    let ideal = len * p0 / parts;
    (((ideal + unit / 2) / unit) * unit).clamp(1, len - 1)
}
