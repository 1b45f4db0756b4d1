//! The PlanTRansformer (paper, "Scene Encoding", "Future Decoding", "Learning Process"; DESIGN.md
//! sections 5 and 6) as an MTR config plus every planning component: a PTR config is an
//! [`MtrConfig`] whose `components` list is
//! `[commands (preset), reachable_lanes, collision, dynamics]`, so a PTR model is an `Mtr` with
//! those extensions, saved and loaded like any MTR checkpoint (the list is part of its config), and
//! a PTR config with the list emptied is MTR.
//!
//! Values the paper gives: lambda_col = lambda_dyn = 0.5 and both losses on after 10 of 35 epochs
//! (here as a fraction of training, 10/35, a step); commands embedded with the Preset strategy
//! (the paper's proposal, Table V); N_l = 192 reachable lanes (`ReachableLaneConfig`). The paper
//! states L = 128 collected map polylines; MTR's official decoder collects 256 base + 128 waypoint
//! polylines (384). We keep MTR's official counts in every PTR config, reading the paper's L as
//! the waypoint-collected set (128 in both), so that PTR with the components off is exactly MTR.
//! The commands' visibility schedule (90 % -> 10 %) belongs to the data, not the model: see
//! `planning::CommandVisibility::paper` and `train::recipe`.

use super::mtr::MtrConfig;
use crate::planning::{
    CollisionConfig, CommandsConfig, ComponentConfig, ComponentsConfig, DynamicsConfig, LossWeight,
    ReachableLanesConfig,
};

/// The curriculum start of the collision and dynamics losses (paper: after 10 of 35 epochs).
pub const LOSS_CURRICULUM_START: f64 = 10.0 / 35.0;

/// The PTR names: `full`, `small`, `tiny` (the MTR widths of the same name).
pub const NAMES: [&str; 3] = ["full", "small", "tiny"];

/// Every PTR component with the paper's values (module docs).
pub fn ptr_components() -> ComponentsConfig {
    let late = |w: f64| LossWeight {
        weight: w,
        on_from: LOSS_CURRICULUM_START,
        ramp: 0.0,
    };
    ComponentsConfig(vec![
        ComponentConfig::Commands(CommandsConfig::default()),
        ComponentConfig::ReachableLanes(ReachableLanesConfig::default()),
        ComponentConfig::Collision(CollisionConfig {
            weight: late(0.5),
            ..CollisionConfig::default()
        }),
        ComponentConfig::Dynamics(DynamicsConfig {
            weight: late(0.5),
            ..DynamicsConfig::default()
        }),
    ])
}

/// `base` with every PTR component (its name prefixed `ptr-`).
pub fn ptr_config(base: MtrConfig) -> MtrConfig {
    let mut c = base;
    c.name = format!("ptr-{}", c.name);
    c.components = ptr_components();
    c
}

/// The PTR config on the MTR widths `name` (`NAMES`, and `official-small` so that an official MTR
/// state_dict can run through the PTR path with the components off; `ptr-full` etc. are accepted
/// too).
pub fn named(name: &str) -> Option<MtrConfig> {
    let base = name.strip_prefix("ptr-").unwrap_or(name);
    MtrConfig::named(base).map(ptr_config)
}

/// `named(s)`, else the JSON config file at path `s` taken as it is (a PTR file lists its
/// components).
pub fn named_or_file(s: &str) -> Result<MtrConfig, ptr_core::record::RecordError> {
    match named(s) {
        Some(c) => Ok(c),
        None => MtrConfig::load(std::path::Path::new(s)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ptr_is_mtr_plus_the_four_components() {
        for n in NAMES {
            let p = named(n).unwrap();
            let mut m = MtrConfig::named(n).unwrap();
            assert_eq!(p.name, format!("ptr-{n}"));
            let names: Vec<_> = p.components.0.iter().map(|c| c.name()).collect();
            assert_eq!(
                names,
                ["commands", "reachable_lanes", "collision", "dynamics"]
            );
            m.name = p.name.clone();
            m.components = p.components.clone();
            assert_eq!(p, m, "{n}: only the name and the components differ");
        }
        assert_eq!(named("ptr-tiny"), named("tiny"));
        let o = named("official-small").unwrap();
        assert_eq!(o.decoder, MtrConfig::official_small().decoder);
        assert!(named("nope").is_none());
    }

    #[test]
    fn losses_follow_the_paper_curriculum() {
        let c = ptr_components();
        for cc in &c.0 {
            let w = match cc {
                ComponentConfig::Collision(x) => &x.weight,
                ComponentConfig::Dynamics(x) => &x.weight,
                _ => continue,
            };
            assert_eq!(w.weight, 0.5);
            assert_eq!(w.at(0.28), 0.0, "off before 10/35");
            assert_eq!(w.at(0.29), 0.5, "on after 10/35");
        }
    }
}
