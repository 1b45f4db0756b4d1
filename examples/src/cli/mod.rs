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

/// The exit of a tool's `main`: on an error, one line `<tool>: <error>` on stderr (the error's
/// message, not its debug form) and exit status 1.
pub fn exit_status(
    tool: &str,
    result: Result<(), Box<dyn std::error::Error>>,
) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{tool}: {}", one_line(&e.to_string()));
            std::process::ExitCode::FAILURE
        }
    }
}

/// A message on one line (an error's text may hold line breaks, e.g. a nested report).
fn one_line(msg: &str) -> String {
    msg.split('\n')
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}
