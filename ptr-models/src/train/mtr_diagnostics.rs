//! Looks at a trained MTR beyond its metrics: a picture of its prediction on one scene (viz), and
//! a probe of how it treats stationary agents (does the query whose intention point is at the
//! agent's own position win, and how far from the agent its 8 s endpoint lands).

use std::path::Path;

use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::device::module_device;
use super::mtr_eval::{behaviour_subsets, predict_mtr, predicted_modes, MtrEvalError};
use crate::features::batch::collate;
use crate::features::sample::{build_sample, SampleConfig};
use crate::models::mtr::{Mtr, MtrHooks, MtrInput};
use crate::scenario::Scenario;
use crate::viz::{build_scene, SceneOptions, VizError};

#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    #[error(transparent)]
    Predict(#[from] MtrEvalError),
    #[error("scene {scenario_id} could not be featurised: {reason}")]
    NotFeaturised { scenario_id: String, reason: String },
    #[error(transparent)]
    Viz(#[from] VizError),
}

/// A picture (PNG or SVG by extension) of `scene` with the model's predicted modes, centred on the
/// first predicted agent.
pub fn draw_prediction<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    scene: &Scenario,
    sample: &SampleConfig,
    path: &Path,
) -> Result<(), DrawError> {
    let (batches, _, skipped) = predict_mtr(model, std::slice::from_ref(scene), sample, 1)?;
    let Some((batch, preds)) = batches.into_iter().next() else {
        return Err(DrawError::NotFeaturised {
            scenario_id: scene.scenario_id.clone(),
            reason: skipped
                .into_iter()
                .next()
                .map(|s| s.reason)
                .unwrap_or_default(),
        });
    };
    let mut opts = SceneOptions::default();
    opts.predictions = predicted_modes(&batch, &preds, scene);
    opts.focus_track = opts.predictions.first().map(|p| p.track_index);
    crate::viz::save(&build_scene(scene, &opts), path)?;
    Ok(())
}

/// The held-out stationary agents (of up to 16 scenes, eval mode): how often the query whose
/// intention point is nearest (0, 0) scores best, and the mean distance from (0, 0) and the mean
/// sigma_x of its 8 s endpoint, as one line; None without stationary agents.
pub fn stationary_probe<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    val: &[Scenario],
    sample: &SampleConfig,
) -> Option<String> {
    let subsets = behaviour_subsets(val);
    let scenes: Vec<Scenario> = subsets["stationary"].iter().take(16).cloned().collect();
    let mut rng = StdRng::seed_from_u64(0);
    let sample = &sample.for_components(&model.config.components);
    let samples: Vec<_> = scenes
        .iter()
        .filter_map(|s| build_sample(s, sample, &mut rng).ok())
        .collect();
    if samples.is_empty() {
        return None;
    }
    let batch = collate(&samples);
    let mut m = model.clone();
    m.set_training(false);
    let device = module_device(&m);
    let out = no_grad(|| m.forward(&MtrInput::<B>::from_batch(&batch, &device)));
    let last = out.layers.last()?;
    let [b, k, t, c] = last.trajs.dims();
    let p = last.scores.to_vec_f32();
    let tr = last.trajs.to_vec_f32();
    let pts = out.intention_points.to_vec_f32();
    let (mut top, mut dist, mut sx) = (0usize, 0f32, 0f32);
    for i in 0..b {
        let d = |q: usize| pts[(i * k + q) * 2].hypot(pts[(i * k + q) * 2 + 1]);
        let q0 = (0..k).min_by(|&x, &y| d(x).total_cmp(&d(y))).unwrap_or(0);
        let sc = &p[i * k..(i + 1) * k];
        top += usize::from(sc.iter().all(|&v| v <= sc[q0]));
        let e = &tr[((i * k + q0) * t + t - 1) * c..];
        dist += e[0].hypot(e[1]);
        sx += e[2].exp();
    }
    let n = b.max(1) as f32;
    Some(format!(
        "stationary agents ({b}): the query nearest (0, 0) scores best for {:.0} %; its 8 s endpoint is {:.2} m from (0, 0), sigma_x {:.2} m",
        100.0 * top as f32 / n,
        dist / n,
        sx / n
    ))
}
