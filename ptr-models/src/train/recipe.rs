//! Named training recipes: the optimisation (learning rate, warm-up, schedule, learning-rate
//! groups), the batch and step budget, evaluation and data sizes of a training run, chosen by name
//! or read from a JSON file in one place ([`Recipe::named_or_file`]) instead of being picked by the
//! examples from the model config's name. The presets:
//!
//! - `quick`: the README's main job. The `tiny` MTR for 480 steps, batch 4, lr 5e-3 with 20 warm-up
//!   steps and a cosine decay over the 480 steps, the trajectory regressors' output rows at 20x
//!   the learning rate (`train::mtr::mtr_output_lr_groups`), a 170 s cap, evaluation every epoch
//!   on 40 held-out scenes, 48 map polylines, 240 / 120 synthetic scenes. lr 5e-3 and factor 20
//!   were the best of 3e-3 / 5e-3 / 1e-2 and 1 / 5 / 10 / 20 on the held-out scenes of seeds 0 and
//!   1 (MTR's 1e-4, tuned for 30 epochs of WOMD, barely moves a small model in a few hundred steps).
//! - `cpu`: a few minutes on a CPU. The `small` MTR, lr 1e-3 with 20 warm-up steps and MTR's step
//!   decay by epoch, output rows at 20x, batch 4, a 300 s cap, 64 polylines, 600 / 100 scenes.
//! - `mtr`: MTR's official optimisation (`reference/mtr.md` 5.1): the `full` model, AdamW lr 1e-4
//!   (weight decay 0.01), no warm-up, step decay 0.5 at epochs 22, 24, 26, 28 (floor 0.01),
//!   global-norm clip 1000, 30 epochs, batch 80 (10 per GPU on 8 GPUs), 768 polylines, no
//!   learning-rate groups, evaluation every epoch.
//! - `ptr`: the PTR paper's optimisation ("Experimental Setup"): `mtr`'s, with the step decay 0.5
//!   every 2 epochs from epoch 20 to 30 (milestones 20, 22, ..., 30) and 5 fine-tuning epochs after
//!   it (35 epochs). The losses' curriculum and the commands' visibility schedule are fractions of
//!   training (`models::ptr`, `planning::CommandVisibility::paper`), so they follow any budget.
//!
//! A recipe file is a JSON object of [`Recipe`]'s fields; fields left out take the `cpu` recipe's
//! values, unknown fields are errors naming the file and the key.

use std::path::{Path, PathBuf};

use ptr_core::optim::StepDecay;
use ptr_core::record::{load_config, RecordError};
use serde::{Deserialize, Serialize};

use super::trainer::{LrGroup, TrainerConfig};
use crate::features::batch::LoaderConfig;
use crate::features::sample::SampleConfig;
use crate::features::MtrFeatureConfig;
use crate::models::mtr::MtrConfig;

/// The learning-rate schedule of a recipe (times the linear warm-up).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Schedule {
    /// `lr * max(gamma^(milestones passed), min_factor)` by epoch (MTR).
    StepDecay {
        milestones: Vec<f64>,
        gamma: f64,
        min_factor: f64,
    },
    /// Cosine from `lr` to `lr * min_factor` over `steps` steps (warm-up included), then flat.
    Cosine { steps: u64, min_factor: f64 },
}

impl Schedule {
    /// MTR's step decay.
    pub fn mtr() -> Self {
        let s = StepDecay::mtr(1.0);
        Schedule::StepDecay {
            milestones: s.milestones,
            gamma: s.gamma,
            min_factor: s.min_factor,
        }
    }
}

/// A training recipe. Read strictly (unknown keys are errors); absent keys take the `cpu` preset's
/// values (`Default`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Recipe {
    /// The preset's name, or the file's (informational).
    pub name: String,
    /// Model config (a name of `MtrConfig::named` or a file) when the command line names none.
    pub model: String,
    pub lr: f64,
    pub weight_decay: f64,
    pub warmup_steps: u64,
    pub schedule: Schedule,
    /// Learning-rate factor of MTR's trajectory-regressor output rows
    /// (`train::mtr::mtr_output_lr_groups`); None: every parameter at `lr`.
    pub output_lr_factor: Option<f64>,
    pub grad_clip: f64,
    pub batch_size: usize,
    pub epochs: u64,
    pub max_steps: Option<u64>,
    /// Training time budget (seconds).
    pub max_seconds: Option<f64>,
    /// Evaluate every this many epochs (0: never) on the first `eval_scenes` held-out scenes.
    pub eval_every: u64,
    pub eval_scenes: usize,
    /// Map polylines per center agent (MTR: 768).
    pub polylines: usize,
    /// Synthetic training and held-out scenes when no data is given.
    pub train_scenes: usize,
    pub val_scenes: usize,
    pub log_every: u64,
    /// Also checkpoint every this many steps (0: only at each epoch's end and when the run stops);
    /// a week-long run over a whole split wants this, an epoch being days.
    pub checkpoint_every: u64,
}

impl Default for Recipe {
    fn default() -> Self {
        Self::cpu()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RecipeError {
    #[error("unknown recipe `{name}` (the presets are {}; or give a JSON file)", Recipe::NAMES.join(", "))]
    Unknown { name: String },
    #[error(transparent)]
    File(#[from] RecordError),
    #[error("recipe `{recipe}`: {key} = {value}: {why}")]
    Field {
        recipe: String,
        key: &'static str,
        value: String,
        why: &'static str,
    },
}

impl Recipe {
    pub const NAMES: [&'static str; 4] = ["quick", "cpu", "mtr", "ptr"];

    /// The `cpu` preset (module docs).
    pub fn cpu() -> Self {
        Recipe {
            name: "cpu".into(),
            model: "small".into(),
            lr: 1e-3,
            weight_decay: 0.01,
            warmup_steps: 20,
            schedule: Schedule::mtr(),
            output_lr_factor: Some(20.0),
            grad_clip: 1000.0,
            batch_size: 4,
            epochs: 1000,
            max_steps: None,
            max_seconds: Some(300.0),
            eval_every: 0,
            eval_scenes: 40,
            polylines: 64,
            train_scenes: 600,
            val_scenes: 100,
            log_every: 10,
            checkpoint_every: 0,
        }
    }

    /// The `quick` preset (module docs).
    pub fn quick() -> Self {
        Recipe {
            name: "quick".into(),
            model: "tiny".into(),
            lr: 5e-3,
            schedule: Schedule::Cosine {
                steps: 480,
                min_factor: StepDecay::mtr(1.0).min_factor,
            },
            max_steps: Some(480),
            max_seconds: Some(170.0),
            eval_every: 1,
            polylines: 48,
            train_scenes: 240,
            val_scenes: 120,
            ..Self::cpu()
        }
    }

    /// The `mtr` preset (module docs).
    pub fn mtr() -> Self {
        Recipe {
            name: "mtr".into(),
            model: "full".into(),
            lr: 1e-4,
            warmup_steps: 0,
            output_lr_factor: None,
            batch_size: 80,
            epochs: 30,
            max_seconds: None,
            eval_every: 1,
            polylines: 768,
            // An epoch of WOMD is hours on a CPU: checkpoint every few minutes of it too.
            checkpoint_every: 500,
            ..Self::cpu()
        }
    }

    /// The `ptr` preset (module docs).
    pub fn ptr() -> Self {
        Recipe {
            name: "ptr".into(),
            schedule: Schedule::StepDecay {
                milestones: vec![20.0, 22.0, 24.0, 26.0, 28.0, 30.0],
                gamma: 0.5,
                min_factor: 0.0,
            },
            epochs: 35,
            ..Self::mtr()
        }
    }

    /// A preset by name (`NAMES`).
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "quick" => Some(Self::quick()),
            "cpu" => Some(Self::cpu()),
            "mtr" => Some(Self::mtr()),
            "ptr" => Some(Self::ptr()),
            _ => None,
        }
    }

    /// The preset `s`, else the JSON file at path `s`. A string that is neither a preset nor an
    /// existing file is an unknown recipe when it does not look like a path (no `/`, no `.json`).
    pub fn named_or_file(s: &str) -> Result<Self, RecipeError> {
        if let Some(r) = Self::named(s) {
            return Ok(r);
        }
        let p = Path::new(s);
        if !p.exists() && !s.contains(std::path::MAIN_SEPARATOR) && !s.ends_with(".json") {
            return Err(RecipeError::Unknown { name: s.into() });
        }
        Self::load(p)
    }

    /// A recipe file (strict; absent keys from `cpu`; checked).
    pub fn load(path: &Path) -> Result<Self, RecipeError> {
        let r: Self = load_config(path)?;
        r.check()?;
        Ok(r)
    }

    /// `Ok` when every field is usable (a batch of 0 scenes or a NaN learning rate would only
    /// fail later, or loop); else the first field that is not.
    pub fn check(&self) -> Result<(), RecipeError> {
        let bad = |key, value: &dyn std::fmt::Display, why| {
            Err(RecipeError::Field {
                recipe: self.name.clone(),
                key,
                value: value.to_string(),
                why,
            })
        };
        for (key, v) in [
            ("batch_size", self.batch_size),
            ("polylines", self.polylines),
            ("train_scenes", self.train_scenes),
            ("val_scenes", self.val_scenes),
        ] {
            if v == 0 {
                return bad(key, &v, "must be at least 1");
            }
        }
        if self.epochs == 0 {
            return bad("epochs", &self.epochs, "must be at least 1");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", &self.lr, "must be finite and positive");
        }
        for (key, v) in [
            ("weight_decay", self.weight_decay),
            ("grad_clip", self.grad_clip),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(key, &v, "must be finite and >= 0");
            }
        }
        for (key, v) in [
            ("output_lr_factor", self.output_lr_factor),
            ("max_seconds", self.max_seconds),
        ] {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
                return bad(key, &v, "must be finite and positive");
            }
        }
        Ok(())
    }

    /// The features of the recipe's samples (`polylines` map polylines per center agent).
    pub fn sample_config(&self) -> SampleConfig {
        SampleConfig {
            mtr: MtrFeatureConfig {
                num_of_src_polylines: self.polylines,
                ..MtrFeatureConfig::default()
            },
            ..SampleConfig::default()
        }
    }

    /// The loader of the recipe's batches: one featurisation worker, two batches ahead (what
    /// `train_mtr` has always used).
    pub fn loader_config(&self, seed: u64) -> LoaderConfig {
        LoaderConfig {
            batch_size: self.batch_size,
            seed,
            workers: 1,
            prefetch: 2,
            ..LoaderConfig::default()
        }
    }

    /// The learning-rate groups of the recipe for an MTR built from `cfg`.
    pub fn mtr_lr_groups(&self, cfg: &MtrConfig) -> Vec<LrGroup> {
        self.output_lr_factor
            .map(|f| super::mtr::mtr_output_lr_groups(cfg, f))
            .unwrap_or_default()
    }

    /// The trainer's settings for this recipe (`lr_multipliers` from the caller, e.g.
    /// [`Recipe::mtr_lr_groups`]; checkpoints and the log under `out_dir`).
    pub fn trainer_config(
        &self,
        seed: u64,
        out_dir: Option<PathBuf>,
        lr_multipliers: Vec<LrGroup>,
    ) -> TrainerConfig {
        let mut c = TrainerConfig {
            epochs: self.epochs,
            lr: self.lr,
            weight_decay: self.weight_decay,
            grad_clip: self.grad_clip,
            warmup_steps: self.warmup_steps,
            seed,
            log_every: self.log_every,
            checkpoint_every: self.checkpoint_every,
            eval_every: self.eval_every,
            max_steps: self.max_steps,
            max_seconds: self.max_seconds,
            out_dir,
            lr_multipliers,
            ..TrainerConfig::default()
        };
        match &self.schedule {
            Schedule::StepDecay {
                milestones,
                gamma,
                min_factor,
            } => {
                c.lr_milestones = milestones.clone();
                c.lr_gamma = *gamma;
                c.lr_min_factor = *min_factor;
                c.cosine_steps = None;
            }
            Schedule::Cosine { steps, min_factor } => {
                c.cosine_steps = Some(*steps);
                c.lr_min_factor = *min_factor;
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> String {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    }

    #[test]
    fn presets_resolve_by_name() {
        for n in Recipe::NAMES {
            assert_eq!(Recipe::named_or_file(n).unwrap().name, n);
        }
        // `quick` is the README's main job exactly.
        let q = Recipe::quick();
        let t = q.trainer_config(0, None, Vec::new());
        assert_eq!(
            (q.model.as_str(), q.batch_size, q.polylines, q.eval_scenes),
            ("tiny", 4, 48, 40)
        );
        assert_eq!(
            (t.lr, t.warmup_steps, t.cosine_steps),
            (5e-3, 20, Some(480))
        );
        assert_eq!(
            (t.max_steps, t.max_seconds, t.eval_every),
            (Some(480), Some(170.0), 1)
        );
        assert_eq!(q.output_lr_factor, Some(20.0));
        // Warm-up: step 0 at 1/20 of the (cosine's full) lr; then half-way down at step 240.
        assert!((t.lr_at_step(0, 0) - 5e-3 / 20.0).abs() < 1e-12);
        let mid = 5e-3 * (0.01 + 0.99 * 0.5);
        assert!((t.lr_at_step(0, 240) - mid).abs() < 1e-12);
        // MTR's: step decay by epoch, no warm-up, no groups.
        let m = Recipe::mtr().trainer_config(0, None, Vec::new());
        assert_eq!((m.lr, m.warmup_steps, m.cosine_steps), (1e-4, 0, None));
        assert_eq!(m.lr_milestones, TrainerConfig::default().lr_milestones);
        assert!(Recipe::mtr().mtr_lr_groups(&MtrConfig::tiny()).is_empty());
        assert!(!Recipe::cpu().mtr_lr_groups(&MtrConfig::tiny()).is_empty());
        // PTR's: x0.5 every 2 epochs from 20 to 30, then 5 fine-tuning epochs at 1/64.
        let p = Recipe::ptr();
        let t = p.trainer_config(0, None, Vec::new());
        assert_eq!((p.epochs, t.lr, t.warmup_steps), (35, 1e-4, 0));
        let at = |epoch: u64| t.lr_at_step(epoch, 0) / 1e-4;
        assert_eq!(
            [at(19), at(20), at(22), at(29), at(30), at(34)],
            [1.0, 0.5, 0.25, 1.0 / 32.0, 1.0 / 64.0, 1.0 / 64.0]
        );
    }

    #[test]
    fn a_file_overrides_the_cpu_preset_and_is_read_strictly() {
        let tmp = tempfile::tempdir().unwrap();
        let f = write(
            tmp.path(),
            "r.json",
            r#"{"name": "mine", "lr": 0.002, "schedule": {"kind": "cosine", "steps": 100, "min_factor": 0.1}}"#,
        );
        let r = Recipe::named_or_file(&f).unwrap();
        assert_eq!((r.name.as_str(), r.lr), ("mine", 0.002));
        assert_eq!(
            r.schedule,
            Schedule::Cosine {
                steps: 100,
                min_factor: 0.1
            }
        );
        assert_eq!(r.batch_size, Recipe::cpu().batch_size);
        // A preset written out reads back as itself.
        let q = write(
            tmp.path(),
            "q.json",
            &serde_json::to_string(&Recipe::quick()).unwrap(),
        );
        assert_eq!(Recipe::named_or_file(&q).unwrap(), Recipe::quick());

        let typo = write(tmp.path(), "typo.json", r#"{"warmup_step": 5}"#);
        let msg = Recipe::named_or_file(&typo).unwrap_err().to_string();
        assert!(
            msg.contains("typo.json") && msg.contains("unknown field `warmup_step`"),
            "{msg}"
        );
        let inner = write(
            tmp.path(),
            "inner.json",
            r#"{"schedule": {"kind": "cosine", "step": 100, "min_factor": 0.1}}"#,
        );
        let msg = Recipe::named_or_file(&inner).unwrap_err().to_string();
        assert!(
            msg.contains("inner.json") && msg.contains("schedule") && msg.contains("`step`"),
            "{msg}"
        );
    }

    #[test]
    fn an_unknown_name_is_an_error_naming_it() {
        let msg = Recipe::named_or_file("quik").unwrap_err().to_string();
        assert!(
            msg.contains("unknown recipe `quik`") && msg.contains("quick, cpu, mtr"),
            "{msg}"
        );
        // A path that does not exist is a file error naming it.
        let msg = Recipe::named_or_file("/nonexistent/recipe.json")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("/nonexistent/recipe.json"), "{msg}");
    }
}
