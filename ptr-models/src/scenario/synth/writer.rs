//! Writes synthetic datasets as WOMD TFRecord shards `DIR/synth-00000-of-0000M.tfrecord`, one shard
//! generated (in parallel) and written at a time. Output depends only on (config, n, seed, shard size).

use std::path::{Path, PathBuf};

use super::{generate, scenario_seed, SynthConfig};
use crate::scenario::error::ScenarioError;
use crate::scenario::reader::ScenarioWriter;

/// Writes `n` scenarios in shards of `shard_size`; returns the shard paths.
pub fn write_dataset(
    dir: &Path,
    cfg: &SynthConfig,
    n: usize,
    seed: u64,
    shard_size: usize,
) -> Result<Vec<PathBuf>, ScenarioError> {
    use rayon::prelude::*;
    std::fs::create_dir_all(dir).map_err(|source| ScenarioError::Write {
        path: dir.to_owned(),
        source,
    })?;
    let shard_size = shard_size.max(1);
    let shards = n.div_ceil(shard_size).max(1);
    let mut paths = Vec::with_capacity(shards);
    for k in 0..shards {
        let path = dir.join(format!("synth-{k:05}-of-{shards:05}.tfrecord"));
        let range = (k * shard_size)..((k + 1) * shard_size).min(n);
        let scenarios: Vec<_> = range
            .into_par_iter()
            .map(|i| generate(cfg, scenario_seed(seed, i)))
            .collect();
        let mut w = ScenarioWriter::create(&path)?;
        for s in &scenarios {
            w.write(s)?;
        }
        w.finish()?;
        paths.push(path);
    }
    Ok(paths)
}
