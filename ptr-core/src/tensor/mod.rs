//! Tensor types over a backend: `Tensor<B, D>` (float), `IntTensor<B, D>` (i64) and
//! `BoolTensor<B, D>`, with const rank `D` and dynamic shape. Every op checks shapes once, panicking
//! with `#[track_caller]` messages that name the op, the shapes and the dim (DESIGN.md section 3).

mod arith;
mod bool_tensor;
pub(crate) mod check;
mod float_activation;
mod float_basic;
mod float_index;
mod float_layout;
mod functional;
mod int_tensor;

pub use functional::{attention, knn, layer_norm, Mask};

use crate::backend::Backend;
use std::marker::PhantomData;

/// A float tensor of rank `D` on backend `B`.
pub struct Tensor<B: Backend, const D: usize> {
    pub(crate) prim: B::FloatPrim,
    _rank: PhantomData<[(); D]>,
}

/// An i64 tensor of rank `D` on backend `B`.
pub struct IntTensor<B: Backend, const D: usize> {
    pub(crate) prim: B::IntPrim,
    _rank: PhantomData<[(); D]>,
}

/// A bool tensor of rank `D` on backend `B`.
pub struct BoolTensor<B: Backend, const D: usize> {
    pub(crate) prim: B::BoolPrim,
    _rank: PhantomData<[(); D]>,
}

macro_rules! tensor_common {
    ($name:ident, $prim:ident, $shape_fn:ident) => {
        impl<B: Backend, const D: usize> Clone for $name<B, D> {
            fn clone(&self) -> Self {
                Self::from_primitive(self.prim.clone())
            }
        }

        impl<B: Backend, const D: usize> std::fmt::Debug for $name<B, D> {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{}{:?}", stringify!($name), self.dims())
            }
        }

        impl<B: Backend, const D: usize> $name<B, D> {
            /// Wraps a backend primitive; panics when its rank is not `D`.
            #[track_caller]
            pub fn from_primitive(prim: B::$prim) -> Self {
                let s = B::$shape_fn(&prim);
                assert!(
                    s.len() == D,
                    "{}::from_primitive: primitive of shape {:?} has rank {}, expected {}",
                    stringify!($name),
                    s,
                    s.len(),
                    D
                );
                Self {
                    prim,
                    _rank: PhantomData,
                }
            }

            /// The backend primitive.
            pub fn into_primitive(self) -> B::$prim {
                self.prim
            }

            /// A reference to the backend primitive.
            pub fn primitive(&self) -> &B::$prim {
                &self.prim
            }

            /// The shape as a fixed array.
            pub fn dims(&self) -> [usize; D] {
                let s = B::$shape_fn(&self.prim);
                let mut out = [0usize; D];
                out.copy_from_slice(&s);
                out
            }

            /// The shape as a vector.
            pub fn shape(&self) -> Vec<usize> {
                B::$shape_fn(&self.prim)
            }

            /// Number of elements.
            pub fn numel(&self) -> usize {
                self.dims().iter().product()
            }
        }
    };
}

tensor_common!(Tensor, FloatPrim, float_shape);
tensor_common!(IntTensor, IntPrim, int_shape);
tensor_common!(BoolTensor, BoolPrim, bool_shape);

/// Wraps without a rank check (internal: callers guarantee the rank).
pub(crate) fn wrap<B: Backend, const D: usize>(prim: B::FloatPrim) -> Tensor<B, D> {
    Tensor {
        prim,
        _rank: PhantomData,
    }
}
pub(crate) fn wrap_int<B: Backend, const D: usize>(prim: B::IntPrim) -> IntTensor<B, D> {
    IntTensor {
        prim,
        _rank: PhantomData,
    }
}
pub(crate) fn wrap_bool<B: Backend, const D: usize>(prim: B::BoolPrim) -> BoolTensor<B, D> {
    BoolTensor {
        prim,
        _rank: PhantomData,
    }
}
