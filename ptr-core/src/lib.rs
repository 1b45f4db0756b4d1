//! ptr-core: the framework (backend trait, tensors, autodiff, modules, optimisers, records). No domain code.
