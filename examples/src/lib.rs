//! Examples and the `ptr` command-line tool.

pub mod ablation_runs;
pub mod bench_data;
pub mod bench_features;
pub mod bench_gameformer;
pub mod bench_model;
pub mod bench_planning;
pub mod cli;
