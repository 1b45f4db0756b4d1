//! ptr-core: the framework (backend trait, tensors, autodiff, modules, optimisers, records). No
//! domain code. See `API.md` beside this crate for a tour.

pub mod autodiff;
pub mod backend;
pub mod composite;
pub mod composite_local;
pub mod element;
pub mod nn;
pub mod ops;
pub mod optim;
pub mod record;
pub mod shape;
pub mod tensor;
pub mod testing;

/// The names most code needs: `use ptr_core::prelude::*`.
pub mod prelude {
    pub use crate::autodiff::{no_grad, Autodiff, AutodiffBackend, Gradients, NodeId};
    pub use crate::backend::{AttnMask, Backend};
    pub use crate::element::FloatElement;
    pub use crate::nn::{
        AutodiffModule, Buffer, Mode, Module, Param, ParamVisitor, ParamVisitorMut,
    };
    pub use crate::ops::{BinaryOp, BoolBinaryOp, CmpOp, IntBinaryOp, ScalarOp, UnaryOp};
    pub use crate::optim::{clip_grad_norm, AdamW, AdamWConfig, LrSchedule};
    pub use crate::record::{KeyMap, LoadOptions, RecordError};
    pub use crate::tensor::{attention, knn, layer_norm, BoolTensor, IntTensor, Mask, Tensor};
}
