//! Records: module parameters, buffers and optimiser state as safetensors keyed by parameter path
//! (atomic writes), key-mapping hooks for foreign (PyTorch) state dicts, load reports, and JSON
//! configs beside the weights (DESIGN.md section 3).

pub mod config;
pub mod error;
pub mod host;
pub mod keymap;
mod layout;
pub mod module_io;

pub use config::{
    config_path, load_config, load_with_config, parse_config, save_config, save_with_config,
};
pub use error::{LoadReport, RecordError};
pub use host::{
    read_safetensors, write_atomic, write_safetensors, HostData, HostTensor, TensorFile,
};
pub use keymap::{KeyMap, KeyRule};
pub use module_io::{
    check_finite, check_tensors, load_module, load_tensors, module_to_tensors, save_module,
    LoadOptions,
};
