//! `ptr_models::fuzzing::scenario` on every input (see that module for what must hold).
#![no_main]

extern crate ptr_fuzz;

libfuzzer_sys::fuzz_target!(|data: &[u8]| ptr_models::fuzzing::scenario(data));
