//! Trains MTR on the CPU and compares it with the constant-velocity baseline on held-out scenes.
//!
//! With no arguments: generates (or reuses, under `--out`) a synthetic dataset, trains the `small`
//! MTR for a few minutes (recipe `cpu`), evaluates it and constant velocity with the WOMD metrics on
//! held-out scenes, prints both metric tables, writes a PNG of one held-out prediction and one of
//! the training log (`<out>/train.png`). `--quick`: the README's main job (recipe `quick`, the
//! `tiny` MTR for 480 steps, about two minutes), ending with one JSON line `{"model": {...},
//! "constant_velocity": {...}, "headline": {...}, "skipped_scenes": {"train": n, "eval": m}}`.
//! Flags (`ptr_examples::cli::train_args`): `--recipe NAME|FILE` and the flags overriding its
//! fields, `--data GLOB` / `--val GLOB` (WOMD shards, decoded into memory: a few shards; with
//! `--stream` streamed instead, for a whole split: `--shuffle-buffer`, `--steps-per-epoch`,
//! `--data-workers`; without `--val` the last shard is held out), `--config
//! NAME|FILE`, `--resume DIR`, `--out DIR`, `--breakdown` (metrics per behaviour and object type);
//! `--features wgpu` (a cargo feature) trains on the wgpu backend.

use std::error::Error;
use std::time::Instant;

use clap::Parser;
use ptr_examples::cli::train_args::TrainArgs;
use ptr_examples::cli::train_run::{train_model, FeatureSets, TrainBackend as B, TrainJob};
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::table::{behaviour_table, comparison_table};
use ptr_models::train::mtr::{behaviour_reports, headline_metrics};
use ptr_models::train::mtr_diagnostics::{draw_prediction, stationary_probe};
use ptr_models::train::{evaluate_mtr, plot_log};
use serde_json::json;

#[derive(Parser, Debug)]
#[command(about = "Train MTR and compare it with constant velocity")]
struct Args {
    #[command(flatten)]
    train: TrainArgs,
}

fn main() -> std::process::ExitCode {
    ptr_examples::cli::exit_status("train_mtr", run())
}

fn run() -> Result<(), Box<dyn Error>> {
    let a = Args::parse().train;
    std::fs::create_dir_all(&a.out)?;
    let (recipe, seed) = (a.recipe()?, a.seed);
    let mut cfg = a.model_config(&recipe)?;
    let run = a.run_data(&recipe)?;
    run.notes.iter().for_each(|n| eprintln!("{n}"));
    let (train, val) = (run.train, run.val);
    // --commands: every command unknown in prediction evaluation (what the paper reports).
    let schedule = a.apply_commands(&mut cfg)?;
    let feats = FeatureSets::for_model(&cfg, &recipe.sample_config(), schedule);
    let (resume, out) = (a.resume.as_deref(), &a.out);
    let job = TrainJob {
        cfg: &cfg,
        recipe: &recipe,
        seed,
        feats: &feats,
        out,
        resume,
        progress: true,
        stream: run.stream.clone().map(|s| a.stream_config(&recipe, s)),
    };
    let r = train_model::<B>(&job, &train, &val)?;
    eprintln!("{}", r.summary);
    let (model, eval_sample) = (&r.model, &feats.unknown);
    let t1 = Instant::now();
    let ev = evaluate_mtr(model, &val, eval_sample, 8)?;
    let (s, n) = (t1.elapsed().as_secs_f64(), val.len());
    let rate = n as f64 / s.max(1e-9);
    eprintln!("inference + metrics on {n} held-out scenes: {s:.1} s ({rate:.2} scenes/s)");
    for s in &ev.skipped {
        eprintln!("held-out scene skipped (could not be featurised) {s}");
    }
    // Constant velocity is scored on exactly the scenes the model was scored on.
    let (report, cv) = (&ev.report, ev.baseline(&val, Baseline::ConstantVelocity)?);
    let given_ev = feats
        .visibility
        .as_ref()
        .map(|_| evaluate_mtr(model, &val, &feats.given, 8));
    let given = given_ev.transpose()?.map(|e| e.report);
    let name = if given.is_some() { "MTR+cmd" } else { "MTR" };
    print!("{}", comparison_table(report, &cv, [name, "const-vel"]));
    if let Some(g) = &given {
        println!("commands given:");
        print!("{}", comparison_table(g, &cv, [name, "const-vel"]));
    }
    if a.breakdown {
        let groups = behaviour_reports(model, &val, eval_sample)?;
        print!("{}", behaviour_table(&groups, ["mtr", "cv"]));
        if given.is_some() {
            let groups = behaviour_reports(model, &val, &feats.given)?;
            println!("commands given:");
            print!("{}", behaviour_table(&groups, ["mtr", "cv"]));
        }
        if let Some(line) = stationary_probe(model, &val, eval_sample) {
            println!("{line}");
        }
    }
    let png = a
        .png
        .clone()
        .unwrap_or_else(|| a.out.join("prediction.png"));
    if let Some(scene) = val.first() {
        match draw_prediction(model, scene, eval_sample, &png) {
            Ok(()) => eprintln!("prediction picture: {}", png.display()),
            Err(e) => eprintln!("no picture: {e}"),
        }
    }
    let plot = a.out.join("train.png");
    match plot_log(&a.out.join("train.jsonl"), &plot) {
        Ok(p) => eprintln!(
            "training plot: {} ({})",
            plot.display(),
            p.panels.join(", ")
        ),
        Err(e) => eprintln!("no training plot: {e}"),
    }
    let mut metrics = json!({"model": report, "constant_velocity": cv});
    if let Some(g) = &given {
        metrics["model_commands_given"] = json!(g);
    }
    std::fs::write(
        a.out.join("metrics.json"),
        serde_json::to_string_pretty(&metrics)?,
    )?;
    if a.quick {
        let h = |r| headline_metrics(r);
        let mut line = json!({
            "model": report.average,
            "constant_velocity": cv.average,
            "headline": {"model": h(report), "constant_velocity": h(&cv)},
            "skipped_scenes": {"train": r.skipped_train_scenes, "eval": ev.skipped.len()},
        });
        if let Some(g) = &given {
            line["model_commands_given"] = json!(g.average);
            line["headline"]["model_commands_given"] = json!(h(g));
        }
        println!("{line}");
    }
    Ok(())
}
