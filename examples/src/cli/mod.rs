//! Subcommands of the `ptr` binary (see `src/bin/ptr.rs`): one module per subcommand, each with
//! `pub struct Args` (clap) and `pub fn run(Args) -> Result<(), Box<dyn Error>>`; and `train_args`,
//! the flags the training examples share.

pub mod cluster;
pub mod evaluate;
pub mod features;
pub mod forward;
pub mod forward_gameformer;
pub mod import_mtr;
pub mod info;
pub mod inspect;
pub mod synth;
pub mod synth_stats;
pub mod train_args;
pub mod train_run;
pub mod visualize;
