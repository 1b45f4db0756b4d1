//! Text tables of WOMD metric reports for the training examples' stdout: a model against a
//! baseline per breakdown ([`comparison_table`]), and per behaviour group and object type
//! ([`behaviour_table`]). Each returns the whole table, one line per row, every line ending in a
//! newline.

use std::fmt::Write;

use super::report::{BreakdownMetrics, MotionMetricsReport};
use crate::scenario::Scenario;

const ROWS: [(&str, fn(&BreakdownMetrics) -> f64); 6] = [
    ("minADE", |m| m.min_ade),
    ("minFDE", |m| m.min_fde),
    ("MissRate", |m| m.miss_rate),
    ("OverlapRate", |m| m.overlap_rate),
    ("mAP", |m| m.map),
    ("softmAP", |m| m.soft_map),
];

const TYPES: [&str; 3] = ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"];

/// Every non-empty breakdown of `model` (sorted by name) and then `average`: minADE, minFDE, miss
/// rate, overlap rate, mAP and soft mAP of the model and the baseline (NaN where the baseline has
/// no such breakdown). `names` are the two columns' headers (e.g. `MTR`, `const-vel`).
pub fn comparison_table(
    model: &MotionMetricsReport,
    baseline: &MotionMetricsReport,
    names: [&str; 2],
) -> String {
    let mut s = String::new();
    let mut row = |a: &str, b: &str, x: f64, y: f64| {
        let _ = writeln!(s, "{a:<24} {b:>12} {x:>12.4} {y:>12.4}");
    };
    let mut keys: Vec<&String> = model.breakdowns.keys().collect();
    keys.sort();
    let mut body = Vec::new();
    for name in keys {
        let (a, b) = (&model.breakdowns[name], baseline.breakdowns.get(name));
        if a.is_empty() {
            continue;
        }
        for (r, f) in &ROWS {
            body.push((name.as_str(), *r, f(a), b.map(f).unwrap_or(f64::NAN)));
        }
    }
    for (r, f) in &ROWS {
        body.push(("average", *r, f(&model.average), f(&baseline.average)));
    }
    for (a, b, x, y) in body {
        row(a, b, x, y);
    }
    format!(
        "{:<24} {:>12} {:>12} {:>12}\n{s}",
        "breakdown", "metric", names[0], names[1]
    )
}

/// One behaviour group of [`behaviour_table`]: its scenes (tracks to predict restricted to the
/// group) and the model's and the baseline's reports on them.
pub struct BehaviourGroup {
    pub name: String,
    pub scenes: Vec<Scenario>,
    pub model: MotionMetricsReport,
    pub baseline: MotionMetricsReport,
}

/// Per behaviour group and object type: the number of tracks to predict, minADE (mean over the
/// 3 s, 5 s and 8 s breakdowns) and the 8 s miss rate of the model and the baseline. Types without
/// 8 s breakdowns in both reports are left out. `names` label the columns (`mtr`, `cv`).
pub fn behaviour_table(groups: &[BehaviourGroup], names: [&str; 2]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<11} {:<17} {:>5} {:>9} {:>9} {:>9} {:>9}",
        "behaviour",
        "type",
        "n",
        format!("ADE {}", names[0]),
        format!("ADE {}", names[1]),
        format!("MR8 {}", names[0]),
        format!("MR8 {}", names[1])
    );
    for g in groups {
        for t in TYPES {
            let ade = |r: &MotionMetricsReport| {
                let v: Vec<f64> = [3, 5, 15]
                    .iter()
                    .filter_map(|s| r.breakdowns.get(&format!("{t}_{s}")))
                    .filter(|b| !b.is_empty())
                    .map(|b| b.min_ade)
                    .collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            let at8 = |r: &MotionMetricsReport| r.breakdowns.get(&format!("{t}_15")).cloned();
            let (Some(m8), Some(c8)) = (at8(&g.model), at8(&g.baseline)) else {
                continue;
            };
            if m8.is_empty() {
                continue;
            }
            let _ = writeln!(
                s,
                "{:<11} {:<17} {:>5} {:>9.3} {:>9.3} {:>9.3} {:>9.3}",
                g.name,
                t,
                tracks_of_type(&g.scenes, t),
                ade(&g.model),
                ade(&g.baseline),
                m8.miss_rate,
                c8.miss_rate
            );
        }
    }
    s
}

/// Tracks to predict of object type `t` (proto name) in `scenes`.
fn tracks_of_type(scenes: &[Scenario], t: &str) -> usize {
    scenes
        .iter()
        .map(|s| {
            s.tracks_to_predict
                .iter()
                .filter(|r| {
                    s.tracks
                        .get(r.track_index as usize)
                        .is_some_and(|tr| tr.object_type.proto_name() == t)
                })
                .count()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(ade: f64) -> MotionMetricsReport {
        let m = BreakdownMetrics {
            min_ade: ade,
            ..BreakdownMetrics::EMPTY
        };
        let mut breakdowns = std::collections::BTreeMap::new();
        breakdowns.insert("TYPE_VEHICLE_15".to_string(), m);
        breakdowns.insert("TYPE_CYCLIST_15".to_string(), BreakdownMetrics::EMPTY);
        MotionMetricsReport {
            breakdowns,
            average: m,
        }
    }

    #[test]
    fn comparison_table_lists_non_empty_breakdowns_then_average() {
        let (m, cv) = (report(1.25), report(2.5));
        let t = comparison_table(&m, &cv, ["MTR", "const-vel"]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(
            lines[0],
            format!(
                "{:<24} {:>12} {:>12} {:>12}",
                "breakdown", "metric", "MTR", "const-vel"
            )
        );
        assert!(t.ends_with('\n'));
        // The empty cyclist breakdown is left out: header, 6 vehicle rows, 6 average rows.
        assert_eq!(lines.len(), 13, "{t}");
        assert!(lines[1].starts_with("TYPE_VEHICLE_15"), "{t}");
        assert_eq!(
            lines[7],
            format!(
                "{:<24} {:>12} {:>12.4} {:>12.4}",
                "average", "minADE", 1.25, 2.5
            )
        );
    }
}
