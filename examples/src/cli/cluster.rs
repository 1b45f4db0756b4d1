//! `ptr cluster --scenarios GLOB --out FILE.json [--k 64] [--seed 0]`: intention points by k-means over
//! the ground-truth endpoints (agent frame) of every center agent in the scenarios, per agent type (MTR)
//! and per vehicle command (PTR); see `ptr_models::features::intention_points`.

use std::error::Error;
use std::path::PathBuf;

use ptr_models::features::commands::CommandConfig;
use ptr_models::features::intention_points::EndpointCollector;
use ptr_models::features::mtr_sample::{build_mtr_sample, MtrFeatureConfig};
use ptr_models::features::FeatureError;
use ptr_models::scenario::DatasetReader;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Glob of WOMD Scenario TFRecord files (quote it).
    #[arg(long)]
    pub scenarios: String,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..))]
    pub k: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Skip bad records instead of failing.
    #[arg(long)]
    pub skip_bad: bool,
}

pub fn run(a: Args) -> Result<(), Box<dyn Error>> {
    let reader = DatasetReader::open(&a.scenarios)?.skip_bad(a.skip_bad);
    let cfg = MtrFeatureConfig::default();
    let cc = CommandConfig::default();
    let mut col = EndpointCollector::default();
    let (mut n, mut skipped) = (0usize, 0usize);
    for s in reader {
        let s = s?;
        match build_mtr_sample(&s, &cfg) {
            Ok(sample) => col.add_sample(&s, &sample, &cc),
            Err(FeatureError::NoCenterAgent { .. }) => {}
            Err(e) if a.skip_bad => {
                eprintln!("skipping: {e}");
                skipped += 1;
                continue;
            }
            Err(e) => return Err(e.into()),
        }
        n += 1;
    }
    let ip = col.cluster(a.k as usize, a.seed);
    for (name, pts) in col.per_type.iter().chain(&col.per_vehicle_command) {
        eprintln!("{name}: {} endpoints", pts.len());
    }
    ip.save(&a.out)?;
    eprintln!("{n} scenarios ({skipped} skipped) -> {}", a.out.display());
    Ok(())
}
