//! CPU backend: row-major tensors, faer matmul, rayon parallelism.
