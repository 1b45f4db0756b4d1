//! AdamW with PyTorch semantics (`torch.optim.AdamW`, amsgrad off): decoupled weight decay
//! `p -= lr * wd * p`, then Adam with bias correction,
//! `p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`, one fused backend op per
//! parameter (`Backend::float_adamw_update`). State is kept per parameter path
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
        // Like the weights: a non-finite moment is refused rather than written.
        check_finite(&file.tensors, path.as_ref())?;
        write_safetensors(path, &file)
    }

    /// Loads a state saved by [`AdamW::save`] (config included).
    pub fn load(path: impl AsRef<Path>, device: &B::Device) -> Result<Self, RecordError> {
        let path = path.as_ref();
        Self::from_file(&read_safetensors(path)?, path, device)
    }

    /// The state held by a parsed state file (`path` names it in errors).
    pub fn from_file(
        file: &TensorFile,
        path: &Path,
        device: &B::Device,
    ) -> Result<Self, RecordError> {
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

/// The scalars of one AdamW update of one parameter (its step count `t` >= 1 included).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamWHyper {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
    pub step: u64,
}

impl AdamWHyper {
    /// `(1 - lr wd, lr / (1 - b1^t), 1 / sqrt(1 - b2^t))`: the decay factor, the step size and
    /// the second moment's bias correction.
    pub fn factors(&self) -> (f64, f64, f64) {
        let t = self.step as f64;
        (
            1.0 - self.lr * self.weight_decay,
            self.lr / (1.0 - self.beta1.powf(t)),
            1.0 / (1.0 - self.beta2.powf(t)).sqrt(),
        )
    }
}

/// The AdamW update of `Backend::float_adamw_update` in elementwise primitives (PyTorch's order:
/// decay, moments, `p - step * m / (sqrt(v) * bc2 + eps)`).
pub fn composite_update<B: Backend>(
    p: B::FloatPrim,
    g: B::FloatPrim,
    m: B::FloatPrim,
    v: B::FloatPrim,
    h: &AdamWHyper,
) -> (B::FloatPrim, B::FloatPrim, B::FloatPrim) {
    let (p, g, m, v) = (
        Tensor::<B, 1>::from_primitive(p),
        Tensor::<B, 1>::from_primitive(g),
        Tensor::<B, 1>::from_primitive(m),
        Tensor::<B, 1>::from_primitive(v),
    );
    let (decay, step, bc2) = h.factors();
    let p = p.mul_scalar(decay);
    let m = m.mul_scalar(h.beta1).add(&g.mul_scalar(1.0 - h.beta1));
    let v = v
        .mul_scalar(h.beta2)
        .add(&g.square().mul_scalar(1.0 - h.beta2));
    let denom = v.sqrt().mul_scalar(bc2).add_scalar(h.eps);
    let p = p.sub(&m.div(&denom).mul_scalar(step));
    (p.into_primitive(), m.into_primitive(), v.into_primitive())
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
        let h = AdamWHyper {
            lr,
            beta1: c.beta1,
            beta2: c.beta2,
            eps: c.eps,
            weight_decay: c.weight_decay,
            step: st.step,
        };
        // The moments are moved into the update (not cloned), so a backend can update them in
        // place.
        let empty = || Tensor::<B::Inner, 1>::zeros([0], &x.device());
        let m = std::mem::replace(&mut st.exp_avg, empty()).into_primitive();
        let v = std::mem::replace(&mut st.exp_avg_sq, empty()).into_primitive();
        let (x, m, v) = <B::Inner as Backend>::float_adamw_update(
            x.into_primitive(),
            g.into_primitive(),
            m,
            v,
            &h,
        );
        st.exp_avg = Tensor::from_primitive(m);
        st.exp_avg_sq = Tensor::from_primitive(v);
        let x = Tensor::<B::Inner, 1>::from_primitive(x);
        p.set(Tensor::from_inner(x.reshape(dims)).require_grad());
        self.updated += 1;
    }
}
