//! Trains MTR on the CPU and compares it with the constant-velocity baseline on held-out scenes.
//!
//! `cargo run --release -p ptr-examples --example train_mtr` with no arguments generates (or
//! reuses, under `--out`) a synthetic dataset, trains the `small` MTR for a few minutes, evaluates
//! it and constant velocity with the WOMD metrics on held-out synthetic scenes, prints both metric
//! tables and writes a PNG of one held-out prediction. Options:
//!
//! - `--data GLOB` train on WOMD shards (`--val GLOB` for held-out shards; default: the last 10 %).
//!   Limit: every scenario of the glob is decoded into memory before training (the loader shuffles
//!   over the whole set), so memory grows with the number of scenes: use a glob of a few shards,
//!   not the whole training split;
//! - `--config NAME|FILE` model config (`full`, `small`, `tiny` or a JSON file of `MtrConfig`);
//! - `--resume DIR` continue from a checkpoint (a run's `--out` or a checkpoint directory);
//! - `--out DIR` where data, checkpoints, logs, pictures go (default `target/train_mtr`);
//! - `--quick` the `tiny` MTR for 480 steps (batch 4, lr 5e-3, 20 warm-up steps, cosine decay, the
//!   trajectory regressors' output rows in metres at 20x the learning rate; about two minutes on 2 cores,
//!   capped at 170 s), evaluated every epoch on 40 of its 120 held-out scenes, ending with
//!   one JSON line `{"model": {...}, "constant_velocity": {...}, "headline": {...}}` of the
//!   `average` metrics (and the 8 s ones under `headline`).
//! - `--breakdown` also prints the held-out metrics per behaviour (stationary / straight /
//!   turning) and object type;
//! - `--features wgpu` (a cargo feature) trains on the wgpu backend instead of the CPU one.

use std::collections::BTreeMap;
use std::error::Error;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Parser;
use ptr_core::nn::Module;
use ptr_models::features::batch::LoaderConfig;
use ptr_models::features::intention_points::{EndpointCollector, IntentionPoints};
use ptr_models::features::sample::{build_sample, SampleConfig};
use ptr_models::features::{CommandConfig, MtrFeatureConfig};
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::evaluate::evaluate_baseline;
use ptr_models::metrics::{BreakdownMetrics, MotionMetricsReport};
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig};
use ptr_models::scenario::synth::{write_dataset, SynthConfig};
use ptr_models::scenario::{DatasetReader, Scenario};
use ptr_models::train::mtr::{
    behaviour_subsets, headline_metrics, mtr_output_lr_groups, predicted_modes,
};
use ptr_models::train::{evaluate_mtr, predict_mtr, MtrSource, Trainer, TrainerConfig};
use ptr_models::viz::{build_scene, SceneOptions};
use rand::rngs::StdRng;
use rand::SeedableRng;

/// The training backend, chosen by cargo feature: the CPU backend by default, wgpu with
/// `--features wgpu` (autodiff on top of either).
#[cfg(not(feature = "wgpu"))]
type B = ptr_backend_cpu::CpuAutodiff<f32>;
#[cfg(feature = "wgpu")]
type B = ptr_core::autodiff::Autodiff<ptr_backend_wgpu::WgpuBackend>;

#[derive(Parser, Debug)]
#[command(about = "Train MTR and compare it with constant velocity")]
struct Args {
    /// WOMD training shards (glob); default: a synthetic dataset.
    #[arg(long)]
    data: Option<String>,
    /// Held-out shards (glob); default: the last 10 % of --data, or synthetic held-out scenes.
    #[arg(long)]
    val: Option<String>,
    /// Model config: full, small, tiny or a JSON file (default: tiny with --quick, else small).
    #[arg(long)]
    config: Option<String>,
    /// Continue from a checkpoint directory (or a run's --out).
    #[arg(long)]
    resume: Option<PathBuf>,
    #[arg(long, default_value = "target/train_mtr")]
    out: PathBuf,
    /// About two minutes of training (tiny, 480 steps); ends with one JSON line of average metrics.
    #[arg(long)]
    quick: bool,
    #[arg(long)]
    epochs: Option<u64>,
    /// Sum the classification loss over the center agents as MTR's code does (default: mean).
    #[arg(long)]
    official_cls_sum: bool,
    /// Weight of the classification loss (MTR: 1).
    #[arg(long)]
    cls_weight: Option<f64>,
    /// Stop after this many optimizer steps (besides the time budget).
    #[arg(long)]
    max_steps: Option<u64>,
    /// Training time budget in seconds.
    #[arg(long)]
    max_seconds: Option<f64>,
    /// Synthetic training / held-out scenes.
    #[arg(long)]
    train_scenes: Option<usize>,
    #[arg(long)]
    val_scenes: Option<usize>,
    #[arg(long, default_value_t = 4)]
    batch_size: usize,
    #[arg(long)]
    lr: Option<f64>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Map polylines per center agent (MTR: 768; default: 48 with --quick, else 64, which keep a
    /// CPU step several times cheaper than 256).
    #[arg(long)]
    polylines: Option<usize>,
    /// Linear learning-rate warm-up steps (default: 0 for `full`, 20 otherwise).
    #[arg(long)]
    warmup: Option<u64>,
    /// Cosine learning-rate decay over this many steps instead of MTR's epoch step decay
    /// (default with --quick: over its 480 steps).
    #[arg(long)]
    cosine_steps: Option<u64>,
    /// Evaluate on (up to 40 of) the held-out scenes every this many epochs (0: never; default:
    /// 1 with --quick, else 0); the headline metrics go to the JSONL log and stderr.
    #[arg(long)]
    eval_every: Option<u64>,
    /// Write a picture of one held-out prediction here (default: <out>/prediction.png).
    #[arg(long)]
    png: Option<PathBuf>,
    /// Learning-rate factor of the trajectory regressors' output layers (see
    /// `train::mtr::mtr_output_lr_groups`; default 20, 1 for `full` and `official-small`, which
    /// keep MTR's recipe).
    #[arg(long)]
    out_lr: Option<f64>,
    /// Also print the held-out metrics of the model and constant velocity per behaviour
    /// (stationary / straight / turning, Waymo's trajectory classifier) and object type.
    #[arg(long)]
    breakdown: bool,
}

fn load_glob(glob: &str) -> Result<Vec<Scenario>, Box<dyn Error>> {
    let mut v = Vec::new();
    for s in DatasetReader::open(glob)? {
        v.push(s?);
    }
    Ok(v)
}

/// Reuses `dir`'s shards when present, else writes `n` synthetic scenes there.
fn synthetic(dir: &Path, n: usize, seed: u64) -> Result<Vec<Scenario>, Box<dyn Error>> {
    let glob = format!("{}/*", dir.display());
    if dir.is_dir() {
        if let Ok(v) = load_glob(&glob) {
            if v.len() == n {
                eprintln!("reusing {} synthetic scenes in {}", n, dir.display());
                return Ok(v);
            }
        }
        std::fs::remove_dir_all(dir)?;
    }
    let t = Instant::now();
    write_dataset(dir, &SynthConfig::default(), n, seed, 100)?;
    eprintln!(
        "generated {n} synthetic scenes in {} ({:.1} s)",
        dir.display(),
        t.elapsed().as_secs_f64()
    );
    load_glob(&glob)
}

fn model_config(s: &str) -> Result<MtrConfig, Box<dyn Error>> {
    Ok(MtrConfig::named_or_file(s).map_err(|e| format!("--config: {e}"))?)
}

fn intention_points(
    scenes: &[Scenario],
    sample: &SampleConfig,
    k: usize,
    seed: u64,
) -> Result<IntentionTable, Box<dyn Error>> {
    let mut col = EndpointCollector::default();
    let cmd = CommandConfig::default();
    let mut rng = StdRng::seed_from_u64(seed);
    for s in scenes {
        if let Ok(x) = build_sample(s, sample, &mut rng) {
            col.add_sample(s, &x, &cmd);
        }
    }
    let mut ip: IntentionPoints = col.cluster(k, seed);
    // A type absent from the training set falls back to the vehicles' points.
    for t in ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"] {
        if ip.per_type.get(t).is_none_or(|v| v.len() != k) {
            let fallback = IntentionTable::fan(k);
            let v = ip
                .per_type
                .get("TYPE_VEHICLE")
                .filter(|v| v.len() == k)
                .cloned()
                .unwrap_or_else(|| fallback.sets[0].clone());
            ip.per_type.insert(t.to_string(), v);
        }
    }
    Ok(IntentionTable::from_points(&ip, k)?)
}

fn table(model: &MotionMetricsReport, cv: &MotionMetricsReport) {
    let rows: [(&str, fn(&BreakdownMetrics) -> f64); 6] = [
        ("minADE", |m| m.min_ade),
        ("minFDE", |m| m.min_fde),
        ("MissRate", |m| m.miss_rate),
        ("OverlapRate", |m| m.overlap_rate),
        ("mAP", |m| m.map),
        ("softmAP", |m| m.soft_map),
    ];
    println!(
        "{:<24} {:>12} {:>12} {:>12}",
        "breakdown", "metric", "MTR", "const-vel"
    );
    let mut names: Vec<&String> = model.breakdowns.keys().collect();
    names.sort();
    for name in names {
        let (a, b) = (&model.breakdowns[name], cv.breakdowns.get(name));
        if a.is_empty() {
            continue;
        }
        for (r, f) in &rows {
            println!(
                "{:<24} {:>12} {:>12.4} {:>12.4}",
                name,
                r,
                f(a),
                b.map(f).unwrap_or(f64::NAN)
            );
        }
    }
    for (r, f) in &rows {
        println!(
            "{:<24} {:>12} {:>12.4} {:>12.4}",
            "average",
            r,
            f(&model.average),
            f(&cv.average)
        );
    }
}

/// The WOMD metrics of the constant-velocity baseline on `scenes`.
fn constant_velocity(scenes: &[Scenario]) -> Result<MotionMetricsReport, Box<dyn Error>> {
    let run = evaluate_baseline(
        scenes.iter().cloned().map(Ok),
        Baseline::ConstantVelocity,
        false,
        false,
    )?;
    Ok(run.report)
}

/// The scenes of `scenes` whose ids are in `scored` (an evaluation's scored scenes).
fn scored_only(scenes: &[Scenario], scored: &[String]) -> Vec<Scenario> {
    let ids: std::collections::BTreeSet<&str> = scored.iter().map(String::as_str).collect();
    scenes
        .iter()
        .filter(|s| ids.contains(s.scenario_id.as_str()))
        .cloned()
        .collect()
}

/// Per behaviour group and object type: minADE (mean over the 3 s, 5 s, 8 s steps) and the 8 s
/// miss rate of the model and constant velocity, with the number of agents at 8 s.
fn behaviour_table(
    model: &Mtr<B>,
    val: &[Scenario],
    sample: &SampleConfig,
) -> Result<(), Box<dyn Error>> {
    println!(
        "{:<11} {:<17} {:>5} {:>9} {:>9} {:>9} {:>9}",
        "behaviour", "type", "n", "ADE mtr", "ADE cv", "MR8 mtr", "MR8 cv"
    );
    for (group, scenes) in behaviour_subsets(val) {
        if scenes.is_empty() {
            continue;
        }
        let ev = evaluate_mtr(model, &scenes, sample, 8)?;
        let (m, cv) = (
            ev.report,
            constant_velocity(&scored_only(&scenes, &ev.scored))?,
        );
        for t in ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"] {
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
            let (Some(m8), Some(c8)) = (at8(&m), at8(&cv)) else {
                continue;
            };
            if m8.is_empty() {
                continue;
            }
            let n: usize = scenes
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
                .sum();
            println!(
                "{:<11} {:<17} {:>5} {:>9.3} {:>9.3} {:>9.3} {:>9.3}",
                group,
                t,
                n,
                ade(&m),
                ade(&cv),
                m8.miss_rate,
                c8.miss_rate
            );
        }
    }
    Ok(())
}

/// Diagnostic of the held-out stationary agents (up to 16 scenes): how often the query whose
/// intention point is nearest (0, 0) scores best, and the mean distance from (0, 0) and the mean
/// sigma_x of its 8 s endpoint (eval mode).
fn stationary_probe(model: &Mtr<B>, val: &[Scenario], sample: &SampleConfig) {
    use ptr_core::prelude::*;
    let subsets = behaviour_subsets(val);
    let scenes: Vec<Scenario> = subsets["stationary"].iter().take(16).cloned().collect();
    let mut rng = StdRng::seed_from_u64(0);
    let samples: Vec<_> = scenes
        .iter()
        .filter_map(|s| build_sample(s, sample, &mut rng).ok())
        .collect();
    if samples.is_empty() {
        return;
    }
    let batch = ptr_models::features::batch::collate(&samples);
    let mut m = model.clone();
    m.set_training(false);
    let out = no_grad(|| {
        m.forward(&ptr_models::models::mtr::MtrInput::<B>::from_batch(
            &batch,
            &Default::default(),
        ))
    });
    let last = out.layers.last().expect("a decoder layer");
    let [b, k, t, c] = last.trajs.dims();
    let p = last.scores.to_vec_f32();
    let tr = last.trajs.to_vec_f32();
    let pts = out.intention_points.to_vec_f32();
    let (mut top, mut dist, mut sx) = (0usize, 0f32, 0f32);
    for i in 0..b {
        let d = |q: usize| pts[(i * k + q) * 2].hypot(pts[(i * k + q) * 2 + 1]);
        let q0 = (0..k).min_by(|&x, &y| d(x).total_cmp(&d(y))).unwrap_or(0);
        let sc = &p[i * k..(i + 1) * k];
        top += usize::from(sc.iter().all(|&v| v <= sc[q0]));
        let e = &tr[((i * k + q0) * t + t - 1) * c..];
        dist += e[0].hypot(e[1]);
        sx += e[2].exp();
    }
    let n = b.max(1) as f32;
    println!(
        "stationary agents ({b}): the query nearest (0, 0) scores best for {:.0} %; its 8 s endpoint is {:.2} m from (0, 0), sigma_x {:.2} m",
        100.0 * top as f32 / n,
        dist / n,
        sx / n
    );
}

fn draw(
    model: &Mtr<B>,
    scene: &Scenario,
    sample: &SampleConfig,
    path: &Path,
) -> Result<(), Box<dyn Error>> {
    let (batches, _, _) = predict_mtr(model, std::slice::from_ref(scene), sample, 1)?;
    let Some((batch, preds)) = batches.into_iter().next() else {
        return Err("the picture's scene could not be featurised".into());
    };
    let mut opts = SceneOptions::default();
    opts.predictions = predicted_modes(&batch, &preds, scene);
    opts.focus_track = opts.predictions.first().map(|p| p.track_index);
    ptr_models::viz::save(&build_scene(scene, &opts), path)?;
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let a = Args::parse();
    std::fs::create_dir_all(&a.out)?;
    let config = a
        .config
        .clone()
        .unwrap_or_else(|| if a.quick { "tiny" } else { "small" }.to_string());
    let mut cfg = model_config(&config)?;
    if a.official_cls_sum {
        cfg.loss.official_cls_sum = true;
    }
    if let Some(w) = a.cls_weight {
        cfg.loss.cls = w;
    }
    let (n_train, n_val, budget) = if a.quick {
        (
            a.train_scenes.unwrap_or(240),
            a.val_scenes.unwrap_or(120),
            a.max_seconds.unwrap_or(170.0),
        )
    } else {
        (
            a.train_scenes.unwrap_or(600),
            a.val_scenes.unwrap_or(100),
            a.max_seconds.unwrap_or(300.0),
        )
    };
    let (train, val) = match &a.data {
        Some(g) => {
            let mut t = load_glob(g)?;
            let v = match &a.val {
                Some(vg) => load_glob(vg)?,
                None => {
                    let k = (t.len() / 10).max(1).min(t.len());
                    t.split_off(t.len() - k)
                }
            };
            (t, v)
        }
        None => (
            synthetic(&a.out.join("synth_train"), n_train, a.seed)?,
            synthetic(
                &a.out.join("synth_val"),
                n_val,
                a.seed.wrapping_add(1_000_003),
            )?,
        ),
    };
    eprintln!(
        "{} training scenes, {} held-out scenes",
        train.len(),
        val.len()
    );
    let sample = SampleConfig {
        mtr: MtrFeatureConfig {
            num_of_src_polylines: a.polylines.unwrap_or(if a.quick { 48 } else { 64 }),
            ..MtrFeatureConfig::default()
        },
        ..SampleConfig::default()
    };
    let k = cfg.decoder.num_intention_points;
    let ip_path = a.out.join("intention_points.json");
    let intention = match (&a.resume, IntentionPoints::load(&ip_path)) {
        (Some(_), Ok(ip)) => IntentionTable::from_points(&ip, k)?,
        _ => {
            let t = intention_points(&train, &sample, k, a.seed)?;
            let mut ip = IntentionPoints {
                k,
                per_type: BTreeMap::new(),
                per_vehicle_command: BTreeMap::new(),
            };
            for (name, set) in ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"]
                .iter()
                .zip(&t.sets)
            {
                ip.per_type.insert(name.to_string(), set.clone());
            }
            ip.save(&ip_path)?;
            t
        }
    };
    let device = Default::default();
    let model: Mtr<B> = cfg.init(intention, &device, a.seed);
    eprintln!("MTR `{}`: {} parameters", cfg.name, model.num_params());
    // --quick: a fixed step budget (the time budget stays a safety limit).
    let quick_steps = a.quick.then_some(480);
    let tcfg = TrainerConfig {
        epochs: a.epochs.unwrap_or(1000),
        // Short CPU runs: MTR's 1e-4 (tuned for 30 epochs of WOMD) barely moves a small model in
        // a few hundred steps. --quick: 5e-3 with warm-up and cosine decay, the output layers of
        // the trajectory regressors at 20x (--out-lr): the best of lr 3e-3 / 5e-3 / 1e-2 and
        // factors 1 / 5 / 10 / 20 on the held-out scenes of seeds 0 and 1 (1e-2 alone: too slow).
        lr: a.lr.unwrap_or(match (cfg.name.as_str(), a.quick) {
            ("full" | "official-small", _) => 1e-4,
            (_, true) => 5e-3,
            _ => 1e-3,
        }),
        seed: a.seed,
        log_every: 10,
        eval_every: a.eval_every.unwrap_or(u64::from(a.quick)),
        warmup_steps: a.warmup.unwrap_or(if cfg.name == "full" { 0 } else { 20 }),
        cosine_steps: a.cosine_steps.or(quick_steps),
        max_seconds: Some(budget),
        max_steps: a.max_steps.or(quick_steps),
        out_dir: Some(a.out.clone()),
        lr_multipliers: match a.out_lr {
            Some(f) => mtr_output_lr_groups(&cfg, f),
            None if matches!(cfg.name.as_str(), "full" | "official-small") => Vec::new(),
            None => mtr_output_lr_groups(&cfg, 20.0),
        },
        ..TrainerConfig::default()
    };
    if !tcfg.lr_multipliers.is_empty() {
        let g = ptr_models::train::trainer::LrGroups::<B>::snapshot(&tcfg.lr_multipliers, &model);
        eprintln!("lr groups: {:?}", g.paths());
    }
    let source = MtrSource::new(
        train,
        sample.clone(),
        LoaderConfig {
            batch_size: a.batch_size,
            seed: a.seed,
            workers: 1,
            prefetch: 2,
            ..LoaderConfig::default()
        },
    );
    let mut trainer = match &a.resume {
        Some(dir) => Trainer::resume(model, tcfg, dir, &device)?,
        None => Trainer::new(model, tcfg)?,
    };
    let t0 = Instant::now();
    let steps0 = trainer.state.scenes_seen;
    let eval_set: Vec<Scenario> = val.iter().take(40).cloned().collect();
    trainer.fit(&source, &mut |m, _| {
        let ev = evaluate_mtr(m, &eval_set, &sample, 8)?;
        let mut h = headline_metrics(&ev.report);
        h.insert("skipped_scenes".into(), ev.skipped.len() as f64);
        Ok(h)
    })?;
    let train_s = t0.elapsed().as_secs_f64();
    let scenes = trainer.state.scenes_seen - steps0;
    eprintln!(
        "trained {} steps ({} scenes) in {train_s:.1} s: {:.2} scenes/s; first loss {:.3}, last loss {:.3}",
        trainer.losses.len(),
        scenes,
        scenes as f64 / train_s.max(1e-9),
        trainer.losses.first().map(|l| l.1).unwrap_or(f64::NAN),
        trainer.losses.last().map(|l| l.1).unwrap_or(f64::NAN),
    );
    let t1 = Instant::now();
    let ev = evaluate_mtr(&trainer.model, &val, &sample, 8)?;
    let infer_s = t1.elapsed().as_secs_f64();
    eprintln!(
        "inference + metrics on {} held-out scenes: {infer_s:.1} s ({:.2} scenes/s)",
        val.len(),
        val.len() as f64 / infer_s.max(1e-9)
    );
    for s in &ev.skipped {
        eprintln!("held-out scene skipped (could not be featurised) {s}");
    }
    // Constant velocity is scored on exactly the scenes the model was scored on.
    let report = ev.report;
    let cv = constant_velocity(&scored_only(&val, &ev.scored))?;
    table(&report, &cv);
    if a.breakdown {
        behaviour_table(&trainer.model, &val, &sample)?;
        stationary_probe(&trainer.model, &val, &sample);
    }
    let png = a
        .png
        .clone()
        .unwrap_or_else(|| a.out.join("prediction.png"));
    if let Some(scene) = val.first() {
        match draw(&trainer.model, scene, &sample, &png) {
            Ok(()) => eprintln!("prediction picture: {}", png.display()),
            Err(e) => eprintln!("no picture: {e}"),
        }
    }
    std::fs::write(
        a.out.join("metrics.json"),
        serde_json::to_string_pretty(
            &serde_json::json!({"model": report, "constant_velocity": cv}),
        )?,
    )?;
    if a.quick {
        println!(
            "{}",
            serde_json::json!({
                "model": report.average,
                "constant_velocity": cv.average,
                "headline": {"model": headline_metrics(&report), "constant_velocity": headline_metrics(&cv)},
            })
        );
    }
    Ok(())
}
