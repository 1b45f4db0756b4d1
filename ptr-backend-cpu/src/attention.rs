//! Fused scaled dot-product attention, forward and backward, over `[b, h, n, d]` tensors:
//! `y = softmax(scale q k^T + mask) v` (Vaswani et al. 2017, eq. 1) with a key-padding and/or an
//! additive mask. Work is split into blocks of query rows per (batch, head); a block's scores
//! `[rows, n_k]` live in a per-thread scratch buffer that stays in cache, so the `[b, h, n_q, n_k]`
//! score, weight and gradient tensors of the composite version are never materialised.
//!
//! The backward recomputes each block's weights from q and k (as FlashAttention does) and uses
//! `ds = p * (dp - rowsum(p * dp))` with `dp = g v^T`; then `dq = scale ds k`,
//! `dk = scale ds^T q`, `dv = p^T g`, accumulating dk and dv over the query blocks of a head.
//! Each call records how many query blocks every head ran (`take_last_attention_blocks`), so tests can
//! prove that a case exercises that accumulation.

use crate::element::CpuFloat;
use crate::simd;
use rayon::prelude::*;
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// What one fused attention call ran: the pass, the (batch, head) pairs and the fewest query
/// blocks any of them ran (0 when the call had nothing to compute).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AttentionBlocks {
    pub backward: bool,
    pub heads: usize,
    pub min_blocks_per_head: usize,
}

thread_local! {
    /// The record of the last fused call made from this thread.
    static LAST_RUN: Cell<Option<AttentionBlocks>> = const { Cell::new(None) };
}

/// Takes the record of the last fused attention forward or backward called from this thread
/// (`None` when none ran since the last take, e.g. when the backend fell back to the composite).
pub fn take_last_attention_blocks() -> Option<AttentionBlocks> {
    LAST_RUN.take()
}

/// Counts the query blocks each head runs, from any thread, and records the call when done.
struct BlockCount(Vec<AtomicUsize>);

impl BlockCount {
    fn new(heads: usize) -> Self {
        BlockCount((0..heads).map(|_| AtomicUsize::new(0)).collect())
    }
    fn hit(&self, head: usize) {
        self.0[head].fetch_add(1, Ordering::Relaxed);
    }
    fn record(self, backward: bool) {
        let min = self.0.iter().map(|c| c.load(Ordering::Relaxed)).min();
        LAST_RUN.set(Some(AttentionBlocks {
            backward,
            heads: self.0.len(),
            min_blocks_per_head: min.unwrap_or(0),
        }));
    }
}

/// Shapes and masks of one attention call. `q [b, h, nq, d]`, `k [b, h, nk, d]`,
/// `v [b, h, nk, dv]`, all contiguous.
pub struct Attn<'a, E> {
    pub q: &'a [E],
    pub k: &'a [E],
    pub v: &'a [E],
    pub b: usize,
    pub h: usize,
    pub nq: usize,
    pub nk: usize,
    pub d: usize,
    pub dv: usize,
    /// `[b, nk]`, `true` = excluded key.
    pub key_padding: Option<&'a [bool]>,
    /// Additive mask data and its strides over `[b, h, nq, nk]` (0 on broadcast dims).
    pub additive: Option<(&'a [E], [usize; 4])>,
    pub scale: E,
}

/// Query rows per block: the block's `[rows, nk]` scores take about 512 KiB of f32 (two such
/// buffers in the backward). Every block re-packs `k^T` for its GEMM, so taller blocks pay
/// off: 128 rather than 64 rows at `nk` 1024 took encoder fwd+bwd B4 N1024 from 573 to 476 ms
/// (medians of 8 interleaved rounds; per-round ratio 0.89) on a 1 MiB-L2 Skylake-class VM.
fn block_rows(nq: usize, nk: usize) -> usize {
    (131_072 / nk.max(1)).clamp(16, 256).min(nq.max(1))
}

impl<E: CpuFloat> Attn<'_, E> {
    /// Scores of query rows `r0..r0 + rows` of head `bh` into `s [rows, nk]`, masked, then
    /// softmax in place. Rows whose keys are all excluded become zeros.
    fn weights(&self, bh: usize, r0: usize, rows: usize, s: &mut [E]) {
        let (nq, nk, d) = (self.nq, self.nk, self.d);
        let q = &self.q[(bh * nq + r0) * d..(bh * nq + r0 + rows) * d];
        let k = &self.k[bh * nk * d..(bh + 1) * nk * d];
        E::gemm_seq(
            s, nk, q, d, false, k, d, true, rows, nk, d, self.scale, false,
        );
        simd::dispatch!(mask_softmax_rows(self, bh, r0, s));
    }

    /// `[b, h, nq, dv]` output.
    pub fn forward(&self) -> Vec<E> {
        let (nq, nk, dv) = (self.nq, self.nk, self.dv);
        let bh_n = self.b * self.h;
        let mut out = crate::alloc::filled(bh_n * nq * dv, E::zero());
        let count = BlockCount::new(bh_n);
        if out.is_empty() || nk == 0 {
            count.record(false);
            return out;
        }
        let br = block_rows(nq, nk);
        let blocks = nq.div_ceil(br);
        // One task per (head, query block); each block of `out` is contiguous.
        let tasks: Vec<(usize, usize, &mut [E])> = out
            .chunks_mut(nq * dv)
            .enumerate()
            .flat_map(|(bh, o)| {
                o.chunks_mut(br * dv)
                    .enumerate()
                    .map(move |(j, ob)| (bh, j * br, ob))
            })
            .collect();
        debug_assert_eq!(tasks.len(), bh_n * blocks);
        tasks.into_par_iter().for_each_init(
            || vec![E::zero(); br * nk],
            |s, (bh, r0, ob)| {
                let rows = ob.len() / dv;
                let s = &mut s[..rows * nk];
                count.hit(bh);
                self.weights(bh, r0, rows, s);
                let v = &self.v[bh * nk * dv..(bh + 1) * nk * dv];
                E::gemm_seq(
                    ob,
                    dv,
                    s,
                    nk,
                    false,
                    v,
                    dv,
                    false,
                    rows,
                    dv,
                    nk,
                    E::one(),
                    false,
                );
            },
        );
        count.record(false);
        out
    }

    /// `(dq, dk, dv)` given the upstream gradient `g [b, h, nq, dv]`.
    pub fn backward(&self, g: &[E]) -> (Vec<E>, Vec<E>, Vec<E>) {
        let (nq, nk, d, dv) = (self.nq, self.nk, self.d, self.dv);
        let bh_n = self.b * self.h;
        let mut dq = crate::alloc::filled(bh_n * nq * d, E::zero());
        let mut dk = crate::alloc::filled(bh_n * nk * d, E::zero());
        let mut dvv = crate::alloc::filled(bh_n * nk * dv, E::zero());
        let count = BlockCount::new(bh_n);
        if bh_n == 0 || nq == 0 || nk == 0 {
            count.record(true);
            return (dq, dk, dvv);
        }
        let br = block_rows(nq, nk);
        // One task per head: dk and dv accumulate over its query blocks.
        dq.par_chunks_mut(nq * d.max(1))
            .zip(dk.par_chunks_mut(nk * d.max(1)))
            .zip(dvv.par_chunks_mut(nk * dv.max(1)))
            .enumerate()
            .for_each_init(
                || (vec![E::zero(); br * nk], vec![E::zero(); br * nk]),
                |(p, dp), (bh, ((dqh, dkh), dvh))| {
                    let qh = &self.q[bh * nq * d..(bh + 1) * nq * d];
                    let kh = &self.k[bh * nk * d..(bh + 1) * nk * d];
                    let vh = &self.v[bh * nk * dv..(bh + 1) * nk * dv];
                    let gh = &g[bh * nq * dv..(bh + 1) * nq * dv];
                    let mut r0 = 0;
                    while r0 < nq {
                        let rows = br.min(nq - r0);
                        let (p, dp) = (&mut p[..rows * nk], &mut dp[..rows * nk]);
                        self.weights(bh, r0, rows, p);
                        let gb = &gh[r0 * dv..(r0 + rows) * dv];
                        let qb = &qh[r0 * d..(r0 + rows) * d];
                        let first = r0 == 0;
                        // dv (+)= p^T g
                        E::gemm_seq(
                            dvh,
                            dv,
                            p,
                            nk,
                            true,
                            gb,
                            dv,
                            false,
                            nk,
                            dv,
                            rows,
                            E::one(),
                            !first,
                        );
                        // dp = g v^T
                        E::gemm_seq(
                            dp,
                            nk,
                            gb,
                            dv,
                            false,
                            vh,
                            dv,
                            true,
                            rows,
                            nk,
                            dv,
                            E::one(),
                            false,
                        );
                        simd::dispatch!(softmax_grad_rows(p, dp, nk));
                        // dq = scale ds k ; dk (+)= scale ds^T q
                        let dqb = &mut dqh[r0 * d..(r0 + rows) * d];
                        E::gemm_seq(
                            dqb, d, dp, nk, false, kh, d, false, rows, d, nk, self.scale, false,
                        );
                        E::gemm_seq(
                            dkh, d, dp, nk, true, qb, d, false, nk, d, rows, self.scale, !first,
                        );
                        r0 += rows;
                        count.hit(bh);
                    }
                },
            );
        count.record(true);
        (dq, dk, dvv)
    }
}

/// Adds the masks to the block's scores `s [rows, nk]` (query rows from `r0` of head `bh`) and
/// applies the softmax to each row in place.
#[inline(always)]
fn mask_softmax_rows<E: CpuFloat>(a: &Attn<'_, E>, bh: usize, r0: usize, s: &mut [E]) {
    let nk = a.nk;
    let (bi, hi) = (bh / a.h, bh % a.h);
    let kp = a.key_padding.map(|m| &m[bi * nk..(bi + 1) * nk]);
    for (i, row) in s.chunks_mut(nk).enumerate() {
        if let Some((add, st)) = a.additive {
            let base = bi * st[0] + hi * st[1] + (r0 + i) * st[2];
            if st[3] == 1 {
                row.iter_mut()
                    .zip(&add[base..base + nk])
                    .for_each(|(s, &a)| *s += a);
            } else {
                for (j, s) in row.iter_mut().enumerate() {
                    *s += add[base + j * st[3]];
                }
            }
        }
        if let Some(kp) = kp {
            for (s, &m) in row.iter_mut().zip(kp) {
                if m {
                    *s = E::neg_infinity();
                }
            }
        }
        softmax_row(row);
    }
}

/// Lanes of the explicit partial sums below: float reductions do not vectorise unless the
/// accumulation order is spelled out lane by lane.
const L: usize = 16;

/// In-place softmax of one row; a row with no finite entry (every key excluded) becomes zeros.
#[inline(always)]
fn softmax_row<E: CpuFloat>(row: &mut [E]) {
    let mut acc = [E::neg_infinity(); L];
    let mut it = row.chunks_exact(L);
    for c in &mut it {
        for i in 0..L {
            acc[i] = if c[i] > acc[i] { c[i] } else { acc[i] };
        }
    }
    let mut m = E::neg_infinity();
    for &v in acc.iter().chain(it.remainder()) {
        m = if v > m { v } else { m };
    }
    if m == E::neg_infinity() {
        row.iter_mut().for_each(|v| *v = E::zero());
        return;
    }
    let mut acc = [E::zero(); L];
    let mut it = row.chunks_exact_mut(L);
    for c in &mut it {
        for i in 0..L {
            c[i] = (c[i] - m).exp_fast();
            acc[i] += c[i];
        }
    }
    let mut s = E::zero();
    for v in it.into_remainder() {
        *v = (*v - m).exp_fast();
        s += *v;
    }
    for a in acc {
        s += a;
    }
    let inv = E::one() / s;
    row.iter_mut().for_each(|v| *v = *v * inv);
}

/// `dp <- p * (dp - sum(p * dp))` row by row (`nk` per row): the softmax backward, in place.
#[inline(always)]
fn softmax_grad_rows<E: CpuFloat>(p: &[E], dp: &mut [E], nk: usize) {
    for (p, dp) in p.chunks(nk).zip(dp.chunks_mut(nk)) {
        let mut acc = [E::zero(); L];
        let (mut pi, mut di) = (p.chunks_exact(L), dp.chunks_exact(L));
        for (a, b) in (&mut pi).zip(&mut di) {
            for i in 0..L {
                acc[i] += a[i] * b[i];
            }
        }
        let mut s = E::zero();
        for (&a, &b) in pi.remainder().iter().zip(di.remainder()) {
            s += a * b;
        }
        for a in acc {
            s += a;
        }
        for (d, &a) in dp.iter_mut().zip(p) {
            *d = a * (*d - s);
        }
    }
}
