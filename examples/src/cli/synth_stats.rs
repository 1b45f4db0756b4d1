//! `ptr synth-stats GLOB`: realism statistics (JSON) over the Scenarios of TFRecord shards matching a
//! glob (synthetic or real): behaviour shares, speed and acceleration percentiles per type, agents and
//! tracks_to_predict per scene (see `ptr_models::scenario::synth::stats`).

use std::error::Error;

use ptr_models::scenario::synth::synth_stats;
use ptr_models::scenario::DatasetReader;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Glob of TFRecord files, e.g. 'data/synth-*.tfrecord' (quote it).
    pub pattern: String,
    /// Skip bad records instead of failing.
    #[arg(long)]
    pub skip_bad: bool,
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    let mut reader = DatasetReader::open(&args.pattern)?.skip_bad(args.skip_bad);
    let scenarios = reader.by_ref().collect::<Result<Vec<_>, _>>()?;
    let rep = reader.report();
    if rep.skipped > 0 {
        eprintln!("skipped {} bad record(s)", rep.skipped);
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&synth_stats(&scenarios))?
    );
    Ok(())
}
