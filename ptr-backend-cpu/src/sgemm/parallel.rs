//! Splitting one GEMM over the rayon pool: `C` is cut into an `rows x cols` grid of `parts`
//! blocks (on multiples of the micro-tile so that tiles stay full), each an independent
//! sequential GEMM with its own packing, so no thread ever waits on another inside a product.
//! The price is repeated packing: every row block packs its columns of `B` and every column
//! block its rows of `A`, so the grid is chosen to pack the least, `k (rows n + cols m)` floats
//! (on this machine packing streams from memory and was ~10% of a 1024 product per thread).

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
    let (rows, cols) = grid(whole.m, whole.n, parts);
    if rows * cols <= 1 {
        run(whole);
        return;
    }
    split_grid(whole, rows, cols, run);
}

/// The `rows x cols` grid (`rows * cols = parts`, or fewer blocks where a side is too short for
/// two tiles per block) with the least packing.
pub fn grid(m: usize, n: usize, parts: usize) -> (usize, usize) {
    let max_rows = (m / (2 * MR)).max(1);
    let max_cols = (n / (2 * NR)).max(1);
    (1..=parts.max(1))
        .filter(|&rows| parts.is_multiple_of(rows))
        .map(|rows| (rows.min(max_rows), (parts / rows).min(max_cols)))
        // More blocks first (an idle thread costs more than packing), then the least packing,
        // then row blocks (contiguous rows of `C`).
        .min_by_key(|&(r, c)| {
            (
                std::cmp::Reverse(r * c),
                r * n + c * m,
                std::cmp::Reverse(r),
            )
        })
        .unwrap_or((1, 1))
}

/// Cuts `whole` into `rows` row bands, each into `cols` column blocks, joined recursively.
fn split_grid(whole: Block, rows: usize, cols: usize, run: &(dyn Fn(Block) + Sync)) {
    if rows > 1 {
        let r0 = rows / 2;
        let mid = cut(whole.m, r0, rows, MR);
        let mut lo = whole;
        lo.m = mid;
        let mut hi = whole;
        hi.m = whole.m - mid;
        hi.a.ptr = whole.a.ptr.wrapping_add(mid * whole.a.rs);
        hi.c = whole.c.wrapping_add(mid * whole.ldc);
        rayon::join(
            move || split_grid(lo, r0, cols, run),
            move || split_grid(hi, rows - r0, cols, run),
        );
    } else if cols > 1 {
        let c0 = cols / 2;
        let mid = cut(whole.n, c0, cols, NR);
        let mut lo = whole;
        lo.n = mid;
        let mut hi = whole;
        hi.n = whole.n - mid;
        hi.b.ptr = whole.b.ptr.wrapping_add(mid * whole.b.cs);
        hi.c = whole.c.wrapping_add(mid);
        rayon::join(
            move || split_grid(lo, 1, c0, run),
            move || split_grid(hi, 1, cols - c0, run),
        );
    } else {
        run(whole);
    }
}

/// The split point of `len` for `p0` of `parts` shares, rounded to a multiple of `unit`.
fn cut(len: usize, p0: usize, parts: usize, unit: usize) -> usize {
    let ideal = len * p0 / parts;
    (((ideal + unit / 2) / unit) * unit).clamp(1, len - 1)
}
