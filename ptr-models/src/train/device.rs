//! The device a module's parameters live on, so that code building tensors for a model (a batch's
//! inputs, a probe) puts them beside its weights instead of on the backend's default device.

use ptr_core::prelude::*;

/// The device of `module`'s first parameter (the backend's default device when it has none).
pub fn module_device<B: Backend, M: Module<B>>(module: &M) -> B::Device {
    struct First<B: Backend>(Option<B::Device>);
    impl<B: Backend> ParamVisitor<B> for First<B> {
        fn param<const D: usize>(&mut self, _: &str, p: &Param<B, D>) {
            if self.0.is_none() {
                self.0 = Some(p.val().device());
            }
        }
    }
    let mut v = First(None);
    module.visit("", &mut v);
    v.0.unwrap_or_default()
}
