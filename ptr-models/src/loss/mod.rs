//! Training losses (DESIGN.md section 6): `mtr` has MTR's decoder and dense-future losses
//! (`reference/mtr.md` section 4). The elementwise building blocks (the hard-clamped Gaussian NLL,
//! cross-entropy, L1) are in `ptr_core::nn::loss`.

pub mod mtr;

pub use mtr::{dense_future_loss, mtr_loss, positive_modes, MtrLossOutput};
