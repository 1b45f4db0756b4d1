//! CPU backend: contiguous row-major tensors in `Arc` buffers (copy-on-write), an AVX-512 f32 GEMM
//! (`sgemm`; faer for f64 and on CPUs without AVX-512), rayon
//! parallelism for large elementwise ops and reductions, fused softmax, layer norm and attention
//! (DESIGN.md section 4).

mod alloc;
mod attention;
pub mod avx512_gate;
mod backend;
mod element;
mod elementwise;
mod fused;
mod index;
mod layout;
mod local_attention;
mod matmul;
mod optim;
mod reduce;
mod sgemm;
pub mod simd;
mod sort;
mod strided;
mod team;
mod tensor;

pub use attention::{take_last_attention_blocks, AttentionBlocks};
pub use backend::{CpuBackend, CpuDevice};
pub use element::CpuFloat;
pub use tensor::CpuTensor;

/// `Autodiff<CpuBackend<E>>`: the CPU backend with gradients.
pub type CpuAutodiff<E = f32> = ptr_core::autodiff::Autodiff<CpuBackend<E>>;
