//! A minimal dense, row-major `f32` array with a shape: the exchange format between feature code and models.
//!
//! Feature code stays free of any tensor library; models convert an `Array` to a backend tensor with
//! `(data, shape)`. Masks are stored as `1.0` / `0.0` like the reference fixtures do.

use serde::{Deserialize, Serialize};

/// Row-major `f32` data with its shape. `data.len() == shape.iter().product()` always holds.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Array {
    pub data: Vec<f32>,
    pub shape: Vec<usize>,
}

impl Array {
    /// All zeros.
    pub fn zeros(shape: &[usize]) -> Self {
        Self {
            data: vec![0.0; shape.iter().product()],
            shape: shape.to_vec(),
        }
    }

    /// Wraps `data`; panics when its length does not match the shape (a programming error).
    #[track_caller]
    pub fn from_vec(data: Vec<f32>, shape: &[usize]) -> Self {
        let n: usize = shape.iter().product();
        assert_eq!(
            data.len(),
            n,
            "Array::from_vec: {} values for shape {:?}",
            data.len(),
            shape
        );
        Self {
            data,
            shape: shape.to_vec(),
        }
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Row-major strides of the shape.
    pub fn strides(&self) -> Vec<usize> {
        let mut s = vec![1; self.shape.len()];
        for i in (0..self.shape.len().saturating_sub(1)).rev() {
            s[i] = s[i + 1] * self.shape[i + 1];
        }
        s
    }

    /// Flat offset of a full index; panics on a wrong rank or an index out of range.
    #[track_caller]
    pub fn offset(&self, idx: &[usize]) -> usize {
        assert_eq!(
            idx.len(),
            self.shape.len(),
            "Array index {:?} for shape {:?}",
            idx,
            self.shape
        );
        let mut off = 0;
        for (d, (&i, &n)) in idx.iter().zip(&self.shape).enumerate() {
            assert!(
                i < n,
                "Array index {:?} out of range for shape {:?} (dim {d})",
                idx,
                self.shape
            );
            off = off * n + i;
        }
        off
    }

    #[track_caller]
    pub fn get(&self, idx: &[usize]) -> f32 {
        self.data[self.offset(idx)]
    }

    #[track_caller]
    pub fn set(&mut self, idx: &[usize], v: f32) {
        let o = self.offset(idx);
        self.data[o] = v;
    }

    /// The contiguous trailing block at a leading index prefix (e.g. one agent's `[11, 29]` history).
    #[track_caller]
    pub fn slice(&self, prefix: &[usize]) -> &[f32] {
        let (start, len) = self.block(prefix);
        &self.data[start..start + len]
    }

    #[track_caller]
    pub fn slice_mut(&mut self, prefix: &[usize]) -> &mut [f32] {
        let (start, len) = self.block(prefix);
        &mut self.data[start..start + len]
    }

    #[track_caller]
    fn block(&self, prefix: &[usize]) -> (usize, usize) {
        assert!(
            prefix.len() <= self.shape.len(),
            "Array prefix {:?} for shape {:?}",
            prefix,
            self.shape
        );
        let len: usize = self.shape[prefix.len()..].iter().product();
        let mut start = 0;
        for (d, &i) in prefix.iter().enumerate() {
            assert!(
                i < self.shape[d],
                "Array prefix {:?} out of range for shape {:?}",
                prefix,
                self.shape
            );
            start = start * self.shape[d] + i;
        }
        (start * len, len)
    }

    /// True when every value is finite.
    pub fn all_finite(&self) -> bool {
        self.data.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_and_slices_are_row_major() {
        let mut a = Array::zeros(&[2, 3, 4]);
        a.set(&[1, 2, 3], 7.0);
        assert_eq!(a.offset(&[1, 2, 3]), 23);
        assert_eq!(a.strides(), vec![12, 4, 1]);
        assert_eq!(a.slice(&[1, 2]), &[0.0, 0.0, 0.0, 7.0]);
        assert_eq!(a.slice(&[1]).len(), 12);
    }

    #[test]
    #[should_panic(expected = "out of range")]
    fn out_of_range_panics() {
        Array::zeros(&[2, 2]).get(&[2, 0]);
    }
}
