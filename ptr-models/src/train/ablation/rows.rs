//! The rows of the paper's ablation tables (seed paper, section "Ablation Study"): each row is a
//! named config of the component layer on one base model, with the paper's numbers for direction.
//!
//! - Table IV ("Ablation study on proposed modules", cumulative): `mtr` (no component), `hlc`
//!   (+ high-level commands, Preset), `dyn` (+ dynamics loss), `col` (+ collision loss), `lanes`
//!   (+ reachable lanes = full PTR, `models::ptr::ptr_components`).
//! - Table V ("High-Level Command Incorporation"): `onehot`, `mlp`, `preset`: MTR plus the command
//!   component with that strategy and nothing else (the paper's Preset row equals Table IV's
//!   `hlc` row).
//!
//! Every component keeps PTR's values (loss weights 0.5 from 10/35 of training, the command
//! schedule), so a row differs from the one above it by one component only.

use std::collections::BTreeMap;

use crate::models::mtr::MtrConfig;
use crate::models::ptr::ptr_components;
use crate::planning::{CommandStrategy, CommandsConfig, ComponentConfig, ComponentsConfig};

/// Which of the paper's ablation tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AblationTable {
    /// Table IV: the components added one by one.
    Components,
    /// Table V: the three command integration strategies.
    CommandIntegration,
}

impl AblationTable {
    /// `iv` or `v` (the paper's numbering).
    pub fn from_name(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "iv" | "4" => Some(Self::Components),
            "v" | "5" => Some(Self::CommandIntegration),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Components => "iv",
            Self::CommandIntegration => "v",
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Self::Components => "Table IV: each component's contribution (cumulative rows)",
            Self::CommandIntegration => "Table V: command integration strategies",
        }
    }

    /// The row each row's effect is measured against: the row above in the cumulative Table IV,
    /// One-Hot (the paper's reference: "+1.26 % mAP relative to one-hot") in Table V. None for the
    /// reference row itself.
    pub fn reference_of(self, row: usize) -> Option<usize> {
        match (self, row) {
            (_, 0) => None,
            (Self::Components, i) => Some(i - 1),
            (Self::CommandIntegration, _) => Some(0),
        }
    }
}

/// One row: its key (`mtr`, `hlc`, ...), what it adds, its model config and the paper's values
/// (metric key -> value; the paper reports marginal metrics on the WOMD validation set).
#[derive(Clone, Debug)]
pub struct AblationRow {
    pub name: &'static str,
    pub label: &'static str,
    pub config: MtrConfig,
    pub paper: BTreeMap<String, f64>,
}

fn paper(values: &[(&str, f64)]) -> BTreeMap<String, f64> {
    values.iter().map(|(k, v)| (k.to_string(), *v)).collect()
}

/// Table IV of the paper: minADE, minFDE, miss rate, overlap rate, mAP.
fn paper_iv(row: usize) -> BTreeMap<String, f64> {
    const V: [[f64; 5]; 5] = [
        [0.6695, 1.3776, 0.1653, 0.0434, 0.3469],
        [0.6727, 1.3744, 0.1676, 0.0444, 0.3529],
        [0.6680, 1.3732, 0.1645, 0.0441, 0.3536],
        [0.6787, 1.4040, 0.1677, 0.0431, 0.3550],
        [0.6681, 1.3770, 0.1656, 0.0433, 0.3543],
    ];
    let v = V[row];
    paper(&[
        ("min_ade", v[0]),
        ("min_fde", v[1]),
        ("miss_rate", v[2]),
        ("overlap_rate", v[3]),
        ("map", v[4]),
    ])
}

/// Table V of the paper: minADE, minFDE, miss rate, mAP.
fn paper_v(row: usize) -> BTreeMap<String, f64> {
    const V: [[f64; 4]; 3] = [
        [0.6666, 1.3610, 0.1649, 0.3485],
        [0.6706, 1.3635, 0.1661, 0.3447],
        [0.6727, 1.3744, 0.1676, 0.3529],
    ];
    let v = V[row];
    paper(&[
        ("min_ade", v[0]),
        ("min_fde", v[1]),
        ("miss_rate", v[2]),
        ("map", v[3]),
    ])
}

/// PTR's components of the given kinds (by `ComponentConfig::name`), in PTR's order.
fn ptr_subset(kinds: &[&str]) -> ComponentsConfig {
    ComponentsConfig(
        ptr_components()
            .0
            .into_iter()
            .filter(|c| kinds.contains(&c.name()))
            .collect(),
    )
}

fn with_components(base: &MtrConfig, name: &str, components: ComponentsConfig) -> MtrConfig {
    let mut c = base.clone();
    c.components = components;
    c.name = if name == "mtr" {
        base.name.clone()
    } else {
        format!("{}-{name}", base.name)
    };
    c
}

/// The rows of `table` on `base` (its components are replaced).
pub fn ablation_rows(table: AblationTable, base: &MtrConfig) -> Vec<AblationRow> {
    match table {
        AblationTable::Components => {
            let steps: [(&str, &str, &[&str]); 5] = [
                ("mtr", "MTR", &[]),
                ("hlc", "+ high-level commands", &["commands"]),
                ("dyn", "+ dynamics loss", &["commands", "dynamics"]),
                (
                    "col",
                    "+ collision loss",
                    &["commands", "dynamics", "collision"],
                ),
                (
                    "lanes",
                    "+ reachable lanes (PTR)",
                    &["commands", "dynamics", "collision", "reachable_lanes"],
                ),
            ];
            steps
                .iter()
                .enumerate()
                .map(|(i, (name, label, kinds))| AblationRow {
                    name,
                    label,
                    config: with_components(base, name, ptr_subset(kinds)),
                    paper: paper_iv(i),
                })
                .collect()
        }
        AblationTable::CommandIntegration => [
            ("onehot", "One-Hot", CommandStrategy::OneHot),
            ("mlp", "MLP", CommandStrategy::Mlp),
            ("preset", "Preset", CommandStrategy::Preset),
        ]
        .into_iter()
        .enumerate()
        .map(|(i, (name, label, s))| AblationRow {
            name,
            label,
            config: with_components(
                base,
                name,
                ComponentsConfig(vec![ComponentConfig::Commands(
                    CommandsConfig::with_strategy(s),
                )]),
            ),
            paper: paper_v(i),
        })
        .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kinds(r: &AblationRow) -> Vec<&'static str> {
        r.config.components.0.iter().map(|c| c.name()).collect()
    }

    #[test]
    fn table_iv_adds_one_component_per_row_and_ends_at_ptr() {
        let base = MtrConfig::named("tiny").unwrap();
        let rows = ablation_rows(AblationTable::Components, &base);
        let names: Vec<_> = rows.iter().map(|r| r.name).collect();
        assert_eq!(names, ["mtr", "hlc", "dyn", "col", "lanes"]);
        assert!(rows[0].config.components.is_empty());
        assert_eq!(rows[0].config, base);
        for w in rows.windows(2) {
            assert_eq!(kinds(&w[1]).len(), kinds(&w[0]).len() + 1, "{}", w[1].name);
            assert!(kinds(&w[0]).iter().all(|k| kinds(&w[1]).contains(k)));
        }
        assert_eq!(rows[4].config.components, ptr_components());
        assert_eq!(rows[3].paper["overlap_rate"], 0.0431);
    }

    #[test]
    fn table_v_is_commands_only_with_each_strategy() {
        let base = MtrConfig::named("tiny").unwrap();
        let rows = ablation_rows(AblationTable::CommandIntegration, &base);
        let strategies: Vec<_> = rows
            .iter()
            .map(|r| r.config.components.commands().unwrap().strategy)
            .collect();
        assert_eq!(
            strategies,
            [
                CommandStrategy::OneHot,
                CommandStrategy::Mlp,
                CommandStrategy::Preset
            ]
        );
        assert!(rows.iter().all(|r| r.config.components.0.len() == 1));
        // The Preset row is Table IV's `hlc` row.
        let iv = ablation_rows(AblationTable::Components, &base);
        assert_eq!(rows[2].config.components, iv[1].config.components);
        assert_eq!(AblationTable::CommandIntegration.reference_of(2), Some(0));
        assert_eq!(AblationTable::Components.reference_of(3), Some(2));
        assert_eq!(
            AblationTable::from_name("IV"),
            Some(AblationTable::Components)
        );
        assert_eq!(AblationTable::from_name("vi"), None);
    }
}
