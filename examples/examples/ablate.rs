//! The paper's ablation tables as one command (seed paper, "Ablation Study"). Table IV: MTR, then
//! commands, the dynamics loss, the collision loss and reachable lanes added one by one (= PTR);
//! Table V: command integration One-Hot / MLP / Preset. Every row
//! (`ptr_models::train::ablation::rows`) trains with the same data, budget and seeds, is evaluated
//! as the paper's ablations (marginal WOMD metrics with every command Unknown) plus the SDC's
//! open-loop planning with its command, and the rows' mean and standard deviation over seeds go to
//! `<out>/table.md`, `<out>/table.json` and `<out>/chart.png`, with the paper's numbers and each
//! component's effect against the seed spread.
//!
//! `cargo run --release -p ptr-examples --example ablate -- --table iv [--seeds 3] [--budget 480]
//! [--data GLOB] [--out DIR]`. Resumable: each (row, seed) is a run directory
//! (`ablation_runs`); rerunning skips finished runs and resumes a cut one; a failed run is
//! reported and the others still run. Runs go seed by seed (every row of seed 0 first), so a
//! table cut short still compares every row.

use std::error::Error;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use ptr_examples::ablation_runs::{command_mix, finished, run_dir, run_row_guarded, AblationData};
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::evaluate::evaluate_baseline;
use ptr_models::models::mtr::MtrConfig;
use ptr_models::scenario::synth::synth_stats;
use ptr_models::train::ablation::{
    ablation_rows, draw_ablation_chart, run_metrics, summarise, AblationTable,
};
use ptr_models::train::data::run_data;
use ptr_models::train::planning_eval::constant_velocity_planning;
use ptr_models::train::Recipe;

#[derive(Parser, Debug)]
#[command(about = "Reproduce the paper's ablation tables (IV: components, V: command integration)")]
struct Args {
    /// iv (components added one by one) or v (command integration strategies).
    #[arg(long)]
    table: String,
    /// Seeds per row (0..N): model initialisation and batch order; the data stay the same.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Optimizer steps per run (default: the recipe's budget).
    #[arg(long)]
    budget: Option<u64>,
    /// WOMD training shards (glob); default: the synthetic world.
    #[arg(long)]
    data: Option<String>,
    /// Held-out shards (glob); default: the last 10 % of --data, or synthetic held-out scenes.
    #[arg(long)]
    val: Option<String>,
    /// Default: target/ablate-<table>.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Training recipe of every run: quick, cpu, mtr or a JSON file.
    #[arg(long, default_value = "quick")]
    recipe: String,
    /// Base model widths (default: the recipe's).
    #[arg(long)]
    config: Option<String>,
    /// Synthetic training / held-out scenes (default: the recipe's).
    #[arg(long)]
    train_scenes: Option<usize>,
    #[arg(long)]
    val_scenes: Option<usize>,
    /// Evaluate during training every this many epochs (0: only the final evaluation).
    #[arg(long, default_value_t = 0)]
    eval_every: u64,
    /// Run only these rows (comma-separated keys, e.g. mtr,hlc).
    #[arg(long)]
    rows: Option<String>,
}

fn main() -> std::process::ExitCode {
    ptr_examples::cli::exit_status("ablate", run())
}

fn run() -> Result<(), Box<dyn Error>> {
    let a = Args::parse();
    let table = AblationTable::from_name(&a.table)
        .ok_or_else(|| format!("--table {}: expected iv or v", a.table))?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("target/ablate-{}", table.name())));
    std::fs::create_dir_all(&out)?;
    let mut recipe = Recipe::named_or_file(&a.recipe)?;
    recipe.max_steps = a.budget.or(recipe.max_steps);
    recipe.max_seconds = None;
    recipe.eval_every = a.eval_every;
    recipe.train_scenes = a.train_scenes.unwrap_or(recipe.train_scenes);
    recipe.val_scenes = a.val_scenes.unwrap_or(recipe.val_scenes);
    let base = MtrConfig::named_or_file(a.config.as_deref().unwrap_or(&recipe.model))
        .map_err(|e| format!("--config: {e}"))?;
    let mut rows = ablation_rows(table, &base);
    if let Some(only) = &a.rows {
        let keep: Vec<&str> = only.split(',').map(str::trim).collect();
        if let Some(bad) = keep.iter().find(|k| !rows.iter().any(|r| r.name == **k)) {
            let names: Vec<_> = rows.iter().map(|r| r.name).collect();
            return Err(format!(
                "--rows: no row `{bad}` in table {} ({names:?})",
                table.name()
            )
            .into());
        }
        rows.retain(|r| keep.contains(&r.name));
    }
    // One data set for every row and seed (data seed 0).
    let data = run_data(
        a.data.as_deref(),
        a.val.as_deref(),
        &out,
        recipe.train_scenes,
        recipe.val_scenes,
        0,
    )?;
    data.notes.iter().for_each(|n| eprintln!("{n}"));
    let stats = synth_stats(&data.train);
    std::fs::write(
        out.join("synth_stats.json"),
        serde_json::to_string_pretty(&stats)?,
    )?;
    let mix = command_mix(&data.train);
    let mix_line: Vec<String> = mix
        .iter()
        .map(|(c, s)| format!("{} {:.1} %", c.name(), 100.0 * s))
        .collect();
    let budget = recipe
        .max_steps
        .map_or("the recipe's epochs".into(), |s| format!("{s} steps"));
    let mut notes = vec![
        format!(
            "budget: {budget} per run, recipe `{}`, model `{}`, batch {}, {} polylines; seeds 0..{}; {} training / {} held-out scenes",
            recipe.name, base.name, recipe.batch_size, recipe.polylines, a.seeds, data.train.len(), data.val.len()
        ),
        format!("commands of the training set's tracks to predict (from their futures): {}", mix_line.join(", ")),
        format!("`ptr synth-stats` of the training set: {}", out.join("synth_stats.json").display()),
    ];
    notes.extend(data.notes.iter().cloned());
    for c in ["left_turn", "right_turn", "stationary"] {
        if let Some((_, s)) = mix.iter().find(|(m, _)| m.name() == c) {
            if *s < 0.05 {
                notes.push(format!(
                    "WARNING: only {:.1} % `{c}` commands: the command rows can hardly be measured",
                    100.0 * s
                ));
            }
        }
    }
    let cv = evaluate_baseline(
        data.val.iter().cloned().map(Ok),
        Baseline::ConstantVelocity,
        false,
        false,
    )?;
    let cv_metrics = run_metrics(&cv.report, &constant_velocity_planning(&data.val).report);

    let sample = recipe.sample_config();
    let inputs = AblationData {
        recipe: &recipe,
        base: &sample,
        train: &data.train,
        val: &data.val,
    };
    let jobs: Vec<(usize, u64)> = (0..a.seeds)
        .flat_map(|s| (0..rows.len()).map(move |r| (r, s)))
        .collect();
    let bar = if std::io::stderr().is_terminal() {
        let b = ProgressBar::new(jobs.len() as u64);
        if let Ok(style) = ProgressStyle::with_template(
            "[{elapsed_precise}] {bar:30} {pos}/{len} runs (eta {eta}) {msg}",
        ) {
            b.set_style(style.progress_chars("=> "));
        }
        Some(b)
    } else {
        None
    };
    let say = |m: String| match &bar {
        Some(b) => b.println(m),
        None => eprintln!("{m}"),
    };
    let (mut results, mut failures) = (Vec::new(), Vec::new());
    let (t0, mut trained) = (Instant::now(), 0usize);
    for (done, &(r, seed)) in jobs.iter().enumerate() {
        let row = &rows[r];
        let dir = run_dir(&out, row.name, seed);
        if let Some(b) = &bar {
            b.set_message(format!("{} seed {seed}", row.name));
        }
        let outcome = match finished(&dir) {
            Some(res) => {
                say(format!(
                    "{} seed {seed}: finished earlier ({})",
                    row.name,
                    dir.display()
                ));
                Ok(res)
            }
            None => {
                trained += 1;
                run_row_guarded(row, seed, &inputs, &dir)
            }
        };
        match outcome {
            Ok(res) => results.push(res),
            Err(f) => {
                say(format!("{} seed {seed} FAILED: {}", row.name, f.error));
                failures.push(f);
            }
        }
        let left = jobs.len() - done - 1;
        let per_run = t0.elapsed().as_secs_f64() / trained.max(1) as f64;
        match &bar {
            Some(b) => b.inc(1),
            None => eprintln!(
                "[{}/{}] {} seed {seed} done; {:.0} s so far, eta {:.0} s",
                done + 1,
                jobs.len(),
                row.name,
                t0.elapsed().as_secs_f64(),
                per_run * left as f64
            ),
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let overlap_row = &rows[0].name;
    if let Some(o) = results
        .iter()
        .find(|x| x.row == *overlap_row)
        .and_then(|x| x.metrics.get("overlap_rate"))
    {
        let cvo = cv_metrics.get("overlap_rate").copied().unwrap_or(f64::NAN);
        notes.push(if *o > 0.0 {
            format!("interacting traffic: `{overlap_row}`'s overlap rate is {o:.4} (constant velocity {cvo:.4}), non-zero")
        } else {
            format!("WARNING: `{overlap_row}`'s overlap rate is 0 (constant velocity {cvo:.4}): the collision row cannot show an effect")
        });
    }
    let summary = summarise(table, &rows, &results, &failures, cv_metrics, notes);
    std::fs::write(
        out.join("table.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    let md = summary.markdown();
    std::fs::write(out.join("table.md"), &md)?;
    match draw_ablation_chart(&summary, &out.join("chart.png")) {
        Ok(_) => {}
        Err(e) => eprintln!("no chart: {e}"),
    }
    print!("{md}");
    eprintln!("wrote {}/table.md, table.json, chart.png", out.display());
    if !failures.is_empty() {
        return Err(format!(
            "{} of {} runs failed (listed in table.md)",
            failures.len(),
            jobs.len()
        )
        .into());
    }
    Ok(())
}
