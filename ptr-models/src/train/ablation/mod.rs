//! The paper's ablation studies (seed paper, "Ablation Study", Tables IV and V) as data: the rows
//! as component configs (`rows`), each run's metrics and the rows' statistics over seeds with each
//! component's effect against the seed spread (`summary`), and the chart (`chart`). The runs
//! themselves (training, resuming, evaluating) are `examples/examples/ablate.rs`.

pub mod chart;
pub mod rows;
pub mod summary;

pub use chart::draw_ablation_chart;
pub use rows::{ablation_rows, AblationRow, AblationTable};
pub use summary::{run_metrics, summarise, AblationSummary, RunFailure, RunResult, Spread};
