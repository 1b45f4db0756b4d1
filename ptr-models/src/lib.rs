//! ptr-models: everything about motion — scenarios, features, layers, models, losses, metrics, training.

pub mod features;
pub mod fuzzing;
pub mod layers;
pub mod loss;
pub mod metrics;
pub mod models;
pub mod planning;
pub mod scenario;
pub mod train;
pub mod viz;
