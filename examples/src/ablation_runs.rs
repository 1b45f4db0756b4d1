//! The runs of an ablation (`examples/ablate.rs`): one directory per (row, seed) under
//! `<out>/runs/<row>/seed<k>` holding the run's checkpoints and log and, once it has been
//! evaluated, `result.json`. A finished run is read back instead of trained again; a run cut
//! before its result resumes from its latest checkpoint (exact resume, `train::Trainer::resume`);
//! an error or a panic in one run is recorded as that run's failure and the others go on.

use std::error::Error;
use std::path::{Path, PathBuf};

use ptr_core::record::write_atomic;
use ptr_models::features::commands::{command_for_track, Command, CommandConfig};
use ptr_models::features::sample::SampleConfig;
use ptr_models::planning::CommandVisibility;
use ptr_models::scenario::Scenario;
use ptr_models::train::ablation::{run_metrics, AblationRow, RunFailure, RunResult};
use ptr_models::train::{evaluate_mtr, evaluate_planning, latest_checkpoint, Recipe};

use crate::cli::train_run::{train_model, FeatureSets, TrainBackend as B, TrainJob};

/// Where the run of `row` with `seed` lives.
pub fn run_dir(out: &Path, row: &str, seed: u64) -> PathBuf {
    out.join("runs").join(row).join(format!("seed{seed}"))
}

/// The result of a finished run, if `dir` holds one.
pub fn finished(dir: &Path) -> Option<RunResult> {
    let text = std::fs::read_to_string(dir.join("result.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// What one (row, seed) needs besides the row: the recipe (its budget), the base sample config and
/// the data, the same for every row.
pub struct AblationData<'a> {
    pub recipe: &'a Recipe,
    pub base: &'a SampleConfig,
    pub train: &'a [Scenario],
    pub val: &'a [Scenario],
}

/// Trains (or resumes) and evaluates `row` with `seed` in `dir`, writing `result.json`.
pub fn run_row(
    row: &AblationRow,
    seed: u64,
    data: &AblationData<'_>,
    dir: &Path,
) -> Result<RunResult, Box<dyn Error>> {
    std::fs::create_dir_all(dir)?;
    let feats = FeatureSets::for_model(&row.config, data.base, CommandVisibility::paper());
    let resume = latest_checkpoint(dir).is_ok().then_some(dir);
    let job = TrainJob {
        cfg: &row.config,
        recipe: data.recipe,
        seed,
        feats: &feats,
        out: dir,
        resume,
        progress: false,
        stream: None,
    };
    let r = train_model::<B>(&job, data.train, data.val)?;
    // The paper's ablations score marginal prediction with every command Unknown; planning gives
    // the SDC its own command.
    let prediction = evaluate_mtr(&r.model, data.val, &feats.unknown, 8)?;
    let planning = evaluate_planning(&r.model, data.val, &feats.given, 8)?;
    let result = RunResult {
        row: row.name.to_string(),
        seed,
        metrics: run_metrics(&prediction.report, &planning.report),
        train_seconds: r.train_seconds,
        steps: r.steps,
        skipped_train_scenes: r.skipped_train_scenes,
        skipped_eval_scenes: prediction.skipped.len(),
    };
    let path = dir.join("result.json");
    write_atomic(&path, serde_json::to_string_pretty(&result)?.as_bytes())?;
    Ok(result)
}

/// [`run_row`], with an error or a panic turned into the run's failure.
pub fn run_row_guarded(
    row: &AblationRow,
    seed: u64,
    data: &AblationData<'_>,
    dir: &Path,
) -> Result<RunResult, RunFailure> {
    let failure = |error: String| RunFailure {
        row: row.name.to_string(),
        seed,
        error,
    };
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_row(row, seed, data, dir).map_err(|e| e.to_string())
    })) {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(failure(e)),
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "panic".into());
            Err(failure(format!("panicked: {msg}")))
        }
    }
}

/// The share of each command among the tracks to predict of `scenes`, from their logged futures:
/// the check that the turns and stops the commands need occur in the mix.
pub fn command_mix(scenes: &[Scenario]) -> Vec<(Command, f64)> {
    let cfg = CommandConfig::default();
    let mut counts = [0usize; 6];
    for s in scenes {
        for (i, _, _) in s.predicted_tracks() {
            counts[command_for_track(&cfg, s, i, false).index()] += 1;
        }
    }
    let total = counts.iter().sum::<usize>().max(1) as f64;
    Command::ALL
        .iter()
        .map(|&c| (c, counts[c.index()] as f64 / total))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptr_models::scenario::synth::{generate_dataset, SynthConfig};

    #[test]
    fn command_mix_sums_to_one_and_has_turns_and_stops() {
        let scenes = generate_dataset(&SynthConfig::default(), 20, 1);
        let mix = command_mix(&scenes);
        let total: f64 = mix.iter().map(|m| m.1).sum();
        assert!((total - 1.0).abs() < 1e-9, "{mix:?}");
        let share = |c: Command| mix.iter().find(|m| m.0 == c).unwrap().1;
        for c in [
            Command::LeftTurn,
            Command::RightTurn,
            Command::Stationary,
            Command::Straight,
        ] {
            assert!(share(c) > 0.0, "{c:?} missing from {mix:?}");
        }
    }

    #[test]
    fn a_directory_without_a_result_is_not_finished() {
        let tmp = tempfile::tempdir().unwrap();
        assert!(finished(tmp.path()).is_none());
        std::fs::write(tmp.path().join("result.json"), "{not json").unwrap();
        assert!(finished(tmp.path()).is_none());
    }
}
