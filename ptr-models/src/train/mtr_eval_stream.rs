//! Streaming evaluation of an MTR / PTR model on WOMD shards (issue 19 item 4): scenarios are read
//! one window at a time, featurised in parallel, their center agents batched across scenes (up to
//! `batch_agents` per forward), predicted in eval mode without a graph, and scored by Waymo's
//! metrics (challenge config) as soon as their predictions exist, so memory holds one window, not
//! the dataset. Bad records are the reader's business (`DatasetReader::skip_bad` counts them); a
//! scene that cannot be featurised is skipped and listed. The result carries the throughput.
//!
//! The metrics equal [`super::mtr_eval::evaluate_mtr`]'s on the same scenes (same features, same
//! predictions: the forward is per center agent, so batching does not change them).

use std::time::Instant;

use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rayon::prelude::*;

use super::device::module_device;
use super::mtr_eval::{mtr_submission, MtrEvalError};
use super::source::SkippedScene;
use crate::features::batch::collate;
use crate::features::mtr_sample::MtrSample;
use crate::features::sample::{build_sample, SampleConfig};
use crate::metrics::config::MotionMetricsConfig;
use crate::metrics::evaluate::SubmissionEvaluator;
use crate::metrics::MotionMetricsReport;
use crate::models::mtr::inference::final_predictions;
use crate::models::mtr::{to_submission, Mtr, MtrHooks, MtrInput};
use crate::scenario::{Scenario, ScenarioError};

/// How the stream is cut.
#[derive(Clone, Debug)]
pub struct StreamEvalConfig {
    /// Scenes read and featurised together (the memory bound).
    pub window: usize,
    /// Center agents per forward (scenes are packed whole, so a scene with more agents than
    /// this is a batch of its own).
    pub batch_agents: usize,
}

impl Default for StreamEvalConfig {
    fn default() -> Self {
        StreamEvalConfig {
            window: 32,
            batch_agents: 16,
        }
    }
}

/// The outcome: the report, how many scenes were scored and skipped, and the throughput.
#[derive(Debug, Clone)]
pub struct StreamEvaluation {
    pub report: MotionMetricsReport,
    pub scored: usize,
    pub skipped: Vec<SkippedScene>,
    pub center_agents: usize,
    pub forwards: usize,
    pub seconds: f64,
}

impl StreamEvaluation {
    pub fn scenes_per_s(&self) -> f64 {
        self.scored as f64 / self.seconds.max(1e-9)
    }
}

/// Evaluates `model` on `scenarios` in one pass (see the module docs). `progress(scored)` is
/// called after each window.
pub fn evaluate_mtr_stream<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    scenarios: impl IntoIterator<Item = Result<Scenario, ScenarioError>>,
    sample: &SampleConfig,
    cfg: &StreamEvalConfig,
    mut progress: impl FnMut(usize),
) -> Result<StreamEvaluation, MtrEvalError> {
    let start = Instant::now();
    let mut m = model.clone();
    m.set_training(false);
    let sample = &sample.for_components(&m.config.components);
    let device = module_device(&m);
    let (n_modes, thresh) = (
        m.config.decoder.num_motion_modes,
        m.config.decoder.nms_dist_thresh,
    );
    let mut ev = SubmissionEvaluator::new(
        MotionMetricsConfig::challenge(),
        &mtr_submission(Vec::new(), m.num_params()),
    )?;
    let (mut skipped, mut agents, mut forwards, mut index) = (Vec::new(), 0, 0, 0u64);
    let mut it = scenarios.into_iter();
    loop {
        let window: Vec<Scenario> = it
            .by_ref()
            .take(cfg.window.max(1))
            .collect::<Result<_, _>>()?;
        if window.is_empty() {
            break;
        }
        // Each scene's command-visibility draws come from its own seed (its position in the
        // stream), so the result does not depend on the window or the thread count.
        let built: Vec<Result<MtrSample, SkippedScene>> = window
            .par_iter()
            .enumerate()
            .map(|(i, s)| {
                let mut rng = StdRng::seed_from_u64(index + i as u64);
                build_sample(s, sample, &mut rng).map_err(|e| SkippedScene {
                    scenario_id: s.scenario_id.clone(),
                    reason: e.to_string(),
                })
            })
            .collect();
        index += window.len() as u64;
        let (mut samples, mut scored) = (Vec::new(), Vec::new());
        for (scene, b) in window.iter().zip(built) {
            match b {
                Ok(s) => {
                    samples.push(s);
                    scored.push(scene);
                }
                Err(s) => skipped.push(s),
            }
        }
        for group in pack(&samples, cfg.batch_agents) {
            let batch = collate(group);
            let preds = no_grad(|| {
                let o = m.forward(&MtrInput::from_batch(&batch, &device));
                final_predictions(&o, n_modes, thresh)
            });
            let entries =
                to_submission(&batch, &preds).map_err(|source| MtrEvalError::Submission {
                    scenes: batch.scenario_ids.clone(),
                    source,
                })?;
            ev.add_predictions(&mtr_submission(entries, 0))?;
            agents += batch.num_center();
            forwards += 1;
        }
        for s in scored {
            ev.add_scenario(s)?;
        }
        progress(ev.evaluated());
    }
    let scored = ev.evaluated();
    let report = ev.finish(true)?;
    Ok(StreamEvaluation {
        report,
        scored,
        skipped,
        center_agents: agents,
        forwards,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Consecutive runs of whole samples with at most `max_agents` center agents each (a sample with
/// more is alone).
fn pack(samples: &[MtrSample], max_agents: usize) -> Vec<&[MtrSample]> {
    let mut out = Vec::new();
    let (mut start, mut count) = (0, 0);
    for (i, s) in samples.iter().enumerate() {
        let n = s.num_center();
        if i > start && count + n > max_agents.max(1) {
            out.push(&samples[start..i]);
            (start, count) = (i, 0);
        }
        count += n;
    }
    if start < samples.len() {
        out.push(&samples[start..]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::synth::{generate_dataset, SynthConfig};

    /// Windows of 3 scenes and forwards of at most 4 agents give the metrics of the in-memory
    /// evaluation (batches of 8 scenes) to float rounding of the per-scene sums.
    #[test]
    fn streamed_metrics_equal_the_in_memory_evaluation() {
        use crate::models::mtr::{IntentionTable, MtrConfig};
        type B = ptr_backend_cpu::CpuBackend<f32>;
        let scenes = generate_dataset(&SynthConfig::light(), 7, 5);
        let cfg = MtrConfig::tiny();
        let k = cfg.decoder.num_intention_points;
        let model: Mtr<B> = cfg.init(IntentionTable::fan(k), &Default::default(), 0);
        let sample = SampleConfig {
            mtr: crate::features::MtrFeatureConfig {
                num_of_src_polylines: 48,
                ..Default::default()
            },
            ..SampleConfig::default()
        };
        let want = super::super::mtr_eval::evaluate_mtr(&model, &scenes, &sample, 8).unwrap();
        let mut calls = Vec::new();
        let got = evaluate_mtr_stream(
            &model,
            scenes.iter().cloned().map(Ok),
            &sample,
            &StreamEvalConfig {
                window: 3,
                batch_agents: 4,
            },
            |n| calls.push(n),
        )
        .unwrap();
        assert_eq!(got.scored, want.scored.len());
        assert_eq!(calls.len(), 3, "one progress call per window: {calls:?}");
        assert!(got.forwards > 3, "agents were packed in small forwards");
        let (a, b) = (
            serde_json::to_value(&got.report).unwrap(),
            serde_json::to_value(&want.report).unwrap(),
        );
        for (name, metrics) in b.as_object().unwrap() {
            for (key, w) in metrics.as_object().unwrap() {
                let (x, y) = (a[name][key].as_f64(), w.as_f64());
                match (x, y) {
                    (Some(x), Some(y)) => {
                        assert!(
                            (x - y).abs() <= 1e-9 * (1.0 + y.abs()),
                            "{name}.{key}: {x} vs {y}"
                        )
                    }
                    _ => assert_eq!(a[name][key], *w, "{name}.{key}"),
                }
            }
        }
    }

    #[test]
    fn packing_keeps_scenes_whole_and_in_order() {
        let scenes = generate_dataset(&SynthConfig::light(), 6, 3);
        let mut rng = StdRng::seed_from_u64(0);
        let samples: Vec<MtrSample> = scenes
            .iter()
            .filter_map(|s| build_sample(s, &SampleConfig::default(), &mut rng).ok())
            .collect();
        let groups = pack(&samples, 5);
        let flat: Vec<&str> = groups
            .iter()
            .flat_map(|g| g.iter().map(|s| s.scenario_id.as_str()))
            .collect();
        let want: Vec<&str> = samples.iter().map(|s| s.scenario_id.as_str()).collect();
        assert_eq!(flat, want);
        for g in &groups {
            let n: usize = g.iter().map(|s| s.num_center()).sum();
            assert!(
                g.len() == 1 || n <= 5,
                "a group of {} scenes has {n} agents",
                g.len()
            );
        }
    }
}
