//! WGSL kernels, one file per family, each a Rust function that builds the WGSL source (cached by
//! kernel key) and launches it on GPU tensors.

pub(crate) mod elementwise;
pub(crate) mod fused;
pub(crate) mod index;
pub(crate) mod layout;
pub(crate) mod matmul;
pub(crate) mod reduce;

/// WGSL helpers prepended to every kernel.
pub(crate) const PRELUDE: &str = include_str!("prelude.wgsl");

/// Words of a `usize` list (shapes, strides) for an info buffer.
#[track_caller]
pub(crate) fn words(xs: &[usize]) -> impl Iterator<Item = u32> + '_ {
    xs.iter().map(|&x| {
        u32::try_from(x).unwrap_or_else(|_| panic!("ptr-backend-wgpu: {x} exceeds u32 indexing"))
    })
}
