//! PTR's planning components as model-neutral plug-ins (DESIGN.md section 6, "The planning
//! components"; the paper's claim that its modifications are architecture-agnostic).
//!
//! - `seams`: the [`PlanningComponent`] trait (query initialisation, agent input channels, extra
//!   token sets, center-feature fusion, an extra decoder branch, extra head channels, extra loss
//!   terms) and the model-neutral types it speaks ([`TokenSet`], [`QueryInit`], [`LossView`], ...);
//! - `set`: [`Components`], a model's ordered list of components, and its serde
//!   [`ComponentsConfig`] (saved in the model config, hence in checkpoints);
//! - `schedule`: weights and probabilities as functions of training progress ([`LossWeight`],
//!   [`Ramp`]);
//! - `commands`: high-level commands ([`CommandComponent`]);
//! - `collision`: the collision loss of paper eq. 1 ([`CollisionLoss`]);
//! - `dynamics`: the dynamics (kinematic consistency) loss of paper eq. 2 ([`DynamicsLoss`]);
//! - `lanes`: reachable lanes (lane tokens in the scene encoder, a lane cross-attention branch
//!   per decoder layer; [`ReachableLanesComponent`]).
//!
//! A model takes components through a small adapter that maps its tensors to the seams' types
//! (MTR: `models::mtr::hooks`). A second model (GameFormer-lite) implements the same adapter:
//! it calls `agent_inputs` where it builds its agent features, `token_sets` where its encoder
//! concatenates tokens, `center_feature` and `init_queries` where its decoder starts, `branch` in
//! each decoder level, sizes its heads with `head_channels`, and hands a [`LossView`] of its
//! predictions to `losses`. The components themselves do not change.

pub mod collision;
pub mod commands;
pub mod dynamics;
pub mod lanes;
pub mod schedule;
pub mod seams;
pub mod set;

pub use collision::{CollisionConfig, CollisionLoss};
pub use commands::{CommandComponent, CommandStrategy, CommandVisibility, CommandsConfig};
pub use dynamics::{DynamicsConfig, DynamicsLoss};
pub use lanes::{PolylineShape, ReachableLanesComponent, ReachableLanesConfig};
pub use schedule::{LossWeight, Ramp};
pub use seams::{
    BranchQuery, CenterAgents, ComponentInputs, LossTerm, LossView, PlanningComponent, QueryInit,
    TokenSet,
};
pub use set::{
    Component, ComponentConfig, ComponentError, Components, ComponentsConfig, ModelWidths,
};
