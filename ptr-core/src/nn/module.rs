//! The Module trait: a visitor over named parameters and buffers (paths like
//! `encoder.layers.3.self_attn.in_proj_weight`), train/eval mode, parameter counts and device
//! moves (DESIGN.md section 3). Modules are plain structs; `impl_module!` implements the trait from
//! a list of fields, and leaf layers implement it by hand.

use super::param::{Buffer, Param};
use crate::backend::Backend;
use crate::tensor::Tensor;

/// Joins a module path and a child name (`""` + `"weight"` = `"weight"`).
pub fn join_path(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else if name.is_empty() {
        prefix.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

/// Read-only visitor over a module's leaves.
pub trait ParamVisitor<B: Backend> {
    /// A trainable parameter at its full path.
    fn param<const D: usize>(&mut self, path: &str, param: &Param<B, D>);
    /// A non-trainable persistent tensor (BatchNorm running statistics) at its full path.
    fn buffer<const D: usize>(&mut self, _path: &str, _buffer: &Buffer<B, D>) {}
}

/// Mutable visitor over a module's leaves (optimiser updates, loading, mode changes).
pub trait ParamVisitorMut<B: Backend> {
    fn param<const D: usize>(&mut self, path: &str, param: &mut Param<B, D>);
    fn buffer<const D: usize>(&mut self, _path: &str, _buffer: &mut Buffer<B, D>) {}
    /// A train/eval flag (Dropout, BatchNorm).
    fn mode(&mut self, _path: &str, _mode: &mut Mode) {}
    /// A dropout layer (its RNG; by default only its mode is visited).
    fn dropout(&mut self, path: &str, dropout: &mut super::Dropout) {
        self.mode(path, &mut dropout.mode);
    }
}

/// Re-seeds every dropout layer of `module` from `rng`, in the module's visiting order (so the
/// same module and seed give the same masks: what exact resume needs). Modules need no
/// hand-kept list of their dropouts.
pub fn reseed_dropouts<B: Backend, M: Module<B>>(module: &mut M, rng: &mut rand::rngs::StdRng) {
    struct Reseed<'a>(&'a mut rand::rngs::StdRng);
    impl<B: Backend> ParamVisitorMut<B> for Reseed<'_> {
        fn param<const D: usize>(&mut self, _: &str, _: &mut Param<B, D>) {}
        fn dropout(&mut self, _: &str, d: &mut super::Dropout) {
            d.reseed(self.0);
        }
    }
    module.visit_mut("", &mut Reseed(rng));
}

/// Train/eval flag of a layer whose behaviour depends on it. New layers start in training mode,
/// as in PyTorch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mode {
    training: bool,
}

impl Default for Mode {
    fn default() -> Self {
        Mode { training: true }
    }
}

impl Mode {
    pub fn is_training(&self) -> bool {
        self.training
    }
    pub fn set_training(&mut self, training: bool) {
        self.training = training;
    }
}

/// Something made of parameters. `prefix` is this module's own path (`""` at the root).
pub trait Module<B: Backend>: Sized {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V);
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V);

    /// Total number of trainable scalars (buffers excluded).
    fn num_params(&self) -> usize {
        struct Count(usize);
        impl<B: Backend> ParamVisitor<B> for Count {
            fn param<const D: usize>(&mut self, _: &str, p: &Param<B, D>) {
                self.0 += p.val().numel();
            }
        }
        let mut c = Count(0);
        self.visit("", &mut c);
        c.0
    }

    /// Paths and shapes of every parameter, in visiting order.
    fn param_shapes(&self) -> Vec<(String, Vec<usize>)> {
        struct Shapes(Vec<(String, Vec<usize>)>);
        impl<B: Backend> ParamVisitor<B> for Shapes {
            fn param<const D: usize>(&mut self, path: &str, p: &Param<B, D>) {
                self.0.push((path.to_string(), p.val().shape()));
            }
        }
        let mut s = Shapes(Vec::new());
        self.visit("", &mut s);
        s.0
    }

    /// Paths of every buffer, in visiting order.
    fn buffer_paths(&self) -> Vec<String> {
        struct Paths(Vec<String>);
        impl<B: Backend> ParamVisitor<B> for Paths {
            fn param<const D: usize>(&mut self, _: &str, _: &Param<B, D>) {}
            fn buffer<const D: usize>(&mut self, path: &str, _: &Buffer<B, D>) {
                self.0.push(path.to_string());
            }
        }
        let mut s = Paths(Vec::new());
        self.visit("", &mut s);
        s.0
    }

    /// Sets every layer's train/eval flag.
    fn set_training(&mut self, training: bool) {
        struct SetMode(bool);
        impl<B: Backend> ParamVisitorMut<B> for SetMode {
            fn param<const D: usize>(&mut self, _: &str, _: &mut Param<B, D>) {}
            fn mode(&mut self, _: &str, m: &mut Mode) {
                m.set_training(self.0);
            }
        }
        self.visit_mut("", &mut SetMode(training));
    }

    /// Training mode (dropout on, batch statistics); returns the module.
    fn train(mut self) -> Self {
        self.set_training(true);
        self
    }

    /// Evaluation mode (dropout off, running statistics); returns the module.
    fn eval(mut self) -> Self {
        self.set_training(false);
        self
    }

    /// Copies every parameter and buffer to `device` (through the host). On an autodiff backend the
    /// moved parameters are fresh leaves: call `require_grad` again before training.
    fn to_device(&mut self, device: &B::Device) {
        struct Move<'a, B: Backend>(&'a B::Device);
        impl<B: Backend> ParamVisitorMut<B> for Move<'_, B> {
            fn param<const D: usize>(&mut self, _: &str, p: &mut Param<B, D>) {
                let t = p.val();
                p.set(Tensor::from_primitive(B::float_from_vec(
                    t.to_vec(),
                    &t.dims(),
                    self.0,
                )));
            }
            fn buffer<const D: usize>(&mut self, _: &str, b: &mut Buffer<B, D>) {
                let t = b.get();
                b.set(Tensor::from_primitive(B::float_from_vec(
                    t.to_vec(),
                    &t.dims(),
                    self.0,
                )));
            }
        }
        self.visit_mut("", &mut Move::<B>(device));
    }
}

impl<B: Backend, const D: usize> Module<B> for Param<B, D> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        v.param(prefix, self);
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        v.param(prefix, self);
    }
}

impl<B: Backend, const D: usize> Module<B> for Buffer<B, D> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        v.buffer(prefix, self);
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        v.buffer(prefix, self);
    }
}

impl<B: Backend> Module<B> for Mode {
    fn visit<V: ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        v.mode(prefix, self);
    }
}

impl<B: Backend, M: Module<B>> Module<B> for Option<M> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        if let Some(m) = self {
            m.visit(prefix, v);
        }
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        if let Some(m) = self {
            m.visit_mut(prefix, v);
        }
    }
}

/// A list of modules: children are named by their index (`layers.0`, `layers.1`, ...), as in a
/// PyTorch `ModuleList`.
impl<B: Backend, M: Module<B>> Module<B> for Vec<M> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        for (i, m) in self.iter().enumerate() {
            m.visit(&join_path(prefix, &i.to_string()), v);
        }
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        for (i, m) in self.iter_mut().enumerate() {
            m.visit_mut(&join_path(prefix, &i.to_string()), v);
        }
    }
}

/// Implements [`Module`] for a struct generic over `B: Backend` from the list of its module
/// fields (fields not listed, like configs, are not visited). A field may be given another path
/// name with `field => "name"`.
///
/// ```ignore
/// pub struct Block<B: Backend> { attn: MultiHeadAttention<B>, ffn: Mlp<B>, norm: LayerNorm<B>, d: usize }
/// ptr_core::impl_module!(Block { attn, ffn => "mlp", norm });
/// ```
#[macro_export]
macro_rules! impl_module {
    ($name:ident { $($field:ident $(=> $path:literal)?),* $(,)? }) => {
        impl<B: $crate::backend::Backend> $crate::nn::Module<B> for $name<B> {
            fn visit<V: $crate::nn::ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
                $(
                    $crate::nn::Module::<B>::visit(
                        &self.$field,
                        &$crate::nn::join_path(prefix, $crate::impl_module!(@name $field $($path)?)),
                        v,
                    );
                )*
            }
            fn visit_mut<V: $crate::nn::ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
                $(
                    $crate::nn::Module::<B>::visit_mut(
                        &mut self.$field,
                        &$crate::nn::join_path(prefix, $crate::impl_module!(@name $field $($path)?)),
                        v,
                    );
                )*
            }
        }
    };
    (@name $field:ident $path:literal) => { $path };
    (@name $field:ident) => { stringify!($field) };
}
