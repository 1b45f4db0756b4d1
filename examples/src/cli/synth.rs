//! `ptr synth --out DIR --scenarios N --seed S [--shard-size K] [--stats]`: writes synthetic WOMD
//! TFRecord shards `DIR/synth-00000-of-0000M.tfrecord` (same seed, byte-identical output); with
//! `--stats`, also prints the realism statistics of what it wrote (see `ptr synth-stats`).

use std::error::Error;
use std::path::PathBuf;

use ptr_models::scenario::synth::{synth_stats, write_dataset, SynthConfig};
use ptr_models::scenario::DatasetReader;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of scenarios.
    #[arg(long, default_value_t = 64)]
    pub scenarios: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scenarios per shard.
    #[arg(long, default_value_t = 64)]
    pub shard_size: usize,
    /// Traffic density factor (1.0: about one vehicle per 35 m of lane).
    #[arg(long, default_value_t = 1.0)]
    pub density: f64,
    /// Print statistics of the written scenarios as JSON.
    #[arg(long)]
    pub stats: bool,
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    let mut cfg = SynthConfig::default();
    cfg.traffic.density = args.density;
    let t = std::time::Instant::now();
    let paths = write_dataset(&args.out, &cfg, args.scenarios, args.seed, args.shard_size)?;
    eprintln!(
        "wrote {} scenarios in {} shard(s) to {} in {:.2} s",
        args.scenarios,
        paths.len(),
        args.out.display(),
        t.elapsed().as_secs_f64()
    );
    if args.stats {
        let scenarios = DatasetReader::from_files(paths).collect::<Result<Vec<_>, _>>()?;
        println!(
            "{}",
            serde_json::to_string_pretty(&synth_stats(&scenarios))?
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synth_writes_named_shards_that_read_back() {
        let tmp = tempfile::tempdir().expect("temporary directory");
        let out = tmp.path().join("shards");
        run(Args {
            out: out.clone(),
            scenarios: 3,
            seed: 5,
            shard_size: 2,
            density: 1.0,
            stats: true,
        })
        .unwrap();
        let mut names: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [
                "synth-00000-of-00002.tfrecord",
                "synth-00001-of-00002.tfrecord"
            ]
        );
        let pattern = format!("{}/synth-*.tfrecord", out.display());
        assert_eq!(
            DatasetReader::open(&pattern)
                .unwrap()
                .filter(|s| s.is_ok())
                .count(),
            3
        );
        crate::cli::synth_stats::run(crate::cli::synth_stats::Args {
            pattern,
            skip_bad: false,
        })
        .unwrap();
    }
}
