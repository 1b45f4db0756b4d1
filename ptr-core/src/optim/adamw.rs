//! AdamW with PyTorch semantics (`torch.optim.AdamW`, amsgrad off): decoupled weight decay
//! `p -= lr * wd * p`, then Adam with bias correction,
//! `p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`. State is kept per parameter path
//! and saves to / loads from safetensors (`exp_avg.<path>`, `exp_avg_sq.<path>`, steps and config
//! in the metadata). A load rejects a misspelt or missing config key and a non-finite moment.

use crate::autodiff::{AutodiffBackend, Gradients};
use crate::backend::Backend;
use crate::nn::{Module, Param, ParamVisitorMut};
use crate::record::{
    check_finite, parse_config, read_safetensors, write_safetensors, HostTensor, RecordError,
    TensorFile,
};
use crate::tensor::Tensor;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Every field is required when read back (`AdamW::load`): a state file always has all four.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdamWConfig {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

impl Default for AdamWConfig {
    /// PyTorch's defaults except weight decay 0.01 (also PyTorch's AdamW default).
    fn default() -> Self {
        AdamWConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.01,
        }
    }
}

/// Moments of one parameter (flattened) and its step count.
#[derive(Clone, Debug)]
pub struct AdamState<B: Backend> {
    pub step: u64,
    pub exp_avg: Tensor<B, 1>,
    pub exp_avg_sq: Tensor<B, 1>,
}

/// The optimiser; `B` is the autodiff backend the model trains on.
#[derive(Clone, Debug)]
pub struct AdamW<B: AutodiffBackend> {
    pub config: AdamWConfig,
    pub state: BTreeMap<String, AdamState<B::Inner>>,
}

impl<B: AutodiffBackend> AdamW<B> {
    pub fn new(config: AdamWConfig) -> Self {
        AdamW {
            config,
            state: BTreeMap::new(),
        }
    }

    /// One update of every parameter of `model` that has a gradient in `grads`, at learning rate
    /// `lr`. Updated parameters stay gradient leaves. Returns how many were updated.
    pub fn step<M: Module<B>>(
        &mut self,
        lr: f64,
        model: &mut M,
        grads: &Gradients<B::Inner>,
    ) -> usize {
        let mut v = Step::<B> {
            opt: self,
            lr,
            grads,
            updated: 0,
        };
        model.visit_mut("", &mut v);
        v.updated
    }

    /// Saves the state (atomically).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), RecordError> {
        let mut file = TensorFile::default();
        let mut steps = BTreeMap::new();
        for (k, s) in &self.state {
            file.tensors
                .insert(format!("exp_avg.{k}"), HostTensor::from_tensor(&s.exp_avg));
            file.tensors.insert(
                format!("exp_avg_sq.{k}"),
                HostTensor::from_tensor(&s.exp_avg_sq),
            );
            steps.insert(k.clone(), s.step);
        }
        let json = |e: serde_json::Error| RecordError::Json {
            path: path.as_ref().to_path_buf(),
            msg: e.to_string(),
        };
        file.metadata.insert("optimizer".into(), "adamw".into());
        file.metadata.insert(
            "config".into(),
            serde_json::to_string(&self.config).map_err(json)?,
        );
        file.metadata
            .insert("steps".into(), serde_json::to_string(&steps).map_err(json)?);
        write_safetensors(path, &file)
    }

    /// Loads a state saved by [`AdamW::save`] (config included).
    pub fn load(path: impl AsRef<Path>, device: &B::Device) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let file = read_safetensors(path)?;
        let bad = |key: &str, msg: &str| RecordError::Optim {
            path: path.to_path_buf(),
            key: key.to_string(),
            msg: msg.to_string(),
        };
        if file.metadata.get("optimizer").map(String::as_str) != Some("adamw") {
            return Err(bad("optimizer", "not an AdamW state file"));
        }
        let meta = |key: &str| file.metadata.get(key).ok_or_else(|| bad(key, "missing"));
        let config: AdamWConfig = parse_config(meta("config")?, path)?;
        let steps: BTreeMap<String, u64> = parse_config(meta("steps")?, path)?;
        let mut state = BTreeMap::new();
        for (k, step) in steps {
            let get = |name: &str| {
                let key = format!("{name}.{k}");
                let t = file.get(&key).ok_or_else(|| bad(&key, "missing tensor"))?;
                if t.shape.len() != 1 {
                    return Err(bad(&key, "expected a 1-D tensor"));
                }
                check_finite([(&key, t)], path)?;
                Ok(t.to_tensor::<B::Inner, 1>(device))
            };
            let exp_avg = get("exp_avg")?;
            let exp_avg_sq = get("exp_avg_sq")?;
            if exp_avg.dims() != exp_avg_sq.dims() {
                return Err(bad(&k, "moment shapes differ"));
            }
            state.insert(
                k,
                AdamState {
                    step,
                    exp_avg,
                    exp_avg_sq,
                },
            );
        }
        Ok(AdamW { config, state })
    }
}

struct Step<'a, B: AutodiffBackend> {
    opt: &'a mut AdamW<B>,
    lr: f64,
    grads: &'a Gradients<B::Inner>,
    updated: usize,
}

impl<B: AutodiffBackend> ParamVisitorMut<B> for Step<'_, B> {
    fn param<const D: usize>(&mut self, path: &str, p: &mut Param<B, D>) {
        let Some(g) = p.val().grad(self.grads) else {
            return;
        };
        let dims = p.dims();
        let n = p.val().numel();
        let c = &self.opt.config;
        let lr = self.lr;
        let x = p.val().inner().reshape([n]);
        let g = g.reshape([n]);
        let st = self
            .opt
            .state
            .entry(path.to_string())
            .or_insert_with(|| AdamState {
                step: 0,
                exp_avg: Tensor::zeros([n], &x.device()),
                exp_avg_sq: Tensor::zeros([n], &x.device()),
            });
        assert_eq!(
            st.exp_avg.dims(),
            [n],
            "AdamW: state of `{path}` has {:?} elements, parameter {dims:?}",
            st.exp_avg.dims()
        );
        st.step += 1;
        let t = st.step as f64;
        let x = x.mul_scalar(1.0 - lr * c.weight_decay);
        st.exp_avg = st
            .exp_avg
            .mul_scalar(c.beta1)
            .add(&g.mul_scalar(1.0 - c.beta1));
        st.exp_avg_sq = st
            .exp_avg_sq
            .mul_scalar(c.beta2)
            .add(&g.square().mul_scalar(1.0 - c.beta2));
        let bc1 = 1.0 - c.beta1.powf(t);
        let bc2 = 1.0 - c.beta2.powf(t);
        let denom = st
            .exp_avg_sq
            .sqrt()
            .div_scalar(bc2.sqrt())
            .add_scalar(c.eps);
        let x = x.sub(&st.exp_avg.div(&denom).mul_scalar(lr / bc1));
        p.set(Tensor::from_inner(x.reshape(dims)).require_grad());
        self.updated += 1;
    }
}
