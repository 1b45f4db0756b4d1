//! ptr-models: everything about motion — scenarios, features, layers, models, losses, metrics, training.

pub mod features;
pub mod metrics;
pub mod scenario;
pub mod viz;
