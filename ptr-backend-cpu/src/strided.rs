//! Strided iteration shared by the layout and broadcasting kernels: a contiguous output walked in
//! row segments while up to three inputs are read through arbitrary strides (0 for broadcast
//! dims). Adjacent dims that are contiguous for every operand are merged first, so the common cases
//! (same shape, bias rows, trailing broadcast) run as a few long unit-stride loops.

/// Output shape and, per operand, strides (in elements) and base offsets, after dim merging.
#[derive(Clone, Debug)]
pub struct Plan<const N: usize> {
    pub shape: Vec<usize>,
    pub strides: [Vec<usize>; N],
    pub base: [usize; N],
}

impl<const N: usize> Plan<N> {
    /// Builds a plan from the output shape and each operand's strides; merges and drops dims.
    pub fn new(shape: &[usize], strides: [Vec<usize>; N], base: [usize; N]) -> Self {
        let mut sh: Vec<usize> = Vec::new();
        let mut st: [Vec<usize>; N] = std::array::from_fn(|_| Vec::new());
        for d in 0..shape.len() {
            if shape[d] == 1 {
                continue;
            }
            if let Some(&last) = sh.last() {
                let mergeable = (0..N).all(|k| *st[k].last().unwrap() == strides[k][d] * shape[d]);
                if mergeable {
                    let n = sh.len() - 1;
                    sh[n] = last * shape[d];
                    for k in 0..N {
                        let m = st[k].len() - 1;
                        st[k][m] = strides[k][d];
                    }
                    continue;
                }
            }
            sh.push(shape[d]);
            for k in 0..N {
                st[k].push(strides[k][d]);
            }
        }
        if sh.is_empty() {
            sh.push(1);
            for s in st.iter_mut() {
                s.push(1);
            }
        }
        Plan {
            shape: sh,
            strides: st,
            base,
        }
    }

    /// Calls `f(out_offset, operand_offsets, len, operand_last_strides)` for each row segment of
    /// the flat output range `start..end`.
    #[inline(always)]
    pub fn segments(
        &self,
        start: usize,
        end: usize,
        mut f: impl FnMut(usize, [usize; N], usize, [usize; N]),
    ) {
        if start >= end {
            return;
        }
        let r = self.shape.len();
        let last = self.shape[r - 1];
        let mut idx = vec![0usize; r];
        let mut rem = start;
        for d in (0..r).rev() {
            idx[d] = rem % self.shape[d];
            rem /= self.shape[d];
        }
        let last_strides: [usize; N] = std::array::from_fn(|k| self.strides[k][r - 1]);
        let mut pos = start;
        while pos < end {
            let mut offs = self.base;
            for (d, &i) in idx.iter().enumerate() {
                for (k, o) in offs.iter_mut().enumerate() {
                    *o += i * self.strides[k][d];
                }
            }
            let len = (last - idx[r - 1]).min(end - pos);
            f(pos, offs, len, last_strides);
            pos += len;
            // Advance to the next row.
            idx[r - 1] = 0;
            let mut d = r - 1;
            loop {
                if d == 0 {
                    break;
                }
                d -= 1;
                idx[d] += 1;
                if idx[d] < self.shape[d] {
                    break;
                }
                idx[d] = 0;
            }
        }
    }
}

/// Strides of an operand of shape `from` broadcast to `to` (0 where broadcast). Same rank.
pub fn broadcast_strides(from: &[usize], to: &[usize]) -> Vec<usize> {
    let s = ptr_core::shape::strides(from);
    from.iter()
        .zip(to)
        .zip(s)
        .map(|((&f, &t), st)| if f == 1 && t != 1 { 0 } else { st })
        .collect()
}
