//! The `ptr` command-line tool: one binary, one subcommand per job (inspect, synth, evaluate, ...).

fn main() {
    eprintln!("ptr: no subcommands yet");
    std::process::exit(2);
}
