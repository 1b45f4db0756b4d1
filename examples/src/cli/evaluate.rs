//! `ptr evaluate`: the WOMD motion metrics (Waymo's evaluator, challenge config) of a
//! MotionChallengeSubmission, or of a physics baseline, on the scenarios of a glob of shards;
//! prints the metrics JSON (breakdowns `TYPE_VEHICLE_5` ... `TYPE_CYCLIST_15` and `average`).
//!
//! ```text
//! ptr evaluate --scenarios 'shards/*.tfrecord*' --submission sub.binproto
//! ptr evaluate --scenarios 'shards/*.tfrecord*' --baseline ctr --write-submission ctr.binproto
//! ptr evaluate --scenarios 'shards/*.tfrecord*' --baseline cv --planning
//! ptr evaluate --scenarios 'shards/*.tfrecord*' --checkpoint runs/imported --official-typo
//! ```
//! `--checkpoint` evaluates an MTR checkpoint directory (trained, or from `ptr import-mtr`) on the
//! CPU, streamed (`--window` scenes in memory, `--batch-agents` center agents per forward across
//! scenes; scenes/s on stderr; with `--planning` the scenes are collected first); `--official-typo` gives it the official pipeline's inputs (for official checkpoints). A
//! checkpoint with planning components (PTR) gets the inputs they read, with every command Unknown
//! for prediction; `--planning` adds the open-loop planning metrics (the SDC with its command).
//! With `--planning` the output is `{"motion": {...}, "planning": {...}}` (open-loop planning
//! metrics of the GameFormer protocol, the baseline's nominal mode as plan and predictions).

use std::error::Error;
use std::io::Write;
use std::path::PathBuf;

use ptr_models::features::{MtrFeatureConfig, SampleConfig};
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::evaluate::{evaluate_baseline, SubmissionEvaluator};
use ptr_models::metrics::submission::{read_submissions, write_submission};
use ptr_models::metrics::MotionMetricsConfig;
use ptr_models::models::mtr::checkpoint_io::load_mtr_checkpoint;
use ptr_models::scenario::DatasetReader;
use ptr_models::train::evaluate_planning;
use ptr_models::train::mtr::evaluate_mtr;
use ptr_models::train::mtr_eval_stream::{evaluate_mtr_stream, StreamEvalConfig};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Glob of WOMD Scenario TFRecord shards (quote it).
    #[arg(long)]
    pub scenarios: String,
    /// The MotionChallengeSubmission (.binproto) to evaluate; several files (the shards of one
    /// submission) are concatenated.
    #[arg(long, num_args = 1.., required_unless_present_any = ["baseline", "checkpoint"], conflicts_with_all = ["baseline", "checkpoint"])]
    pub submission: Vec<PathBuf>,
    /// Evaluate an MTR checkpoint directory instead (predictions on the CPU).
    #[arg(long, conflicts_with = "baseline")]
    pub checkpoint: Option<PathBuf>,
    /// With --checkpoint: MTR's pedestrian-flag typo in the inputs (official checkpoints).
    #[arg(long, requires = "checkpoint")]
    pub official_typo: bool,
    /// Evaluate a physics baseline instead: cv (constant velocity) or ctr (constant turn rate).
    #[arg(long, value_parser = ["cv", "ctr"])]
    pub baseline: Option<String>,
    /// With --baseline: also write the baseline's submission to this file.
    #[arg(long, requires = "baseline")]
    pub write_submission: Option<PathBuf>,
    /// Also the open-loop planning metrics (with --baseline or --checkpoint).
    #[arg(long)]
    pub planning: bool,
    /// Evaluate only the scenarios the submission covers (otherwise uncovered ones are an error).
    #[arg(long)]
    pub allow_missing: bool,
    /// Skip bad records in the shards (counted on stderr) instead of failing.
    #[arg(long)]
    pub skip_bad: bool,
    /// Write the JSON here instead of stdout.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// With --checkpoint: scenes read and featurised together (the streamed evaluation holds
    /// one window in memory); default 32.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub window: Option<u32>,
    /// With --checkpoint: center agents per forward, packed across scenes; default 16.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub batch_agents: Option<u32>,
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    // clap's `requires` does not fire for these (the arguments sit in conflict groups).
    if args.checkpoint.is_none() && (args.window.is_some() || args.batch_agents.is_some()) {
        return Err("--window and --batch-agents apply to --checkpoint only".into());
    }
    let reader = DatasetReader::open(&args.scenarios)?.skip_bad(args.skip_bad);
    let json = if let Some(ckpt) = &args.checkpoint {
        let model = load_mtr_checkpoint::<ptr_backend_cpu::CpuBackend<f32>>(ckpt, None)?;
        let base = SampleConfig {
            mtr: MtrFeatureConfig {
                compat_official_typo: args.official_typo,
                ..MtrFeatureConfig::default()
            },
            ..SampleConfig::default()
        }
        .for_components(&model.config.components);
        // Prediction: every command Unknown (a model without a command component reads none).
        let sample = match model.config.components.commands() {
            Some(_) => base.with_command_visibility(0.0, false),
            None => base.clone(),
        };
        if !args.planning {
            // Motion metrics only: streamed (one window of scenes in memory).
            let cfg = StreamEvalConfig {
                window: args.window.unwrap_or(32) as usize,
                batch_agents: args.batch_agents.unwrap_or(16) as usize,
            };
            let mut reader = reader;
            let ev = evaluate_mtr_stream(&model, reader.by_ref(), &sample, &cfg, |n| {
                eprint!("\revaluated {n} scenarios");
            })?;
            eprintln!();
            let bad = reader.report();
            eprintln!(
                "evaluated MTR `{}` ({}) on {} scenarios ({} skipped, {} bad records skipped) in \
                 {:.1} s: {:.2} scenes/s, {:.2} center agents/s, {} forwards of up to {} agents",
                model.config.name,
                ckpt.display(),
                ev.scored,
                ev.skipped.len(),
                bad.skipped,
                ev.seconds,
                ev.scenes_per_s(),
                ev.center_agents as f64 / ev.seconds.max(1e-9),
                ev.forwards,
                args.batch_agents.unwrap_or(16)
            );
            for s in &ev.skipped {
                eprintln!("skipped (could not be featurised) {s}");
            }
            return write_out(&args, &serde_json::to_string_pretty(&ev.report)?);
        }
        let scenarios = reader.collect::<Result<Vec<_>, _>>()?;
        let ev = evaluate_mtr(&model, &scenarios, &sample, 8)?;
        eprintln!(
            "evaluated MTR `{}` ({}) on {} of {} scenarios",
            model.config.name,
            ckpt.display(),
            ev.scored.len(),
            scenarios.len()
        );
        for s in &ev.skipped {
            eprintln!("skipped (could not be featurised) {s}");
        }
        let p = evaluate_planning(&model, &scenarios, &base, 8)?;
        if !p.skipped.is_empty() {
            eprintln!("planning: skipped {} view(s)", p.skipped.len());
        }
        let v = serde_json::json!({"motion": ev.report, "planning": p.report});
        serde_json::to_string_pretty(&v)?
    } else if let Some(name) = &args.baseline {
        let baseline = Baseline::parse(name).ok_or_else(|| format!("unknown baseline {name}"))?;
        let eval = evaluate_baseline(
            reader,
            baseline,
            args.write_submission.is_some(),
            args.planning,
        )?;
        if let (Some(path), Some(sub)) = (&args.write_submission, &eval.submission) {
            write_submission(path, sub)?;
            eprintln!(
                "wrote {} ({} scenarios)",
                path.display(),
                sub.scenario_predictions.len()
            );
        }
        eprintln!(
            "evaluated baseline {} on {} scenarios",
            baseline.name(),
            eval.scenarios
        );
        match eval.planning {
            Some(planning) => {
                if eval.planning_skipped > 0 {
                    eprintln!("planning: skipped {} instance(s)", eval.planning_skipped);
                }
                serde_json::to_string_pretty(&serde_json::json!({
                    "motion": eval.report,
                    "planning": planning,
                }))?
            }
            None => serde_json::to_string_pretty(&eval.report)?,
        }
    } else {
        if args.submission.is_empty() {
            return Err("--submission or --baseline is required".into());
        }
        let submission = read_submissions(&args.submission)?;
        let mut eval = SubmissionEvaluator::new(MotionMetricsConfig::challenge(), &submission)?;
        let mut reader = reader;
        for scenario in reader.by_ref() {
            eval.add_scenario(&scenario?)?;
        }
        let skipped = reader.report().skipped;
        if skipped > 0 {
            eprintln!("skipped {skipped} bad record(s)");
        }
        eprintln!("evaluated {} scenarios", eval.evaluated());
        serde_json::to_string_pretty(&eval.finish(args.allow_missing)?)?
    };
    write_out(&args, &json)
}

/// The JSON to `--output`, else stdout.
fn write_out(args: &Args, json: &str) -> Result<(), Box<dyn Error>> {
    match &args.output {
        Some(path) => std::fs::write(path, format!("{json}\n"))?,
        None => writeln!(std::io::stdout().lock(), "{json}")?,
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The subcommand end to end on the shared real scenario: the seed-7 submission's JSON equals
    //! the official evaluator's numbers (1e-5, float32 values), a baseline's written submission
    //! evaluates to the baseline's own numbers, and a corrupt submission is an error naming the file.

    use super::*;
    use ptr_models::scenario::fixtures::require_fixture;

    fn args(scenarios: &str) -> Args {
        Args {
            scenarios: scenarios.to_string(),
            submission: Vec::new(),
            checkpoint: None,
            official_typo: false,
            baseline: None,
            write_submission: None,
            planning: false,
            allow_missing: false,
            skip_bad: false,
            output: None,
            window: None,
            batch_agents: None,
        }
    }

    fn read_json(path: &std::path::Path) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    #[test]
    fn seed7_submission_json_matches_official() {
        let (Some(scen), Some(sub), Some(official)) = (
            require_fixture("womd/motion_data_one_scenario.tfrecord"),
            require_fixture("womd/submission_seed7.binproto"),
            require_fixture("womd/submission_seed7.official_metrics.json"),
        ) else {
            return;
        };
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("seed7.json");
        let mut a = args(scen.to_str().unwrap());
        a.submission = vec![sub];
        a.output = Some(out.clone());
        run(a).unwrap();
        let ours = read_json(&out);
        let official = read_json(&official);
        for (name, metrics) in official.as_object().unwrap() {
            for (key, want) in metrics.as_object().unwrap() {
                let got = ours[name][key].as_f64().unwrap_or(f64::NAN);
                assert!(
                    (got - want.as_f64().unwrap()).abs() <= 1e-5,
                    "{name}.{key}: {got} vs {want}"
                );
            }
        }
        assert!(ours["average"]["soft_map"].is_number());
    }

    #[test]
    fn baseline_submission_round_trip_and_planning() {
        let Some(scen) = require_fixture("womd/motion_data_one_scenario.tfrecord") else {
            return;
        };
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let (sub, out1, out2) = (
            dir.join("ptr_evaluate_cli_cv.binproto"),
            dir.join("ptr_evaluate_cli_cv.json"),
            dir.join("ptr_evaluate_cli_cv_again.json"),
        );
        let mut a = args(scen.to_str().unwrap());
        a.baseline = Some("cv".into());
        a.write_submission = Some(sub.clone());
        a.planning = true;
        a.output = Some(out1.clone());
        run(a).unwrap();
        let mut b = args(scen.to_str().unwrap());
        b.submission = vec![sub.clone()];
        b.output = Some(out2.clone());
        run(b).unwrap();
        let (first, again) = (read_json(&out1), read_json(&out2));
        assert_eq!(first["motion"], again);
        assert_eq!(first["planning"]["instances"], 7);
    }

    /// An official MTR checkpoint imported with `ptr import-mtr` evaluates like any checkpoint.
    #[test]
    fn imported_official_checkpoint_evaluates() {
        let (Some(scen), Some(w), Some(fx)) = (
            require_fixture("womd/motion_data_one_scenario.tfrecord"),
            require_fixture("mtr/mtr_small_seed0.safetensors"),
            require_fixture("mtr/637f20cafde22ff8_small.safetensors"),
        ) else {
            return;
        };
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("imported");
        crate::cli::import_mtr::run(crate::cli::import_mtr::Args {
            state_dict: w,
            config: "official-small".into(),
            out: dir.clone(),
            intention_points: None,
            intention_points_tensors: Some(fx),
        })
        .unwrap();
        let out = dir.join("metrics.json");
        let mut a = args(scen.to_str().unwrap());
        a.checkpoint = Some(dir.clone());
        a.official_typo = true;
        a.output = Some(out.clone());
        run(a).unwrap();
        let m = read_json(&out);
        // The untrained oracle model predicts ~0 m trajectories: a miss on every moving agent.
        let mr = m["average"]["miss_rate"].as_f64().unwrap();
        assert!(mr.is_finite() && mr > 0.5, "{m}");
        // With --planning: the same motion metrics and the protocol's 7 instances (t = 10..40).
        let out2 = dir.join("metrics_planning.json");
        let mut b = args(scen.to_str().unwrap());
        b.checkpoint = Some(dir.clone());
        b.official_typo = true;
        b.planning = true;
        b.output = Some(out2.clone());
        run(b).unwrap();
        let p = read_json(&out2);
        assert_eq!(p["motion"], m);
        assert_eq!(p["planning"]["instances"], 7, "{p}");
        let pe = p["planning"]["planning_error_5s"].as_f64().unwrap();
        assert!(pe.is_finite() && pe > 0.0, "{p}");
    }

    #[test]
    fn corrupt_submission_is_an_error() {
        let Some(scen) = require_fixture("womd/motion_data_one_scenario.tfrecord") else {
            return;
        };
        let tmp = tempfile::tempdir().unwrap();
        let bad = tmp.path().join("ptr_evaluate_cli_corrupt.binproto");
        std::fs::write(&bad, [0x0a, 0xff, 0xff, 0x01, 0x02]).unwrap();
        let mut a = args(scen.to_str().unwrap());
        a.submission = vec![bad.clone()];
        let err = run(a).unwrap_err().to_string();
        assert!(err.contains("ptr_evaluate_cli_corrupt.binproto"), "{err}");
    }
}
