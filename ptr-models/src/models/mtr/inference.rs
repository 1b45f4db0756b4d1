//! MTR inference (`reference/mtr.md` section 3.5, `generate_final_prediction` / `batch_nms`): the
//! last layer's logits through a softmax over the queries, greedy NMS on the endpoints at 2.5 m
//! to 6 modes (short lists are filled with the best-scored suppressed queries, as MTR's argmax over
//! zeroed values does), then the agent frame back to the world frame (rotate by +heading, add the
//! agent's xy) and the official submission.
//!
//! The model's 6 scores are not renormalised (as MTR); the submission divides them by their sum,
//! which is what MTR's Waymo evaluation step does before calling the metrics.

use ptr_core::prelude::*;

use super::decoder::MtrOutput;
use crate::features::batch::MtrBatch;
use crate::metrics::submission::{
    single_object_prediction_10hz, ChallengeScenarioPredictions, PredictionPayload, PredictionSet,
    SubmissionError,
};

/// One center agent's final modes: `(score, [t][x, y])`, agent frame, best first.
#[derive(Clone, Debug, PartialEq)]
pub struct FinalPrediction {
    pub modes: Vec<(f32, Vec<[f32; 2]>)>,
}

/// MTR's `batch_nms` for one agent: `scores [k]` (softmax), `goals [k]` (endpoint xy). Returns the
/// selected query indices (`n` of them) in selection order.
pub fn nms_top_modes(scores: &[f32], goals: &[[f32; 2]], n: usize, thresh: f32) -> Vec<usize> {
    let k = scores.len();
    assert_eq!(
        goals.len(),
        k,
        "nms_top_modes: {k} scores, {} goals",
        goals.len()
    );
    let mut order: Vec<usize> = (0..k).collect();
    // Stable descending sort, like torch.argsort on distinct values.
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let mut val: Vec<f32> = order.iter().map(|&i| scores[i]).collect();
    let mut selected = vec![0f32; k];
    let mut out = Vec::with_capacity(n);
    for _ in 0..n.min(k) {
        // argmax: the first maximum.
        let mut cur = 0;
        for j in 1..k {
            if val[j] > val[cur] {
                cur = j;
            }
        }
        out.push(order[cur]);
        let g = goals[order[cur]];
        for j in 0..k {
            let h = goals[order[j]];
            let d = ((g[0] - h[0]).powi(2) + (g[1] - h[1]).powi(2)).sqrt();
            if d < thresh {
                val[j] = 0.0;
            }
        }
        selected[cur] = -1.0;
        for j in 0..k {
            val[j] += selected[j];
        }
    }
    out
}

/// Final predictions of every center agent from the last decoder layer.
pub fn final_predictions<B: Backend>(
    out: &MtrOutput<B>,
    n_modes: usize,
    thresh: f64,
) -> Vec<FinalPrediction> {
    let last = out
        .layers
        .last()
        .expect("final_predictions: no decoder layer");
    let [b, k, t, c] = last.trajs.dims();
    let probs = last.scores.softmax(1).to_vec_f32();
    let trajs = last.trajs.to_vec_f32();
    (0..b)
        .map(|i| {
            let tr = &trajs[i * k * t * c..(i + 1) * k * t * c];
            let xy = |q: usize, s: usize| [tr[(q * t + s) * c], tr[(q * t + s) * c + 1]];
            let goals: Vec<[f32; 2]> = (0..k).map(|q| xy(q, t - 1)).collect();
            let sc = &probs[i * k..(i + 1) * k];
            let picks = nms_top_modes(sc, &goals, n_modes, thresh as f32);
            FinalPrediction {
                modes: picks
                    .into_iter()
                    .map(|q| (sc[q], (0..t).map(|s| xy(q, s)).collect()))
                    .collect(),
            }
        })
        .collect()
}

/// Agent frame -> world frame for a center agent at `(x, y, heading)`.
pub fn to_world(p: [f32; 2], x: f32, y: f32, heading: f32) -> [f32; 2] {
    let (s, c) = heading.sin_cos();
    [p[0] * c - p[1] * s + x, p[0] * s + p[1] * c + y]
}

/// The batch's predictions as one `ChallengeScenarioPredictions` per scene (world frame, scores
/// normalised to sum 1).
pub fn to_submission(
    batch: &MtrBatch,
    preds: &[FinalPrediction],
) -> Result<Vec<ChallengeScenarioPredictions>, SubmissionError> {
    assert_eq!(
        preds.len(),
        batch.num_center(),
        "to_submission: {} predictions for {} center agents",
        preds.len(),
        batch.num_center()
    );
    let w = &batch.center_objects_world;
    let sd = w.shape[1];
    let mut out = Vec::with_capacity(batch.batch_sample_count.len());
    let mut i = 0;
    for (scene, &n) in batch.batch_sample_count.iter().enumerate() {
        let mut predictions = Vec::with_capacity(n);
        for _ in 0..n {
            let st = &w.data[i * sd..(i + 1) * sd];
            let (x, y, heading) = (st[0], st[1], st[6]);
            let total: f32 = preds[i].modes.iter().map(|m| m.0).sum::<f32>().max(1e-12);
            let modes: Vec<(f32, Vec<[f32; 2]>)> = preds[i]
                .modes
                .iter()
                .map(|(s, tr)| {
                    (
                        s / total,
                        tr.iter().map(|&p| to_world(p, x, y, heading)).collect(),
                    )
                })
                .collect();
            predictions.push(single_object_prediction_10hz(
                batch.center_objects_id[i],
                &modes,
            )?);
            i += 1;
        }
        out.push(ChallengeScenarioPredictions {
            scenario_id: batch.scenario_ids[scene].clone(),
            prediction: Some(PredictionPayload::SinglePredictions(PredictionSet {
                predictions,
            })),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nms_suppresses_close_goals_and_fills_with_suppressed() {
        // Goals: q0 (0,0) s .4, q1 (1,0) s .3 (within 2.5 m of q0), q2 (10,0) s .2, q3 (11,0) s .1.
        let scores = [0.4, 0.3, 0.2, 0.1];
        let goals = [[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [11.0, 0.0]];
        assert_eq!(nms_top_modes(&scores, &goals, 2, 2.5), vec![0, 2]);
        // Asking for 3: after q0 and q2 everything left is suppressed (value 0); MTR's argmax
        // returns the first zero in score order, q1.
        assert_eq!(nms_top_modes(&scores, &goals, 3, 2.5), vec![0, 2, 1]);
        // Far-apart goals: plain score order.
        let far = [[0.0, 0.0], [5.0, 0.0], [10.0, 0.0], [15.0, 0.0]];
        assert_eq!(
            nms_top_modes(&[0.1, 0.4, 0.3, 0.2], &far, 4, 2.5),
            vec![1, 2, 3, 0]
        );
    }

    #[test]
    fn world_transform_rotates_then_translates() {
        let p = to_world([1.0, 0.0], 10.0, 20.0, std::f32::consts::FRAC_PI_2);
        assert!((p[0] - 10.0).abs() < 1e-6 && (p[1] - 21.0).abs() < 1e-6);
    }
}
