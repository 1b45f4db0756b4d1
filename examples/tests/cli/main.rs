//! The `ptr` binary and the README's main job (`train_mtr`) run as a user runs them: exit status,
//! output schema and one value per command checked against an expectation computed here. One test
//! binary for all of them (each binary links the whole model stack once).

mod ablate;
mod bad_input;
mod cluster;
mod crash_safety;
mod gameformer_features;
mod gameformer_forward;
mod info;
mod inspect;
mod mtr_official;
mod support;
mod synth_stats;
mod train_mtr;
mod train_ptr;
