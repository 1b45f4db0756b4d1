//! The GPU tensor: a contiguous row-major pooled buffer of 32-bit words and a shape. Float tensors
//! hold f32, int tensors i32 (see the crate docs for the range limit), bool tensors u32 0/1, so every
//! layout kernel is dtype-agnostic and works on raw words.

use crate::context::{ctx, Ctx};
use crate::pool::PooledBuffer;
use std::sync::Arc;

/// Element kind of a [`GpuTensor`] (for debug output and assertions).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DType {
    F32,
    I32,
    Bool,
}

/// A contiguous tensor on the GPU. Cloning shares the buffer (tensors are immutable).
#[derive(Clone, Debug)]
pub struct GpuTensor {
    pub(crate) buf: Arc<PooledBuffer>,
    pub(crate) shape: Vec<usize>,
    pub(crate) dtype: DType,
}

impl GpuTensor {
    /// Number of elements.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    /// Shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Element kind.
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    pub(crate) fn buf(&self) -> &Arc<PooledBuffer> {
        &self.buf
    }

    /// An uninitialised tensor of `shape`.
    pub(crate) fn empty(c: &Arc<Ctx>, shape: &[usize], dtype: DType) -> GpuTensor {
        let n: usize = shape.iter().product();
        GpuTensor {
            buf: c.alloc((n * 4) as u64),
            shape: shape.to_vec(),
            dtype,
        }
    }

    /// A tensor from raw words.
    #[track_caller]
    pub(crate) fn from_words(words: &[u32], shape: &[usize], dtype: DType) -> GpuTensor {
        let n: usize = shape.iter().product();
        assert_eq!(
            words.len(),
            n,
            "from_vec: {} values for shape {shape:?}",
            words.len()
        );
        GpuTensor {
            buf: ctx().upload(words),
            shape: shape.to_vec(),
            dtype,
        }
    }

    /// Raw words read back (blocks until the GPU is done).
    pub(crate) fn words(&self) -> Vec<u32> {
        ctx().read(&self.buf, self.numel())
    }

    /// The same buffer viewed with another shape of equal size.
    #[track_caller]
    pub(crate) fn reshaped(self, shape: &[usize]) -> GpuTensor {
        let n: usize = shape.iter().product();
        assert_eq!(
            n,
            self.numel(),
            "reshape: {:?} -> {shape:?} changes the number of elements",
            self.shape
        );
        GpuTensor {
            shape: shape.to_vec(),
            ..self
        }
    }

    /// The same buffer reinterpreted as another dtype (bool 0/1 words are valid i32 0/1).
    pub(crate) fn retyped(self, dtype: DType) -> GpuTensor {
        GpuTensor { dtype, ..self }
    }
}

/// Row-major strides of `shape`.
pub(crate) fn strides(shape: &[usize]) -> Vec<usize> {
    let mut s = vec![1; shape.len()];
    for d in (0..shape.len().saturating_sub(1)).rev() {
        s[d] = s[d + 1] * shape[d + 1];
    }
    s
}

/// Strides of `shape` broadcast to `out` (same rank): 0 where `shape` has size 1 and `out` not.
#[track_caller]
pub(crate) fn broadcast_strides(shape: &[usize], out: &[usize], op: &str) -> Vec<usize> {
    assert_eq!(
        shape.len(),
        out.len(),
        "{op}: rank of {shape:?} differs from {out:?}"
    );
    let st = strides(shape);
    shape
        .iter()
        .zip(out)
        .zip(st)
        .map(|((&s, &o), st)| {
            if s == o {
                st
            } else if s == 1 {
                0
            } else {
                panic!("{op}: shape {shape:?} does not broadcast to {out:?}")
            }
        })
        .collect()
}

/// NumPy broadcast of equal-rank shapes.
#[track_caller]
pub(crate) fn broadcast_shape(shapes: &[&[usize]], op: &str) -> Vec<usize> {
    let r = shapes[0].len();
    let mut out = vec![1usize; r];
    for s in shapes {
        assert_eq!(s.len(), r, "{op}: ranks differ in {shapes:?}");
        for d in 0..r {
            if s[d] != 1 {
                if out[d] != 1 && out[d] != s[d] {
                    panic!("{op}: shapes {shapes:?} do not broadcast");
                }
                out[d] = s[d];
            }
        }
    }
    // A size-0 dim wins over 1.
    for s in shapes {
        for d in 0..r {
            if s[d] == 0 {
                out[d] = 0;
            }
        }
    }
    out
}
