//! wgpu backend: WGSL compute kernels (filled in by the GPU issue).
