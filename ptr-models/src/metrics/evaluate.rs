//! Evaluating a submission over a stream of scenarios: match each scenario to its predictions by
//! scenario id, validate, accumulate the statistics and produce the report. Scenarios are streamed
//! (only the submission is held in memory). Predictions for scenario ids that never appear, and,
//! unless allowed, scenarios without predictions, are errors that list the ids.

use std::collections::{BTreeSet, HashMap};

use super::config::MotionMetricsConfig;
use super::error::MetricsError;
use super::motion::BucketedStats;
use super::prediction::{PredictionKind, ScenarioPredictions};
use super::report::MotionMetricsReport;
use super::scenario_metrics::compute_scenario_stats;
use super::submission::{MotionChallengeSubmission, SubmissionError};
use crate::scenario::{DatasetReader, Scenario, ScenarioError};

/// How many ids an error message lists before it says "and N more".
const LISTED_IDS: usize = 5;

fn list_ids(ids: &[String]) -> String {
    let shown: Vec<&str> = ids.iter().take(LISTED_IDS).map(String::as_str).collect();
    let more = ids.len().saturating_sub(LISTED_IDS);
    if more > 0 {
        format!("{} and {more} more", shown.join(", "))
    } else {
        shown.join(", ")
    }
}

/// An error of an evaluation run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Submission(#[from] SubmissionError),
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Baseline(#[from] super::baselines::BaselineError),
    #[error("submission has predictions for scenario {scenario_id} more than once")]
    DuplicatePredictions { scenario_id: String },
    #[error("scenario {scenario_id} appears more than once in the scenario files")]
    DuplicateScenario { scenario_id: String },
    #[error("submission has predictions for {} unknown scenario id(s) (not in the scenario files): {}", ids.len(), list_ids(ids))]
    UnknownScenarios { ids: Vec<String> },
    #[error("{} scenario(s) have no predictions in the submission: {} (pass --allow-missing to evaluate only the predicted ones)", ids.len(), list_ids(ids))]
    MissingScenarios { ids: Vec<String> },
}

/// Accumulates the metrics of one submission over scenarios fed one at a time.
#[derive(Debug)]
pub struct SubmissionEvaluator {
    config: MotionMetricsConfig,
    kind: Option<PredictionKind>,
    predictions: HashMap<String, ScenarioPredictions>,
    seen: BTreeSet<String>,
    missing: Vec<String>,
    stats: BucketedStats,
    evaluated: usize,
}

impl SubmissionEvaluator {
    pub fn new(
        config: MotionMetricsConfig,
        submission: &MotionChallengeSubmission,
    ) -> Result<Self, EvalError> {
        config.validate()?;
        let kind = submission.kind()?;
        let mut predictions = HashMap::new();
        for p in submission.to_scenario_predictions()? {
            let id = p.scenario_id.clone();
            if predictions.insert(id.clone(), p).is_some() {
                return Err(EvalError::DuplicatePredictions { scenario_id: id });
            }
        }
        Ok(Self {
            config,
            kind,
            predictions,
            seen: BTreeSet::new(),
            missing: Vec::new(),
            stats: BucketedStats::default(),
            evaluated: 0,
        })
    }

    /// Adds the predictions of more scenarios (a submission that arrives in parts, e.g. from a
    /// model evaluated as it streams); the same checks as `new` (kind, duplicates).
    pub fn add_predictions(&mut self, part: &MotionChallengeSubmission) -> Result<(), EvalError> {
        if !part.scenario_predictions.is_empty() {
            let kind = part.kind()?;
            if self.kind.is_none() {
                self.kind = kind;
            }
        }
        for p in part.to_scenario_predictions()? {
            let id = p.scenario_id.clone();
            if self.seen.contains(&id) || self.predictions.insert(id.clone(), p).is_some() {
                return Err(EvalError::DuplicatePredictions { scenario_id: id });
            }
        }
        Ok(())
    }

    /// Evaluates one scenario; returns whether the submission had predictions for it.
    pub fn add_scenario(&mut self, scenario: &Scenario) -> Result<bool, EvalError> {
        let id = &scenario.scenario_id;
        if !self.seen.insert(id.clone()) {
            return Err(EvalError::DuplicateScenario {
                scenario_id: id.clone(),
            });
        }
        // Taken out once scored (the id stays in `seen`), so memory does not grow with the
        // number of scenarios evaluated.
        let Some(preds) = self.predictions.remove(id) else {
            self.missing.push(id.clone());
            return Ok(false);
        };
        let stats = compute_scenario_stats(&self.config, scenario, &preds, self.kind)?;
        self.stats.merge(&stats);
        self.evaluated += 1;
        Ok(true)
    }

    /// Scenarios evaluated so far.
    pub fn evaluated(&self) -> usize {
        self.evaluated
    }

    pub fn stats(&self) -> &BucketedStats {
        &self.stats
    }

    /// The report; errors if some predicted scenario was never seen, or (unless `allow_missing`)
    /// some scenario had no predictions.
    pub fn finish(self, allow_missing: bool) -> Result<MotionMetricsReport, EvalError> {
        let mut unknown: Vec<String> = self
            .predictions
            .keys()
            .filter(|k| !self.seen.contains(*k))
            .cloned()
            .collect();
        unknown.sort();
        if !unknown.is_empty() {
            return Err(EvalError::UnknownScenarios { ids: unknown });
        }
        if !allow_missing && !self.missing.is_empty() {
            return Err(EvalError::MissingScenarios { ids: self.missing });
        }
        Ok(MotionMetricsReport::from_stats(&self.config, &self.stats))
    }
}

/// Evaluates `submission` on every scenario of the shards matching `scenarios_glob` with the
/// challenge configuration.
pub fn evaluate_submission(
    scenarios_glob: &str,
    submission: &MotionChallengeSubmission,
    allow_missing: bool,
) -> Result<MotionMetricsReport, EvalError> {
    let mut eval = SubmissionEvaluator::new(MotionMetricsConfig::challenge(), submission)?;
    for scenario in DatasetReader::open(scenarios_glob)? {
        eval.add_scenario(&scenario?)?;
    }
    eval.finish(allow_missing)
}

/// What a baseline evaluation produces.
#[derive(Debug)]
pub struct BaselineEvaluation {
    pub report: MotionMetricsReport,
    /// The baseline's submission, when asked to keep it.
    pub submission: Option<MotionChallengeSubmission>,
    /// Open-loop planning metrics over the protocol's test steps, when asked for.
    pub planning: Option<super::planning::PlanningReport>,
    /// Planning instances skipped (the SDC invalid at the step, or too few future states).
    pub planning_skipped: usize,
    pub scenarios: usize,
}

/// Runs a baseline over `scenarios` and evaluates it like a submission (challenge config), and
/// optionally on the open-loop planning protocol.
pub fn evaluate_baseline(
    scenarios: impl IntoIterator<Item = Result<Scenario, ScenarioError>>,
    baseline: super::baselines::Baseline,
    keep_submission: bool,
    planning: bool,
) -> Result<BaselineEvaluation, EvalError> {
    use super::baselines::{empty_submission, planning_instance, scenario_predictions};
    use super::planning::{evaluate_instance, test_steps, PlanningAccumulator};
    let config = MotionMetricsConfig::challenge();
    let mut stats = BucketedStats::default();
    let mut kept = keep_submission.then(|| empty_submission(baseline));
    let mut seen = BTreeSet::new();
    let mut acc = PlanningAccumulator::default();
    let (mut planning_skipped, mut n) = (0, 0);
    for scenario in scenarios {
        let scenario = scenario?;
        if !seen.insert(scenario.scenario_id.clone()) {
            return Err(EvalError::DuplicateScenario {
                scenario_id: scenario.scenario_id,
            });
        }
        let csp = scenario_predictions(&scenario, baseline)?;
        let one = MotionChallengeSubmission {
            scenario_predictions: vec![csp],
            ..empty_submission(baseline)
        };
        let preds = &one.to_scenario_predictions()?[0];
        stats.merge(&compute_scenario_stats(
            &config,
            &scenario,
            preds,
            Some(PredictionKind::Motion),
        )?);
        if let Some(sub) = &mut kept {
            sub.scenario_predictions.extend(one.scenario_predictions);
        }
        if planning {
            for t in test_steps(scenario.timestamps_seconds.len()) {
                match planning_instance(&scenario, t, baseline) {
                    Ok(inst) => match evaluate_instance(&inst) {
                        Ok(m) => acc.add(&m),
                        Err(_) => planning_skipped += 1,
                    },
                    Err(_) => planning_skipped += 1,
                }
            }
        }
        n += 1;
    }
    Ok(BaselineEvaluation {
        report: MotionMetricsReport::from_stats(&config, &stats),
        submission: kept,
        planning: planning.then(|| acc.report()),
        planning_skipped,
        scenarios: n,
    })
}
