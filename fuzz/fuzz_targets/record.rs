//! `ptr_models::fuzzing::record`: safetensors bytes parsed, loaded into a polyline encoder and
//! read as an AdamW state (see that module for what must hold).
#![no_main]

extern crate ptr_fuzz;

use std::sync::Mutex;

use ptr_backend_cpu::CpuAutodiff;
use ptr_core::nn::polyline::PolylineEncoder;

type B = CpuAutodiff<f32>;

static MODULE: Mutex<Option<PolylineEncoder<B>>> = Mutex::new(None);

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut guard = MODULE.lock().unwrap_or_else(|p| p.into_inner());
    let device = Default::default();
    let module = guard.get_or_insert_with(|| ptr_models::fuzzing::record_module::<B>(&device));
    ptr_models::fuzzing::record::<B, _>(data, module, &device);
});
