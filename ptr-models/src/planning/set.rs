//! A model's list of planning components ([`Components`]) and its serde config
//! ([`ComponentsConfig`], saved in the model config and so in every checkpoint).
//!
//! Composition rules (each seam of `seams.rs`): agent input channels, token sets, branch outputs
//! and head channels are concatenated in list order; center features and query initialisations
//! are folded in list order (each component sees the previous one's result); loss terms are
//! collected; each component's parameters live under its name (`<model path>.commands.*`). An
//! empty list computes the base model's expressions exactly.

use ptr_core::nn::{join_path, Module, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

use super::collision::{CollisionConfig, CollisionLoss};
use super::commands::{CommandComponent, CommandsConfig};
use super::dynamics::{DynamicsConfig, DynamicsLoss};
use super::lanes::{PolylineShape, ReachableLanesComponent, ReachableLanesConfig};
use super::seams::{
    BranchQuery, CenterAgents, ComponentInputs, LossTerm, LossView, PlanningComponent, QueryInit,
    TokenSet,
};
use crate::train::TrainContext;

/// A bad component list or config; names the component and the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ComponentError {
    #[error("component `{component}`: {field}: {msg}")]
    Config {
        component: &'static str,
        field: &'static str,
        msg: String,
    },
    #[error("component `{0}` is listed twice")]
    Duplicate(&'static str),
}

/// The widths and tables of the host model a component is built for.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelWidths {
    /// Scene encoder width (agent and token features).
    pub encoder: usize,
    /// Decoder query width.
    pub decoder: usize,
    /// Queries per agent.
    pub queries: usize,
    /// Decoder layers, their heads and dropout.
    pub decoder_layers: usize,
    pub decoder_heads: usize,
    pub decoder_dropout: f64,
    /// Width of the decoder's map cross-attention branch.
    pub map_decoder: usize,
    /// Shape of the model's map PointNet.
    pub map_polyline: PolylineShape,
    /// The intention points of the vehicle manoeuvres (`Command::VEHICLE_MANOEUVRES` order), when
    /// the model's intention points have them.
    pub vehicle_command_points: Option<[Vec<[f32; 2]>; 4]>,
}

/// One component's config, tagged by its name: `{"commands": {"strategy": "preset"}}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ComponentConfig {
    Commands(CommandsConfig),
    Collision(CollisionConfig),
    ReachableLanes(ReachableLanesConfig),
    Dynamics(DynamicsConfig),
}

impl ComponentConfig {
    pub fn name(&self) -> &'static str {
        match self {
            ComponentConfig::Commands(_) => "commands",
            ComponentConfig::Collision(_) => "collision",
            ComponentConfig::ReachableLanes(_) => "reachable_lanes",
            ComponentConfig::Dynamics(_) => "dynamics",
        }
    }

    /// The extra per-step head channels the built component adds (its
    /// `PlanningComponent::head_channels`), known from the config (learning-rate groups).
    pub fn head_channels(&self) -> usize {
        match self {
            ComponentConfig::Dynamics(_) => super::dynamics::HEAD_CHANNELS,
            ComponentConfig::Commands(_)
            | ComponentConfig::Collision(_)
            | ComponentConfig::ReachableLanes(_) => 0,
        }
    }
}

/// The enabled components, in order (empty: the base model).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ComponentsConfig(pub Vec<ComponentConfig>);

impl ComponentsConfig {
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The config of the command component, when enabled.
    pub fn commands(&self) -> Option<&CommandsConfig> {
        self.0.iter().find_map(|c| match c {
            ComponentConfig::Commands(x) => Some(x),
            _ => None,
        })
    }

    /// The config of the reachable-lanes component, when enabled.
    pub fn reachable_lanes(&self) -> Option<&ReachableLanesConfig> {
        self.0.iter().find_map(|c| match c {
            ComponentConfig::ReachableLanes(x) => Some(x),
            _ => None,
        })
    }

    /// Each component at most once, each config valid for the model.
    pub fn validate(&self, w: &ModelWidths) -> Result<(), ComponentError> {
        let mut seen = Vec::new();
        for c in &self.0 {
            if seen.contains(&c.name()) {
                return Err(ComponentError::Duplicate(c.name()));
            }
            seen.push(c.name());
            match c {
                ComponentConfig::Commands(x) => x.validate(w)?,
                ComponentConfig::Collision(x) => x.validate()?,
                ComponentConfig::ReachableLanes(x) => x.validate(w)?,
                ComponentConfig::Dynamics(x) => x.validate()?,
            }
        }
        Ok(())
    }

    /// The components, seeded from `rng` in list order.
    pub fn init<B: Backend>(
        &self,
        w: &ModelWidths,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> Result<Components<B>, ComponentError> {
        self.validate(w)?;
        let items = self
            .0
            .iter()
            .map(|c| {
                Ok(match c {
                    ComponentConfig::Commands(x) => {
                        Component::Commands(Box::new(x.init(w, device, rng)?))
                    }
                    ComponentConfig::Collision(x) => Component::Collision(x.init()?),
                    ComponentConfig::ReachableLanes(x) => {
                        Component::ReachableLanes(Box::new(x.init(w, device, rng)?))
                    }
                    ComponentConfig::Dynamics(x) => Component::Dynamics(x.init()?),
                })
            })
            .collect::<Result<_, ComponentError>>()?;
        Ok(Components { items })
    }
}

/// One built component (boxed where large: the list is walked, not stored in bulk).
#[derive(Clone, Debug)]
pub enum Component<B: Backend> {
    Commands(Box<CommandComponent<B>>),
    Collision(CollisionLoss<B>),
    ReachableLanes(Box<ReachableLanesComponent<B>>),
    Dynamics(DynamicsLoss<B>),
}

/// Calls `$f` on the component inside any variant.
macro_rules! each {
    ($c:expr, $x:ident => $f:expr) => {
        match $c {
            Component::Commands($x) => $f,
            Component::Collision($x) => $f,
            Component::ReachableLanes($x) => $f,
            Component::Dynamics($x) => $f,
        }
    };
}

impl<B: Backend> Component<B> {
    fn name(&self) -> &'static str {
        each!(self, x => x.name())
    }
}

/// A model's planning components (see the module docs for the composition rules).
#[derive(Clone, Debug)]
pub struct Components<B: Backend> {
    pub items: Vec<Component<B>>,
}

impl<B: Backend> Default for Components<B> {
    fn default() -> Self {
        Components { items: Vec::new() }
    }
}

impl<B: Backend> Components<B> {
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
    pub fn names(&self) -> Vec<&'static str> {
        self.items.iter().map(Component::name).collect()
    }
}

impl<B: Backend> Module<B> for Components<B> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        for c in &self.items {
            let p = join_path(prefix, c.name());
            each!(c, x => x.visit(&p, v));
        }
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        for c in &mut self.items {
            let p = join_path(prefix, c.name());
            each!(c, x => x.visit_mut(&p, v));
        }
    }
}

impl<B: Backend> PlanningComponent<B> for Components<B> {
    fn name(&self) -> &'static str {
        "components"
    }

    fn agent_input_channels(&self) -> usize {
        self.items
            .iter()
            .map(|c| each!(c, x => x.agent_input_channels()))
            .sum()
    }

    fn agent_inputs(&self, inputs: &ComponentInputs<'_, B>) -> Option<Tensor<B, 4>> {
        let parts: Vec<Tensor<B, 4>> = self
            .items
            .iter()
            .filter(|c| each!(c, x => x.agent_input_channels()) > 0)
            .filter_map(|c| each!(c, x => x.agent_inputs(inputs)))
            .collect();
        match parts.len() {
            0 => None,
            1 => parts.into_iter().next(),
            _ => Some(Tensor::cat(&parts, 3)),
        }
    }

    fn num_token_sets(&self) -> usize {
        self.items
            .iter()
            .map(|c| each!(c, x => x.num_token_sets()))
            .sum()
    }

    fn token_sets(&self, inputs: &ComponentInputs<'_, B>) -> Vec<TokenSet<B>> {
        let mut out = Vec::new();
        for c in &self.items {
            let sets = each!(c, x => x.token_sets(inputs));
            let want = each!(c, x => x.num_token_sets());
            assert_eq!(
                sets.len(),
                want,
                "component `{}` returned {} token sets, declared {want}",
                c.name(),
                sets.len()
            );
            out.extend(sets);
        }
        out
    }

    fn center_feature(&self, feature: Tensor<B, 2>, center: &CenterAgents<'_>) -> Tensor<B, 2> {
        self.items
            .iter()
            .fold(feature, |f, c| each!(c, x => x.center_feature(f, center)))
    }

    fn init_queries(&self, init: QueryInit<B>, center: &CenterAgents<'_>) -> QueryInit<B> {
        self.items
            .iter()
            .fold(init, |q, c| each!(c, x => x.init_queries(q, center)))
    }

    fn branch_width(&self) -> usize {
        self.items
            .iter()
            .map(|c| each!(c, x => x.branch_width()))
            .sum()
    }

    fn branch(&self, query: &BranchQuery<'_, B>) -> Option<Tensor<B, 3>> {
        let mut parts = Vec::new();
        let mut start = 0;
        for c in &self.items {
            let n = each!(c, x => x.num_token_sets());
            let own = BranchQuery {
                tokens: &query.tokens[start..start + n],
                ..*query
            };
            start += n;
            if each!(c, x => x.branch_width()) > 0 {
                if let Some(t) = each!(c, x => x.branch(&own)) {
                    parts.push(t);
                }
            }
        }
        match parts.len() {
            0 => None,
            1 => parts.into_iter().next(),
            _ => Some(Tensor::cat(&parts, 2)),
        }
    }

    fn head_channels(&self) -> usize {
        self.items
            .iter()
            .map(|c| each!(c, x => x.head_channels()))
            .sum()
    }

    fn losses(&self, view: &LossView<'_, B>, ctx: &TrainContext) -> Vec<LossTerm<B>> {
        let mut out = Vec::new();
        let mut start = 0;
        for c in &self.items {
            let e = each!(c, x => x.head_channels());
            let own = LossView {
                positions: view.positions.clone(),
                extra: view
                    .extra
                    .iter()
                    .map(|t| t.as_ref().filter(|_| e > 0).map(|t| t.narrow(3, start, e)))
                    .collect(),
                scores: view.scores.clone(),
                center_size: view.center_size.clone(),
                center_future: view.center_future,
                center_future_valid: view.center_future_valid,
                agents_future: view.agents_future,
                agents_future_valid: view.agents_future_valid,
                agents_size: view.agents_size.clone(),
                agents_heading: view.agents_heading.clone(),
                dt: view.dt,
                center: view.center,
            };
            start += e;
            out.extend(each!(c, x => x.losses(&own, ctx)));
        }
        out
    }

    fn reseed(&mut self, rng: &mut StdRng) {
        for c in &mut self.items {
            each!(c, x => x.reseed(rng));
        }
    }
}
