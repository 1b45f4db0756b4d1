//! Trains PTR (MTR plus every planning component, `models::ptr`) and MTR with the same data,
//! budget and seed, and compares both with constant velocity: WOMD prediction metrics with every
//! command Unknown, the same with each predicted agent's own command given, and the open-loop
//! planning metrics (the SDC with its command; `train::planning_eval`).
//!
//! `--quick` (the README's main job): recipe `quick` per model (the `tiny` widths, 480 steps),
//! ending with one JSON line `{"ptr": {...}, "mtr": {...}, "constant_velocity": {...}}`, each with
//! `prediction`, `prediction_commands_given` (`min_ade`, `min_fde`, `miss_rate`, `overlap_rate`,
//! `map`, `soft_map`) and `planning` (`collision_rate`, `miss_rate`, `pe_1s`, `pe_3s`, `pe_5s`,
//! `ade`, `fde`). Pictures: `<out>/ptr/plan_{left,straight,right}.png`, the ego's plan under each
//! command over its reachable lanes filtered by it (the paper's figure 1). The flags are
//! `train_mtr`'s (`ptr_examples::cli::train_args`); `--commands S` (with `--command-schedule`,
//! `--no-command-points`, `--command-embed-std`) replaces PTR's command component;
//! each model trains under `<out>/mtr` and `<out>/ptr` (`--resume DIR` resumes both from there).

use std::error::Error;

use clap::Parser;
use ptr_examples::cli::train_args::TrainArgs;
use ptr_examples::cli::train_run::{
    evaluate_model, train_model, FeatureSets, TrainBackend as B, TrainJob,
};
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::table::behaviour_table;
use ptr_models::models::ptr::ptr_config;
use ptr_models::train::command_plans::draw_command_plans;
use ptr_models::train::mtr::behaviour_reports;
use ptr_models::train::planning_eval::{constant_velocity_planning, planning_headline};
use serde_json::json;

#[derive(Parser, Debug)]
#[command(about = "Train PTR and MTR on the same data and compare them with constant velocity")]
struct Args {
    #[command(flatten)]
    train: TrainArgs,
}

fn main() -> std::process::ExitCode {
    ptr_examples::cli::exit_status("train_ptr", run())
}

fn run() -> Result<(), Box<dyn Error>> {
    let a = Args::parse().train;
    std::fs::create_dir_all(&a.out)?;
    let (recipe, seed) = (a.recipe()?, a.seed);
    let mtr = a.model_config(&recipe)?;
    let mut ptr = ptr_config(mtr.clone());
    // --commands S (and its flags) replaces PTR's command component; the schedule is PTR's.
    let schedule = a.apply_commands(&mut ptr)?;
    let run = a.run_data(&recipe)?;
    run.notes.iter().for_each(|n| eprintln!("{n}"));
    let (train, val) = (&run.train, &run.val);
    let base = recipe.sample_config();
    let mut rows = Vec::new();
    for (name, cfg) in [("mtr", &mtr), ("ptr", &ptr)] {
        let feats = FeatureSets::for_model(cfg, &base, schedule.clone());
        let out = a.out.join(name);
        let resume = a.resume.as_ref().map(|d| d.join(name));
        let job = TrainJob {
            cfg,
            recipe: &recipe,
            seed,
            feats: &feats,
            out: &out,
            resume: resume.as_deref(),
            progress: true,
            stream: run.stream.clone().map(|s| a.stream_config(&recipe, s)),
        };
        let r = train_model::<B>(&job, train, val)?;
        eprintln!("{name}: {}", r.summary);
        let report = evaluate_model(&r.model, val, &feats)?;
        if a.breakdown {
            let groups = behaviour_reports(&r.model, val, &feats.given)?;
            println!("{name}, commands given:");
            print!("{}", behaviour_table(&groups, [name, "cv"]));
        }
        if name == "ptr" {
            match val
                .first()
                .map(|s| draw_command_plans(&r.model, s, 10, &feats.given, &out.join("plan")))
            {
                Some(Ok(files)) => eprintln!("plans under each command: {files:?}"),
                Some(Err(e)) => eprintln!("no plan pictures: {e}"),
                None => {}
            }
        }
        rows.push((name, report, r.skipped_train_scenes));
    }
    let first = &rows[0].1;
    let cv = first.prediction.baseline(val, Baseline::ConstantVelocity)?;
    let cv_plan = constant_velocity_planning(val).report;
    let mut line = json!({
        "constant_velocity": {
            "prediction": cv.average,
            "prediction_commands_given": cv.average,
            "planning": planning_headline(&cv_plan),
        },
    });
    for (name, r, skipped) in &rows {
        line[*name] = json!({
            "prediction": r.prediction.report.average,
            "prediction_commands_given": r.prediction_commands_given.average,
            "planning": planning_headline(&r.planning),
            "skipped_scenes": {"train": skipped, "eval": r.prediction.skipped.len(),
                               "planning_views": r.planning_skipped},
        });
    }
    print!("{}", summary_table(&line));
    std::fs::write(
        a.out.join("metrics.json"),
        serde_json::to_string_pretty(&line)?,
    )?;
    println!("{line}");
    Ok(())
}

/// One row per metric, one column per model (ptr, mtr, constant velocity).
fn summary_table(line: &serde_json::Value) -> String {
    let models = ["ptr", "mtr", "constant_velocity"];
    let mut out = format!(
        "{:<44}{:>12}{:>12}{:>12}\n",
        "metric", "PTR", "MTR", "const-vel"
    );
    for part in ["prediction", "prediction_commands_given", "planning"] {
        let Some(keys) = line["mtr"][part].as_object() else {
            continue;
        };
        for k in keys.keys() {
            let cell = |m: &str| match line[m][part][k].as_f64() {
                Some(v) => format!("{v:>12.4}"),
                None => format!("{:>12}", "-"),
            };
            let row: String = models.iter().map(|m| cell(m)).collect();
            out += &format!("{:<44}{row}\n", format!("{part}.{k}"));
        }
    }
    out
}
