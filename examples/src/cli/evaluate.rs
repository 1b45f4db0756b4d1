//! `ptr evaluate`: the WOMD motion metrics (Waymo's evaluator, challenge config) of a
//! MotionChallengeSubmission, or of a physics baseline, on the scenarios of a glob of shards;
//! prints the metrics JSON (breakdowns `TYPE_VEHICLE_5` ... `TYPE_CYCLIST_15` and `average`).
//!
//! ```text
//! ptr evaluate --scenarios 'shards/*.tfrecord*' --submission sub.binproto
//! ptr evaluate --scenarios 'shards/*.tfrecord*' --baseline ctr --write-submission ctr.binproto
//! ptr evaluate --scenarios 'shards/*.tfrecord*' --baseline cv --planning
//! ```
//! With `--planning` the output is `{"motion": {...}, "planning": {...}}` (open-loop planning
//! metrics of the GameFormer protocol, the baseline's nominal mode as plan and predictions).

use std::error::Error;
use std::io::Write;
use std::path::PathBuf;

use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::evaluate::{evaluate_baseline, SubmissionEvaluator};
use ptr_models::metrics::submission::{read_submission, write_submission};
use ptr_models::metrics::MotionMetricsConfig;
use ptr_models::scenario::DatasetReader;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Glob of WOMD Scenario TFRecord shards (quote it).
    #[arg(long)]
    pub scenarios: String,
    /// The MotionChallengeSubmission (.binproto) to evaluate.
    #[arg(
        long,
        required_unless_present = "baseline",
        conflicts_with = "baseline"
    )]
    pub submission: Option<PathBuf>,
    /// Evaluate a physics baseline instead: cv (constant velocity) or ctr (constant turn rate).
    #[arg(long, value_parser = ["cv", "ctr"])]
    pub baseline: Option<String>,
    /// With --baseline: also write the baseline's submission to this file.
    #[arg(long, requires = "baseline")]
    pub write_submission: Option<PathBuf>,
    /// With --baseline: also the open-loop planning metrics.
    #[arg(long, requires = "baseline")]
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
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    let reader = DatasetReader::open(&args.scenarios)?.skip_bad(args.skip_bad);
    let json = if let Some(name) = &args.baseline {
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
        let path = args
            .submission
            .as_ref()
            .ok_or("--submission or --baseline is required")?;
        let submission = read_submission(path)?;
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
    match &args.output {
        Some(path) => std::fs::write(path, json + "\n")?,
        None => writeln!(std::io::stdout().lock(), "{json}")?,
    }
    Ok(())
}
