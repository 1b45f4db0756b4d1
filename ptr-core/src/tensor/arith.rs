//! Arithmetic operators for float tensors: `a + b`, `&a * &b`, `x * 2.0`, `-x`. Owned operands are
//! moved into the backend, so a buffer with no other owner can be reused in place.

use super::{check, wrap, Tensor};
use crate::backend::Backend;
use crate::element::FloatElement;
use crate::ops::{BinaryOp, ScalarOp, UnaryOp};
use std::ops::{Add, Div, Mul, Neg, Sub};

#[track_caller]
fn bin<B: Backend, const D: usize>(a: Tensor<B, D>, b: Tensor<B, D>, op: BinaryOp) -> Tensor<B, D> {
    check::broadcast(op.name(), &a.shape(), &b.shape());
    wrap(B::float_binary(a.prim, b.prim, op))
}

fn sc<B: Backend, const D: usize>(a: Tensor<B, D>, s: f64, op: ScalarOp) -> Tensor<B, D> {
    wrap(B::float_scalar(a.prim, B::FloatElem::from_f64_lossy(s), op))
}

macro_rules! binary_operator {
    ($trait:ident, $method:ident, $op:expr, $sop:expr, $rsop:expr) => {
        impl<B: Backend, const D: usize> $trait<Tensor<B, D>> for Tensor<B, D> {
            type Output = Tensor<B, D>;
            #[track_caller]
            fn $method(self, rhs: Tensor<B, D>) -> Tensor<B, D> {
                bin(self, rhs, $op)
            }
        }
        impl<B: Backend, const D: usize> $trait<&Tensor<B, D>> for Tensor<B, D> {
            type Output = Tensor<B, D>;
            #[track_caller]
            fn $method(self, rhs: &Tensor<B, D>) -> Tensor<B, D> {
                bin(self, rhs.clone(), $op)
            }
        }
        impl<B: Backend, const D: usize> $trait<Tensor<B, D>> for &Tensor<B, D> {
            type Output = Tensor<B, D>;
            #[track_caller]
            fn $method(self, rhs: Tensor<B, D>) -> Tensor<B, D> {
                bin(self.clone(), rhs, $op)
            }
        }
        impl<B: Backend, const D: usize> $trait<&Tensor<B, D>> for &Tensor<B, D> {
            type Output = Tensor<B, D>;
            #[track_caller]
            fn $method(self, rhs: &Tensor<B, D>) -> Tensor<B, D> {
                bin(self.clone(), rhs.clone(), $op)
            }
        }
        impl<B: Backend, const D: usize> $trait<f64> for Tensor<B, D> {
            type Output = Tensor<B, D>;
            fn $method(self, rhs: f64) -> Tensor<B, D> {
                sc(self, rhs, $sop)
            }
        }
        impl<B: Backend, const D: usize> $trait<f64> for &Tensor<B, D> {
            type Output = Tensor<B, D>;
            fn $method(self, rhs: f64) -> Tensor<B, D> {
                sc(self.clone(), rhs, $sop)
            }
        }
        impl<B: Backend, const D: usize> $trait<Tensor<B, D>> for f64 {
            type Output = Tensor<B, D>;
            fn $method(self, rhs: Tensor<B, D>) -> Tensor<B, D> {
                sc(rhs, self, $rsop)
            }
        }
        impl<B: Backend, const D: usize> $trait<&Tensor<B, D>> for f64 {
            type Output = Tensor<B, D>;
            fn $method(self, rhs: &Tensor<B, D>) -> Tensor<B, D> {
                sc(rhs.clone(), self, $rsop)
            }
        }
    };
}

binary_operator!(Add, add, BinaryOp::Add, ScalarOp::Add, ScalarOp::Add);
binary_operator!(Sub, sub, BinaryOp::Sub, ScalarOp::Sub, ScalarOp::RSub);
binary_operator!(Mul, mul, BinaryOp::Mul, ScalarOp::Mul, ScalarOp::Mul);
binary_operator!(Div, div, BinaryOp::Div, ScalarOp::Div, ScalarOp::RDiv);

impl<B: Backend, const D: usize> Neg for Tensor<B, D> {
    type Output = Tensor<B, D>;
    fn neg(self) -> Tensor<B, D> {
        wrap(B::float_unary(self.prim, UnaryOp::Neg))
    }
}

impl<B: Backend, const D: usize> Neg for &Tensor<B, D> {
    type Output = Tensor<B, D>;
    fn neg(self) -> Tensor<B, D> {
        wrap(B::float_unary(self.prim.clone(), UnaryOp::Neg))
    }
}
