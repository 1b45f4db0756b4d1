//! What an ablation reports: one run's metrics as a flat map, the rows' mean and standard deviation
//! over seeds, each row's effect against its reference row (sign against the paper's, size against
//! the seed spread), and the `table.md` / `table.json` written from them.
//!
//! Metric keys: the marginal prediction metrics with every command Unknown (the paper's
//! ablations), averaged over the 3 / 5 / 8 s horizons and object types as Waymo's evaluator
//! reports them (`min_ade`, `min_fde`, `miss_rate`, `overlap_rate`, `map`, `soft_map`), the same at
//! 8 s (`..._8s`, the `*_15` breakdowns), and the SDC's open-loop planning metrics with its own
//! command (`planning_collision_rate`, `planning_miss_rate` in percent, `planning_pe_{1,3,5}s` in
//! metres; `train::planning_eval`).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::rows::{AblationRow, AblationTable};
use crate::metrics::planning::PlanningReport;
use crate::metrics::report::BreakdownMetrics;
use crate::metrics::MotionMetricsReport;

/// The prediction metrics in table order, with whether lower is better.
pub const PREDICTION_METRICS: [(&str, bool); 6] = [
    ("min_ade", true),
    ("min_fde", true),
    ("miss_rate", true),
    ("overlap_rate", true),
    ("map", false),
    ("soft_map", false),
];

/// The planning metrics (all lower is better).
pub const PLANNING_METRICS: [&str; 5] = [
    "planning_collision_rate",
    "planning_miss_rate",
    "planning_pe_1s",
    "planning_pe_3s",
    "planning_pe_5s",
];

/// Every reported key in table order, with whether lower is better.
pub fn metric_keys() -> Vec<(String, bool)> {
    let mut keys: Vec<(String, bool)> = PREDICTION_METRICS
        .iter()
        .map(|(k, low)| (k.to_string(), *low))
        .collect();
    keys.extend(
        PREDICTION_METRICS
            .iter()
            .map(|(k, low)| (format!("{k}_8s"), *low)),
    );
    keys.extend(PLANNING_METRICS.iter().map(|k| (k.to_string(), true)));
    keys
}

fn values(m: &BreakdownMetrics) -> [f64; 6] {
    [
        m.min_ade,
        m.min_fde,
        m.miss_rate,
        m.overlap_rate,
        m.map,
        m.soft_map,
    ]
}

/// One run's metrics (module docs): `prediction` with every command Unknown, `planning` of the SDC
/// with its command.
pub fn run_metrics(
    prediction: &MotionMetricsReport,
    planning: &PlanningReport,
) -> BTreeMap<String, f64> {
    let mut m = BTreeMap::new();
    for ((k, _), v) in PREDICTION_METRICS.iter().zip(values(&prediction.average)) {
        m.insert(k.to_string(), v);
    }
    let at8: Vec<[f64; 6]> = prediction
        .breakdowns
        .iter()
        .filter(|(k, v)| k.ends_with("_15") && !v.is_empty())
        .map(|(_, v)| values(v))
        .collect();
    if !at8.is_empty() {
        for (i, (k, _)) in PREDICTION_METRICS.iter().enumerate() {
            let mean = at8.iter().map(|v| v[i]).sum::<f64>() / at8.len() as f64;
            m.insert(format!("{k}_8s"), mean);
        }
    }
    let p = planning;
    if p.instances > 0 {
        m.insert("planning_collision_rate".into(), p.collision_rate_percent);
        m.insert("planning_miss_rate".into(), p.miss_rate_percent);
        m.insert("planning_pe_1s".into(), p.planning_error_1s);
        m.insert("planning_pe_3s".into(), p.planning_error_3s);
        m.insert("planning_pe_5s".into(), p.planning_error_5s);
    }
    m
}

/// Mean and sample standard deviation (n - 1; None with one value) of one metric over seeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub mean: f64,
    pub std: Option<f64>,
    pub n: usize,
}

impl Spread {
    pub fn of(xs: &[f64]) -> Option<Spread> {
        let n = xs.len();
        if n == 0 {
            return None;
        }
        let mean = xs.iter().sum::<f64>() / n as f64;
        let std = (n > 1)
            .then(|| (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt());
        Some(Spread { mean, std, n })
    }
}

/// One finished run of a row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub row: String,
    pub seed: u64,
    pub metrics: BTreeMap<String, f64>,
    pub train_seconds: f64,
    pub steps: u64,
    pub skipped_train_scenes: u64,
    pub skipped_eval_scenes: usize,
}

/// A run that did not finish, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunFailure {
    pub row: String,
    pub seed: u64,
    pub error: String,
}

/// A row's summary over its seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowSummary {
    pub label: String,
    pub seeds: Vec<u64>,
    pub metrics: BTreeMap<String, Spread>,
    pub paper: BTreeMap<String, f64>,
    pub failed_seeds: Vec<u64>,
}

/// A row's effect on one metric against its reference row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Effect {
    pub metric: String,
    /// Our mean minus the reference row's mean.
    pub delta: f64,
    /// The seed spread of that difference: sqrt(std_row^2 + std_ref^2) (None with one seed).
    pub spread: Option<f64>,
    /// The paper's difference between the same rows, where the paper reports the metric.
    pub paper_delta: Option<f64>,
    pub same_sign_as_paper: Option<bool>,
    /// |delta| > spread.
    pub exceeds_spread: Option<bool>,
    /// The change is an improvement (lower for errors and rates, higher for mAP).
    pub improves: bool,
}

/// The whole table as `table.json` holds it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AblationSummary {
    pub table: String,
    pub title: String,
    /// Row key -> summary, and the row order.
    pub rows: BTreeMap<String, RowSummary>,
    pub order: Vec<String>,
    /// Row key -> (reference row key, effects).
    pub effects: BTreeMap<String, (String, Vec<Effect>)>,
    /// Constant velocity on the same held-out scenes (same keys), for scale.
    pub constant_velocity: BTreeMap<String, f64>,
    pub failures: Vec<RunFailure>,
    /// Free-form facts about the run (budget, data, checks on the synthetic world).
    pub notes: Vec<String>,
}

/// Summarises `results` (any order) into `rows`' table.
pub fn summarise(
    table: AblationTable,
    rows: &[AblationRow],
    results: &[RunResult],
    failures: &[RunFailure],
    constant_velocity: BTreeMap<String, f64>,
    notes: Vec<String>,
) -> AblationSummary {
    let keys = metric_keys();
    let mut out = BTreeMap::new();
    for r in rows {
        let runs: Vec<_> = results.iter().filter(|x| x.row == r.name).collect();
        let mut metrics = BTreeMap::new();
        for (k, _) in &keys {
            let xs: Vec<f64> = runs
                .iter()
                .filter_map(|x| x.metrics.get(k).copied())
                .collect();
            if let Some(s) = Spread::of(&xs) {
                metrics.insert(k.clone(), s);
            }
        }
        out.insert(
            r.name.to_string(),
            RowSummary {
                label: r.label.to_string(),
                seeds: runs.iter().map(|x| x.seed).collect(),
                metrics,
                paper: r.paper.clone(),
                failed_seeds: failures
                    .iter()
                    .filter(|f| f.row == r.name)
                    .map(|f| f.seed)
                    .collect(),
            },
        );
    }
    let mut effects = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        let Some(j) = table.reference_of(i) else {
            continue;
        };
        let (a, b) = (&out[r.name], &out[rows[j].name]);
        let list = keys
            .iter()
            .filter_map(|(k, lower_better)| {
                let (x, y) = (a.metrics.get(k)?, b.metrics.get(k)?);
                let delta = x.mean - y.mean;
                let spread = x.std.zip(y.std).map(|(s, t)| s.hypot(t));
                let paper_delta = a.paper.get(k).zip(b.paper.get(k)).map(|(p, q)| p - q);
                Some(Effect {
                    metric: k.clone(),
                    delta,
                    spread,
                    paper_delta,
                    same_sign_as_paper: paper_delta.map(|p| p.signum() == delta.signum()),
                    exceeds_spread: spread.map(|s| delta.abs() > s),
                    improves: if *lower_better {
                        delta < 0.0
                    } else {
                        delta > 0.0
                    },
                })
            })
            .collect();
        effects.insert(r.name.to_string(), (rows[j].name.to_string(), list));
    }
    AblationSummary {
        table: table.name().into(),
        title: table.title().into(),
        rows: out,
        order: rows.iter().map(|r| r.name.to_string()).collect(),
        effects,
        constant_velocity,
        failures: failures.to_vec(),
        notes,
    }
}

fn cell(s: Option<&Spread>) -> String {
    match s {
        Some(Spread {
            mean,
            std: Some(sd),
            ..
        }) => format!("{mean:.4} ± {sd:.4}"),
        Some(Spread { mean, .. }) => format!("{mean:.4}"),
        None => "-".into(),
    }
}

fn md_table(header: &[String], lines: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n", header.join(" | "));
    s += &format!("|{}\n", "---|".repeat(header.len()));
    for l in lines {
        s += &format!("| {} |\n", l.join(" | "));
    }
    s
}

impl AblationSummary {
    /// `table.md`: the rows (mean ± std over seeds) for the averaged, 8 s and planning metrics, the
    /// paper's numbers, each row's effects against its reference, failures and notes.
    pub fn markdown(&self) -> String {
        let mut s = format!("# {}\n\n", self.title);
        let groups: [(&str, Vec<String>); 3] = [
            (
                "Marginal prediction, every command Unknown, averaged over 3 / 5 / 8 s",
                PREDICTION_METRICS
                    .iter()
                    .map(|(k, _)| k.to_string())
                    .collect(),
            ),
            (
                "Marginal prediction at 8 s",
                PREDICTION_METRICS
                    .iter()
                    .map(|(k, _)| format!("{k}_8s"))
                    .collect(),
            ),
            (
                "Open-loop planning of the SDC with its command",
                PLANNING_METRICS.iter().map(|k| k.to_string()).collect(),
            ),
        ];
        for (title, keys) in &groups {
            s += &format!("## {title}\n\n");
            let mut header = vec!["row".to_string(), "seeds".to_string()];
            header.extend(keys.iter().cloned());
            let mut lines: Vec<Vec<String>> = self
                .order
                .iter()
                .map(|name| {
                    let r = &self.rows[name];
                    let mut l = vec![format!("`{name}` {}", r.label), r.seeds.len().to_string()];
                    l.extend(keys.iter().map(|k| cell(r.metrics.get(k))));
                    l
                })
                .collect();
            if !self.constant_velocity.is_empty() {
                let mut l = vec!["constant velocity".to_string(), "-".to_string()];
                l.extend(keys.iter().map(|k| {
                    self.constant_velocity
                        .get(k)
                        .map_or("-".into(), |v| format!("{v:.4}"))
                }));
                lines.push(l);
            }
            s += &md_table(&header, &lines);
            s += "\n";
        }
        s += "## The paper's numbers (WOMD validation, for direction only)\n\n";
        let pk: Vec<String> = PREDICTION_METRICS
            .iter()
            .map(|(k, _)| k.to_string())
            .filter(|k| self.rows.values().any(|r| r.paper.contains_key(k)))
            .collect();
        let mut header = vec!["row".to_string()];
        header.extend(pk.iter().cloned());
        let lines: Vec<Vec<String>> = self
            .order
            .iter()
            .map(|name| {
                let r = &self.rows[name];
                let mut l = vec![format!("`{name}`")];
                l.extend(
                    pk.iter()
                        .map(|k| r.paper.get(k).map_or("-".into(), |v| format!("{v:.4}"))),
                );
                l
            })
            .collect();
        s += &md_table(&header, &lines);
        s += "\n## Effects (row mean minus reference row mean)\n\n";
        s += "`spread` = sqrt(std_row² + std_ref²) over seeds; `> spread` says whether the difference exceeds it.\n\n";
        let header: Vec<String> = [
            "row",
            "vs",
            "metric",
            "delta",
            "spread",
            "> spread",
            "improves",
            "paper delta",
            "same sign as paper",
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        let yes_no = |b: Option<bool>| {
            b.map_or("-".to_string(), |b| {
                if b { "yes" } else { "no" }.to_string()
            })
        };
        let mut lines = Vec::new();
        for name in &self.order {
            let Some((reference, list)) = self.effects.get(name) else {
                continue;
            };
            for e in list {
                lines.push(vec![
                    format!("`{name}`"),
                    format!("`{reference}`"),
                    e.metric.clone(),
                    format!("{:+.4}", e.delta),
                    e.spread.map_or("-".into(), |v| format!("{v:.4}")),
                    yes_no(e.exceeds_spread),
                    yes_no(Some(e.improves)),
                    e.paper_delta.map_or("-".into(), |v| format!("{v:+.4}")),
                    yes_no(e.same_sign_as_paper),
                ]);
            }
        }
        s += &md_table(&header, &lines);
        if !self.failures.is_empty() {
            s += "\n## Runs that failed\n\n";
            for f in &self.failures {
                s += &format!("- `{}` seed {}: {}\n", f.row, f.seed, f.error);
            }
        }
        if !self.notes.is_empty() {
            s += "\n## Notes\n\n";
            for n in &self.notes {
                s += &format!("- {n}\n");
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::mtr::MtrConfig;
    use crate::train::ablation::rows::ablation_rows;

    fn run(row: &str, seed: u64, ade: f64, map: f64) -> RunResult {
        RunResult {
            row: row.into(),
            seed,
            metrics: [("min_ade".to_string(), ade), ("map".to_string(), map)].into(),
            train_seconds: 1.0,
            steps: 10,
            skipped_train_scenes: 0,
            skipped_eval_scenes: 0,
        }
    }

    #[test]
    fn spread_is_the_sample_standard_deviation() {
        let s = Spread::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(s.mean, 2.5);
        assert!((s.std.unwrap() - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(Spread::of(&[2.0]).unwrap().std, None);
        assert!(Spread::of(&[]).is_none());
    }

    #[test]
    fn effects_compare_against_the_reference_row_with_sign_and_spread() {
        let base = MtrConfig::named("tiny").unwrap();
        let rows = ablation_rows(AblationTable::CommandIntegration, &base);
        // onehot: ade 1.0 / 1.2, map 0.30 / 0.32; preset: ade 1.5 / 1.7 (worse by 0.5 >> spread),
        // map 0.31 / 0.31 (better by 0.0 within spread).
        let results = [
            run("onehot", 0, 1.0, 0.30),
            run("onehot", 1, 1.2, 0.32),
            run("mlp", 0, 1.1, 0.2),
            run("preset", 0, 1.5, 0.31),
            run("preset", 1, 1.7, 0.31),
        ];
        let fail = [RunFailure {
            row: "mlp".into(),
            seed: 1,
            error: "boom".into(),
        }];
        let s = summarise(
            AblationTable::CommandIntegration,
            &rows,
            &results,
            &fail,
            BTreeMap::new(),
            vec![],
        );
        assert!((s.rows["onehot"].metrics["min_ade"].mean - 1.1).abs() < 1e-12);
        assert_eq!(s.rows["mlp"].failed_seeds, [1]);
        assert_eq!(s.rows["mlp"].metrics["min_ade"].std, None);
        let (reference, effects) = &s.effects["preset"];
        assert_eq!(reference, "onehot");
        let ade = effects.iter().find(|e| e.metric == "min_ade").unwrap();
        assert!((ade.delta - 0.5).abs() < 1e-12);
        assert_eq!(ade.exceeds_spread, Some(true));
        assert!(!ade.improves);
        // The paper: preset minADE 0.6727 vs one-hot 0.6666, also worse.
        assert_eq!(ade.same_sign_as_paper, Some(true));
        let map = effects.iter().find(|e| e.metric == "map").unwrap();
        assert_eq!(map.exceeds_spread, Some(false));
        // mlp has one seed: no spread.
        let mlp_ade = s.effects["mlp"]
            .1
            .iter()
            .find(|e| e.metric == "min_ade")
            .unwrap();
        assert_eq!(mlp_ade.spread, None);
        let md = s.markdown();
        assert!(
            md.contains("| `preset` Preset | 2 | 1.6000 ± 0.1414"),
            "{md}"
        );
        assert!(md.contains("`mlp` seed 1: boom"), "{md}");
        // table.json reads back (serde_json's default float parsing may move the last bit).
        let back: AblationSummary =
            serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!((&back.order, &back.failures), (&s.order, &s.failures));
        let m = |x: &AblationSummary| x.rows["preset"].metrics["min_ade"].mean;
        assert!((m(&back) - m(&s)).abs() < 1e-12);
    }
}
