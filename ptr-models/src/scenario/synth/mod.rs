//! The synthetic world (DESIGN.md section 5): a seeded generator of realistic WOMD-like scenarios in
//! the same `Scenario` type, so that every part of the project runs and learns without WOMD.
//!
//! - `geom`: vectors, polylines, curves.
//! - `road`: road network (grid and T intersections, 1-3 lanes per direction), lane graph, road
//!   lines and edges, crosswalks, stop signs, signal plans, sidewalks.
//! - `vehicles`: drivers (vehicles, cyclists): routes, IDM, lane changes.
//! - `pedestrians`: sidewalk walking and crosswalk crossing.
//! - `sim`: the 10 Hz traffic simulation with traffic rules.
//! - `assemble`: world -> Scenario (map features, signals, tracks, SDC, tracks_to_predict).
//! - `writer`: TFRecord shards; `stats`: realism statistics over scenarios.
//!
//! `generate(&cfg, seed)` is a pure function of its arguments: the same seed gives the same Scenario
//! (and byte-identical shards), on every platform, since all randomness comes from `scenario::rng`.

pub mod assemble;
pub mod geom;
pub mod pedestrians;
pub mod road;
pub mod sim;
pub mod stats;
pub mod vehicles;
pub mod writer;

pub use road::RoadConfig;
pub use sim::TrafficConfig;
pub use stats::{synth_stats, SynthStats};
pub use writer::write_dataset;

use super::rng::Rng;
use super::types::Scenario;

/// Configuration of the synthetic world.
#[derive(Debug, Clone)]
pub struct SynthConfig {
    pub road: RoadConfig,
    pub traffic: TrafficConfig,
    /// At most this many tracks_to_predict (WOMD: 8).
    pub max_tracks_to_predict: usize,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            road: RoadConfig::default(),
            traffic: TrafficConfig::default(),
            max_tracks_to_predict: 8,
        }
    }
}

impl SynthConfig {
    /// Lighter traffic (about half the agents) for quick tests and small training runs.
    pub fn light() -> Self {
        let mut c = Self::default();
        c.traffic.density = 0.5;
        c.traffic.max_vehicles = 24;
        c.traffic.max_pedestrians = 4;
        c.traffic.max_parked = 2;
        c
    }
}

/// One synthetic scenario, a pure function of `cfg` and `seed`.
pub fn generate(cfg: &SynthConfig, seed: u64) -> Scenario {
    let mut rng = Rng::new(seed);
    let net = road::Network::generate(&mut rng, &cfg.road);
    let mut world = sim::World::new(&net, cfg.traffic.clone(), &mut rng);
    world.run(&mut rng);
    assemble::assemble(&world, &mut rng, cfg.max_tracks_to_predict)
}

/// The seed of scenario `index` of a dataset with seed `seed`.
pub fn scenario_seed(seed: u64, index: usize) -> u64 {
    Rng::derive(seed, index as u64).next_u64()
}

/// `n` scenarios; scenario i is `generate(cfg, scenario_seed(seed, i))`, generated in parallel.
pub fn generate_dataset(cfg: &SynthConfig, n: usize, seed: u64) -> Vec<Scenario> {
    use rayon::prelude::*;
    (0..n)
        .into_par_iter()
        .map(|i| generate(cfg, scenario_seed(seed, i)))
        .collect()
}
