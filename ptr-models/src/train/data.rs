//! The scenes of a training run: WOMD shards by glob (every scene decoded into memory: the loader
//! shuffles over the whole set, so use a glob of a few shards, not a whole split), or a synthetic
//! world written once under the run's directory and reused, and the held-out split (the last 10 %
//! of the training glob when no held-out glob is given). [`stream_run_data`] is the streaming
//! variant for datasets that do not fit in memory (`train::stream`): the training shards are only
//! listed, a bounded sample of them is read (intention points), and the held-out scenes are loaded.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::scenario::synth::{write_dataset, SynthConfig};
use crate::scenario::{DatasetReader, Scenario, ScenarioError};

#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A record of the glob could not be read (the error names file and record).
    #[error("{glob}: {source}")]
    Read { glob: String, source: ScenarioError },
    #[error(
        "{glob}: one shard cannot be split into streamed training and held-out scenes; give --val"
    )]
    SingleShard { glob: String },
    #[error("{glob}: no scenario could be read ({skipped} bad records skipped; first: {first})")]
    NoScenes {
        glob: String,
        skipped: u64,
        first: String,
    },
    #[error("synthetic scenes in {}: {source}", dir.display())]
    Synthetic { dir: PathBuf, source: ScenarioError },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Every scenario of the shards matching `glob`, in file order.
pub fn load_glob(glob: &str) -> Result<Vec<Scenario>, DataError> {
    let read = |source| DataError::Read {
        glob: glob.into(),
        source,
    };
    DatasetReader::open(glob)
        .map_err(read)?
        .collect::<Result<Vec<_>, _>>()
        .map_err(read)
}

/// Every good scenario of the shards matching `glob`, in file order: a corrupt record (or the rest
/// of a shard after a corrupt length) is skipped and counted, and a note says how many and why
/// (the first errors), so that one bad shard of many does not end a run.
pub fn load_glob_skipping(glob: &str, notes: &mut Vec<String>) -> Result<Vec<Scenario>, DataError> {
    let read = |source| DataError::Read {
        glob: glob.into(),
        source,
    };
    let mut reader = DatasetReader::open(glob).map_err(read)?.skip_bad(true);
    let scenes = reader
        .by_ref()
        .collect::<Result<Vec<_>, _>>()
        .map_err(read)?;
    let report = reader.report();
    if scenes.is_empty() {
        return Err(DataError::NoScenes {
            glob: glob.into(),
            skipped: report.skipped,
            first: report.errors.first().cloned().unwrap_or_default(),
        });
    }
    if report.skipped > 0 {
        let first: Vec<&str> = report.errors.iter().take(3).map(String::as_str).collect();
        notes.push(format!(
            "{glob}: {} bad records skipped ({} scenes read); first: {}",
            report.skipped,
            scenes.len(),
            first.join("; ")
        ));
    }
    Ok(scenes)
}

/// `n` synthetic scenes (world seed `seed`) in `dir`: the shards already there when they hold
/// exactly `n` scenes, else written anew. The second value says what happened (for the log).
pub fn synthetic(dir: &Path, n: usize, seed: u64) -> Result<(Vec<Scenario>, String), DataError> {
    let glob = format!("{}/*", dir.display());
    if dir.is_dir() {
        if let Ok(v) = load_glob(&glob) {
            if v.len() == n {
                return Ok((
                    v,
                    format!("reusing {n} synthetic scenes in {}", dir.display()),
                ));
            }
        }
        std::fs::remove_dir_all(dir).map_err(|source| DataError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let t = Instant::now();
    write_dataset(dir, &SynthConfig::default(), n, seed, 100).map_err(|source| {
        DataError::Synthetic {
            dir: dir.to_path_buf(),
            source,
        }
    })?;
    let note = format!(
        "generated {n} synthetic scenes in {} ({:.1} s)",
        dir.display(),
        t.elapsed().as_secs_f64()
    );
    Ok((load_glob(&glob)?, note))
}

/// Splits off the last 10 % of `scenes` (at least one, at most all) as held-out scenes.
pub fn split_held_out(scenes: &mut Vec<Scenario>) -> Vec<Scenario> {
    let k = (scenes.len() / 10).max(1).min(scenes.len());
    scenes.split_off(scenes.len() - k)
}

/// The training and held-out scenes of a run, and what was done to get them (log lines, the last
/// one the counts).
pub struct RunData {
    /// The training scenes; when streaming, only the first scenes of the training shards (a sample
    /// for the intention points).
    pub train: Vec<Scenario>,
    pub val: Vec<Scenario>,
    pub notes: Vec<String>,
    /// The training shards, when the run streams them (`stream_run_data`).
    pub stream: Option<Vec<PathBuf>>,
}

/// A streaming run's data: the shards of `data` to stream, the held-out scenes of `val` (or, without
/// it, the last shard of `data`, held out of the stream; an error with a single shard), and the
/// first `sample` scenes of the training shards in file order (bad records skipped).
pub fn stream_run_data(data: &str, val: Option<&str>, sample: usize) -> Result<RunData, DataError> {
    let read = |glob: &str| {
        let glob = glob.to_string();
        move |source| DataError::Read { glob, source }
    };
    let mut shards = crate::scenario::glob_files(data).map_err(read(data))?;
    let val = match val {
        Some(v) => load_glob(v)?,
        None if shards.len() > 1 => {
            let last = shards.pop().expect("more than one shard");
            let g = last.display().to_string();
            load_glob(&g)?
        }
        None => return Err(DataError::SingleShard { glob: data.into() }),
    };
    let train: Vec<Scenario> = DatasetReader::from_files(shards.clone())
        .skip_bad(true)
        .filter_map(Result::ok)
        .take(sample)
        .collect();
    let notes = vec![format!(
        "streaming {} training shards ({} scenes read for the intention points), {} held-out scenes",
        shards.len(),
        train.len(),
        val.len()
    )];
    Ok(RunData {
        train,
        val,
        notes,
        stream: Some(shards),
    })
}

/// With `data`: its scenes, held out from `val` or else the last 10 % of `data`. Without: the
/// synthetic world under `out/synth_train` (`n_train` scenes, seed `seed`) and `out/synth_val`
/// (`n_val`, another seed).
pub fn run_data(
    data: Option<&str>,
    val: Option<&str>,
    out: &Path,
    n_train: usize,
    n_val: usize,
    seed: u64,
) -> Result<RunData, DataError> {
    let mut run = match data {
        Some(g) => {
            let mut notes = Vec::new();
            let mut train = load_glob_skipping(g, &mut notes)?;
            let val = match val {
                Some(v) => load_glob_skipping(v, &mut notes)?,
                None => split_held_out(&mut train),
            };
            RunData {
                train,
                val,
                notes,
                stream: None,
            }
        }
        None => {
            let (train, a) = synthetic(&out.join("synth_train"), n_train, seed)?;
            let (val, b) = synthetic(&out.join("synth_val"), n_val, seed.wrapping_add(1_000_003))?;
            RunData {
                train,
                val,
                notes: vec![a, b],
                stream: None,
            }
        }
    };
    let counts = format!(
        "{} training scenes, {} held-out scenes",
        run.train.len(),
        run.val.len()
    );
    run.notes.push(counts);
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::synth::generate_dataset;

    #[test]
    fn held_out_is_the_last_tenth_and_never_empty() {
        let all = generate_dataset(&SynthConfig::light(), 23, 1);
        let ids = |v: &[Scenario]| v.iter().map(|s| s.scenario_id.clone()).collect::<Vec<_>>();
        let mut train = all.clone();
        let val = split_held_out(&mut train);
        assert_eq!((train.len(), val.len()), (21, 2));
        assert_eq!(ids(&val), ids(&all[21..]));
        let mut one = all[..1].to_vec();
        assert_eq!(split_held_out(&mut one).len(), 1);
        assert!(one.is_empty());
    }
}
