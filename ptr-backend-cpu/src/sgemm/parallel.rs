//! Splitting one GEMM over the threads (`crate::team`): `C` is cut into an `rows x cols` grid of `parts`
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
// SAFETY: as above; a shared `Block` is only copied and cut into disjoint blocks.
unsafe impl Sync for Block {}
// SAFETY: as above.
unsafe impl Send for View {}
// SAFETY: as above.
unsafe impl Sync for View {}

/// Runs `run` on the `rows x cols` blocks of `whole` (`grid`) as one team job (`crate::team`;
/// a single block runs on the calling thread).
pub fn split(whole: Block, parts: usize, run: &(dyn Fn(Block) + Sync)) {
    let (rows, cols) = grid(whole.m, whole.n, parts);
    let row_at = |r: usize| bound(whole.m, r, rows, MR);
    let col_at = |c: usize| bound(whole.n, c, cols, NR);
    crate::team::for_each(rows * cols, &|i| {
        let (r, c) = (i / cols, i % cols);
        let (i0, j0) = (row_at(r), col_at(c));
        let mut blk = whole;
        blk.m = row_at(r + 1) - i0;
        blk.n = col_at(c + 1) - j0;
        blk.a.ptr = whole.a.ptr.wrapping_add(i0 * whole.a.rs);
        blk.b.ptr = whole.b.ptr.wrapping_add(j0 * whole.b.cs);
        blk.c = whole.c.wrapping_add(i0 * whole.ldc + j0);
        run(blk);
    });
}

/// The `rows x cols` grid (`rows * cols = parts`, or fewer blocks where a side is too short for
/// two tiles per block) with the least packing.
pub fn grid(m: usize, n: usize, parts: usize) -> (usize, usize) {
    let parts = parts.max(1);
    let max_rows = (m / (2 * MR)).max(1);
    let max_cols = (n / (2 * NR)).max(1);
    (1..=parts)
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

/// Start of share `p` of `parts` over `len`, on multiples of `unit` (0 and `len` at the ends).
fn bound(len: usize, p: usize, parts: usize, unit: usize) -> usize {
    match p {
        0 => 0,
        p if p >= parts => len,
        p => (((len * p / parts + unit / 2) / unit) * unit).clamp(1, len - 1),
    }
}
