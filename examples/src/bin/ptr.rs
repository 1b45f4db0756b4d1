//! The `ptr` command-line tool: one binary, one subcommand per job (inspect, synth, evaluate, ...).
//!
//! Each subcommand is a module of `ptr_examples::cli` with `pub struct Args` (clap) and
//! `pub fn run(args: Args) -> Result<(), Box<dyn Error>>`. To add one, write the module and add one
//! line to the `subcommands!` list below (`VariantName => module_name, "help text";`).

use clap::{Parser, Subcommand};
use ptr_examples::cli;

macro_rules! subcommands {
    ($($variant:ident => $module:ident, $about:literal;)*) => {
        #[derive(Subcommand)]
        enum Command {
            $(#[command(about = $about)] $variant(cli::$module::Args),)*
        }

        fn dispatch(cmd: Command) -> Result<(), Box<dyn std::error::Error>> {
            match cmd {
                $(Command::$variant(a) => cli::$module::run(a),)*
            }
        }
    };
}

subcommands! {
    Inspect => inspect, "Print a JSON summary of each Scenario in WOMD TFRecord files";
    Synth => synth, "Write synthetic WOMD TFRecord shards";
    SynthStats => synth_stats, "Print realism statistics (JSON) of Scenario shards matching a glob";
    Evaluate => evaluate, "WOMD motion metrics of a submission or a baseline (JSON)";
    Cluster => cluster, "Intention points by k-means over GT endpoints, per type and vehicle command";
    Info => info, "Facts about a model config (JSON), e.g. its parameter count";
    Features => features, "MTR inputs of a scenario as the official MTR's input.* tensors";
    Forward => forward, "Eval-mode forward of a model on input tensors, outputs under the official names";
    ImportMtr => import_mtr, "Turn an official MTR state_dict (safetensors) into a ptr-rs checkpoint directory";
    Visualize => visualize, "Draw a scenario (PNG or SVG) with map, agents and reachable lanes";
}

#[derive(Parser)]
#[command(
    name = "ptr",
    version,
    about = "ptr-rs: motion prediction and planning tools"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    cli::exit_status("ptr", dispatch(cli.command))
}
