//! `CpuTensor<T>`: contiguous row-major data in an `Arc` buffer with copy-on-write. Ops that own
//! the only reference to an input reuse its buffer instead of allocating (DESIGN.md section 4).

use std::sync::Arc;

/// A contiguous row-major tensor of `T` on the CPU.
#[derive(Clone)]
pub struct CpuTensor<T> {
    pub(crate) data: Arc<Vec<T>>,
    pub(crate) shape: Vec<usize>,
}

impl<T: std::fmt::Debug> std::fmt::Debug for CpuTensor<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CpuTensor{:?}", self.shape)?;
        if self.data.len() <= 8 {
            write!(f, " {:?}", self.data)?;
        }
        Ok(())
    }
}

impl<T: Copy> CpuTensor<T> {
    #[track_caller]
    pub fn new(data: Vec<T>, shape: Vec<usize>) -> Self {
        crate::alloc::tune_once();
        let n: usize = shape.iter().product();
        assert_eq!(
            data.len(),
            n,
            "CpuTensor::new: {} values for shape {shape:?}",
            data.len()
        );
        CpuTensor {
            data: Arc::new(data),
            shape,
        }
    }

    /// The data as a slice.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    pub fn numel(&self) -> usize {
        self.data.len()
    }

    /// The buffer, without a copy when this is the only reference.
    pub fn into_vec(self) -> Vec<T> {
        Arc::try_unwrap(self.data).unwrap_or_else(|a| (*a).clone())
    }

    /// Mutable access when this is the only reference, `None` otherwise.
    pub fn try_mut(&mut self) -> Option<&mut [T]> {
        Arc::get_mut(&mut self.data).map(|v| v.as_mut_slice())
    }

    /// Same data, new shape (same element count).
    pub fn with_shape(self, shape: Vec<usize>) -> Self {
        debug_assert_eq!(shape.iter().product::<usize>(), self.data.len());
        CpuTensor {
            data: self.data,
            shape,
        }
    }
}
