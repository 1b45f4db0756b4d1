//! A training run's intention points (MTR's static queries, `reference/mtr.md` 3.3): fitted by
//! k-means over the training scenes' ground-truth endpoints (`features::intention_points`), saved
//! beside the run's checkpoints as `intention_points.json` (the file `load_mtr_checkpoint` reads)
//! and loaded back on resume.

use std::path::{Path, PathBuf};

use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::features::intention_points::{EndpointCollector, IntentionPoints, IntentionPointsError};
use crate::features::sample::{build_sample, SampleConfig};
use crate::features::{Command, CommandConfig};
use crate::models::mtr::{IntentionTable, MtrError};
use crate::scenario::Scenario;

/// The types of an [`IntentionTable`]'s sets, in order.
const TYPES: [&str; 3] = ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"];

#[derive(Debug, thiserror::Error)]
pub enum IntentionError {
    #[error(transparent)]
    File(#[from] IntentionPointsError),
    #[error("{}: {source}", path.display())]
    Table { path: PathBuf, source: MtrError },
}

/// `k` intention points per type from the endpoints of `scenes`' center agents (featurised with
/// `sample`; scenes that cannot be featurised add nothing). A type with too few endpoints takes
/// the vehicles' points (or, without those, `IntentionTable::fan`). Also the per-vehicle-command
/// sets of the command component (each agent's command from its own future).
pub fn fit_intention_table(
    scenes: &[Scenario],
    sample: &SampleConfig,
    k: usize,
    seed: u64,
) -> IntentionTable {
    let mut col = EndpointCollector::default();
    let cmd = CommandConfig::default();
    let mut rng = StdRng::seed_from_u64(seed);
    for s in scenes {
        if let Ok(x) = build_sample(s, sample, &mut rng) {
            col.add_sample(s, &x, &cmd);
        }
    }
    let ip = col.cluster(k, seed);
    let fan = IntentionTable::fan(k);
    let full = |t: &str| ip.per_type.get(t).filter(|v| v.len() == k).cloned();
    let vehicles = full(TYPES[0]).unwrap_or_else(|| fan.sets[0].clone());
    let sets = TYPES.map(|t| full(t).unwrap_or_else(|| vehicles.clone()));
    // The command component's per-manoeuvre sets (a manoeuvre without endpoints takes the
    // vehicles' set, as `IntentionPoints::for_agent` does); none when no manoeuvre has endpoints.
    let command = |c: Command| {
        ip.per_vehicle_command
            .get(c.name())
            .filter(|v| v.len() == k)
            .cloned()
            .unwrap_or_else(|| sets[0].clone())
    };
    let vehicle_commands =
        (!ip.per_vehicle_command.is_empty()).then(|| Command::VEHICLE_MANOEUVRES.map(command));
    IntentionTable {
        k,
        sets,
        vehicle_commands,
    }
}

pub fn save_intention_table(table: &IntentionTable, path: &Path) -> Result<(), IntentionError> {
    Ok(table.to_points().save(path)?)
}

/// The table saved at `path`, which must have `k` points per type.
pub fn load_intention_table(path: &Path, k: usize) -> Result<IntentionTable, IntentionError> {
    let ip = IntentionPoints::load(path)?;
    IntentionTable::from_points(&ip, k).map_err(|source| IntentionError::Table {
        path: path.to_path_buf(),
        source,
    })
}

/// A run's table: the one saved at `path` when `resuming` and it loads with `k` points per type,
/// else fitted to `scenes` (`fit_intention_table`) and saved there.
pub fn run_intention_table(
    path: &Path,
    resuming: bool,
    scenes: &[Scenario],
    sample: &SampleConfig,
    k: usize,
    seed: u64,
) -> Result<IntentionTable, IntentionError> {
    if resuming {
        if let Ok(t) = load_intention_table(path, k) {
            return Ok(t);
        }
    }
    let t = fit_intention_table(scenes, sample, k, seed);
    save_intention_table(&t, path)?;
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::synth::{generate_dataset, SynthConfig};

    #[test]
    fn fitted_table_saves_and_loads_back() {
        let scenes = generate_dataset(&SynthConfig::light(), 6, 3);
        let t = fit_intention_table(&scenes, &SampleConfig::default(), 4, 0);
        assert_eq!(t.k, 4);
        assert!(t.sets.iter().all(|s| s.len() == 4));
        let commands = t.vehicle_commands.as_ref().expect("vehicle command sets");
        assert!(commands.iter().all(|s| s.len() == 4));
        // Fitted, not the fan: the vehicles' points are k-means centers of real endpoints.
        assert_ne!(t.sets[0], IntentionTable::fan(4).sets[0]);
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("intention_points.json");
        save_intention_table(&t, &p).unwrap();
        assert_eq!(load_intention_table(&p, 4).unwrap(), t);
        let msg = load_intention_table(&p, 8).unwrap_err().to_string();
        assert!(msg.contains("intention_points.json"), "{msg}");
    }
}
