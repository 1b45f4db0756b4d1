//! Trains GameFormer-lite and PTR-GameFormer-lite (the lite with every PTR component: commands,
//! reachable lanes, collision and dynamics losses; `models::gameformer::planning`) with the same data, budget and seed, and compares their
//! open-loop planning with constant velocity and, with `--compare DIR...`, with MTR / PTR (or
//! other GameFormer) checkpoints in planning mode: one table like the paper's Table III (collision %, miss %,
//! planning error at 1 / 3 / 5 s, neighbours' ADE / FDE), under the protocol of
//! `train::planning_eval` for every model.
//!
//! `--quick`: recipe `quick` (480 steps, batch 4, cosine lr) on the synthetic world, ending with
//! one JSON line `{"gameformer": {...}, "ptr_gameformer": {...}, "constant_velocity": {...},
//! "<compare dir name>": {...}}`, each `{"planning": {collision_rate, miss_rate, pe_1s, pe_3s,
//! pe_5s, ade, fde}, "params": ...}`. Pictures: `<out>/<model>/plan_level{k}.png`, the ego's
//! modes and the neighbours' modes at each level of a held-out scene. The flags are
//! `train_mtr`'s (`ptr_examples::cli::train_args`); `--config` names the GameFormer config
//! (`lite`, `official`, `ptr-lite` etc. or a JSON file; default `lite`), `--lr` defaults to 1e-3
//! and the quick recipe's wall-clock cap to 420 s per model here. Each
//! model trains under `<out>/gameformer` and `<out>/ptr_gameformer` (`--resume DIR` resumes both
//! from there).

use std::error::Error;
use std::path::PathBuf;
use std::time::Instant;

use clap::Parser;
use ptr_core::nn::Module;
use ptr_examples::cli::forward_gameformer::gameformer_config;
use ptr_examples::cli::train_args::TrainArgs;
use ptr_examples::cli::train_run::{FeatureSets, TrainBackend as B};
use ptr_models::models::gameformer::checkpoint_io::{
    is_gameformer_checkpoint, load_gameformer_checkpoint,
};
use ptr_models::models::gameformer::planning::ptr_gameformer;
use ptr_models::models::gameformer::GameFormerConfig;
use ptr_models::models::mtr::checkpoint_io::load_mtr_checkpoint;
use ptr_models::planning::CommandVisibility;
use ptr_models::train::gameformer::{
    draw_gameformer_levels, evaluate_gameformer_planning, gameformer_output_lr_groups,
    GameFormerSource, LaneFeatures,
};
use ptr_models::train::planning_eval::{constant_velocity_planning, planning_headline};
use ptr_models::train::{evaluate_planning, Trainer};
use serde_json::json;

/// GameFormer's learning rate for the quick CPU runs (the official: 1e-4 at batch 32 over 20
/// epochs of WOMD; MTR's quick 5e-3 diverges here).
const DEFAULT_LR: f64 = 1e-3;

/// The wall-clock cap per model of `--quick` (module docs).
const QUICK_MAX_SECONDS: f64 = 420.0;

#[derive(Parser, Debug)]
#[command(about = "Train GameFormer-lite and PTR-GameFormer-lite and compare their planning")]
struct Args {
    #[command(flatten)]
    train: TrainArgs,
    /// MTR / PTR / GameFormer checkpoint directories (`train_mtr` / `train_ptr` runs, or a
    /// `train_gameformer` model's `<out>/gameformer`) evaluated in planning mode on the same
    /// held-out scenes.
    #[arg(long, num_args = 1..)]
    compare: Vec<PathBuf>,
    /// The models to train (default both).
    #[arg(long, value_delimiter = ',', default_values = ["gameformer", "ptr_gameformer"])]
    models: Vec<String>,
}

fn main() -> std::process::ExitCode {
    ptr_examples::cli::exit_status("train_gameformer", run())
}

fn run() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    let a = &args.train;
    std::fs::create_dir_all(&a.out)?;
    let (mut recipe, seed) = (a.recipe()?, a.seed);
    if a.lr.is_none() {
        recipe.lr = DEFAULT_LR;
    }
    // The lite trains at about 7 scenes/s on 2 cores (MTR tiny: 34), so the quick recipe's 170 s
    // cap would stop it near step 200 of 480: its own cap, unless --max-seconds.
    if a.max_seconds.is_none() && recipe.name == "quick" {
        recipe.max_seconds = Some(QUICK_MAX_SECONDS);
    }
    let base = gameformer_config(a.config.as_deref().unwrap_or("lite"))?;
    // GameFormer is the base without components; PTR-GameFormer adds every one GameFormer takes.
    let base = GameFormerConfig {
        components: Default::default(),
        ..base
    };
    let run = a.run_data(&recipe)?;
    run.notes.iter().for_each(|n| eprintln!("{n}"));
    let (train, val) = (&run.train, &run.val);
    let schedule = CommandVisibility::paper();
    let mut line = json!({
        "constant_velocity": {"planning": planning_headline(&constant_velocity_planning(val).report)},
    });
    for m in &args.models {
        if !matches!(m.as_str(), "gameformer" | "ptr_gameformer") {
            return Err(format!("--models {m}: expected gameformer or ptr_gameformer").into());
        }
    }
    for (name, cfg) in [
        ("gameformer", base.clone()),
        ("ptr_gameformer", ptr_gameformer(base.clone())),
    ] {
        if !args.models.iter().any(|m| m == name) {
            continue;
        }
        let out = a.out.join(name);
        std::fs::create_dir_all(&out)?;
        let device = Default::default();
        let model = cfg.init::<B>(&device, seed)?;
        let params = model.num_params();
        eprintln!("{name}: {params} parameters, recipe `{}`", recipe.name);
        let groups = recipe
            .output_lr_factor
            .map(|f| gameformer_output_lr_groups(&cfg, f))
            .unwrap_or_default();
        let mut tcfg = recipe.trainer_config(seed, Some(out.clone()), groups);
        tcfg.progress = true;
        let source = GameFormerSource {
            scenarios: std::sync::Arc::new(train.clone()),
            sample: std::sync::Arc::new(cfg.planning_features()),
            loader: recipe.loader_config(seed),
            visibility: cfg.components.commands().map(|_| schedule.clone()),
            lanes: LaneFeatures::for_model(&cfg),
        };
        let mut trainer = match a.resume.as_ref().map(|d| d.join(name)) {
            Some(dir) => Trainer::resume(model, tcfg, &dir, &device)?,
            None => Trainer::new(model, tcfg)?,
        };
        let eval_set: Vec<_> = val.iter().take(recipe.eval_scenes).cloned().collect();
        let t0 = Instant::now();
        let scenes0 = trainer.state.scenes_seen;
        trainer.fit(&source, &mut |m, _| {
            let r = evaluate_gameformer_planning(m, &eval_set, 8).report;
            Ok(planning_headline(&r)
                .into_iter()
                .map(|(k, v)| (format!("planning/{k}"), v))
                .collect())
        })?;
        let summary = trainer.summary(
            trainer.state.scenes_seen - scenes0,
            t0.elapsed().as_secs_f64(),
        );
        eprintln!("{name}: {summary}");
        let model = trainer.model;
        let ev = evaluate_gameformer_planning(&model, val, 8);
        if let Some(scene) = val.first() {
            match draw_gameformer_levels(&model, scene, 10, &out.join("plan")) {
                Ok(files) => eprintln!("{name}: level pictures {files:?}"),
                Err(e) => eprintln!("{name}: no pictures: {e}"),
            }
        }
        line[name] = json!({
            "planning": planning_headline(&ev.report),
            "params": params,
            "skipped": {"train": trainer.state.skipped_scenes, "planning_views": ev.skipped.len()},
        });
    }
    let sample = recipe.sample_config();
    for dir in &args.compare {
        let key = dir
            .file_name()
            .map_or_else(|| dir.display().to_string(), |f| f.to_string_lossy().into());
        line[key.as_str()] = if is_gameformer_checkpoint(dir) {
            let model = load_gameformer_checkpoint::<B>(dir, &Default::default())?;
            let ev = evaluate_gameformer_planning(&model, val, 8);
            json!({
                "planning": planning_headline(&ev.report),
                "params": model.num_params(),
                "config": "gameformer",
            })
        } else {
            let model = load_mtr_checkpoint::<B>(dir, None)?;
            let feats = FeatureSets::for_model(&model.config, &sample, schedule.clone());
            let ev = evaluate_planning(&model, val, &feats.given, 8)?;
            json!({
                "planning": planning_headline(&ev.report),
                "params": model.num_params(),
                "config": model.config.name,
            })
        };
    }
    print!("{}", table(&line));
    std::fs::write(
        a.out.join("metrics.json"),
        serde_json::to_string_pretty(&line)?,
    )?;
    println!("{line}");
    Ok(())
}

/// Table III: one row per model, one column per planning metric.
fn table(line: &serde_json::Value) -> String {
    let cols = [
        ("collision_rate", "coll. %"),
        ("miss_rate", "miss %"),
        ("pe_1s", "pe 1s"),
        ("pe_3s", "pe 3s"),
        ("pe_5s", "pe 5s"),
        ("ade", "ADE"),
        ("fde", "FDE"),
    ];
    let mut out = format!("{:<24}", "model");
    cols.iter().for_each(|(_, h)| out += &format!("{h:>10}"));
    out.push('\n');
    for (model, v) in line.as_object().into_iter().flatten() {
        out += &format!("{model:<24}");
        for (k, _) in cols {
            out += &match v["planning"][k].as_f64() {
                Some(x) => format!("{x:>10.3}"),
                None => format!("{:>10}", "-"),
            };
        }
        out.push('\n');
    }
    out
}
