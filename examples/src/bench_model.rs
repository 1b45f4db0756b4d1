//! Whole-model benchmark section (issue 19 item 3; DESIGN.md section 11): MTR and PTR at the
//! `full`, `small` and `tiny` widths on three inputs, the shared real scenario 637f20cafde22ff8 (its 3
//! tracks_to_predict as center agents, 768 map polylines; `637f1`: its first one only, batch 1)
//! and a synthetic scene with 4 center agents. Per (model, config, input): eval forward ms (no autodiff), and one training step split as
//! forward + loss / backward / clip + AdamW (the trainer's order, grad clip 1000 as MTR), with the
//! peak RSS of each measurement's process.
//!
//! Each measurement runs in a child process (the bench binary re-run with `--model-child`), so the
//! peak RSS (`VmHWM`) is that of a process which builds only that model (and for training its
//! optimizer) and runs only those steps, as the issue asks. Timings are the median of 3 after 1
//! warm-up. Keys: `{mtr,ptr}_{full,small,tiny}_{637f,synth4}_{forward_ms, forward_peak_rss_mb,
//! train_step_ms, train_forward_loss_ms, train_backward_ms, train_optimizer_ms,
//! train_peak_rss_mb}`; without the WOMD fixture the 637f rows are skipped with a reason. The
//! official PyTorch MTR's figures on this machine (issue 19) are 3.04 s per training step and 1.27 s
//! eval forward at B = 3, 2.7 GB peak RSS.

use std::process::Command;
use std::time::Instant;

use crate::bench_gameformer::median_ms;
use ptr_core::prelude::*;
use ptr_models::features::batch::{collate, MtrBatch};
use ptr_models::features::intention_points::IntentionPoints;
use ptr_models::features::sample::{build_sample, SampleConfig};
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig, MtrInput};
use ptr_models::models::ptr::{self, LOSS_CURRICULUM_START};
use ptr_models::scenario::fixtures::fixture;
use ptr_models::scenario::read_scenarios;
use ptr_models::scenario::synth::{generate, generate_dataset, SynthConfig};
use ptr_models::scenario::Scenario;
use ptr_models::train::mtr_eval_stream::{evaluate_mtr_stream, StreamEvalConfig};
use ptr_models::train::{TrainContext, TrainModel};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde_json::{Map, Value};

/// The models, widths and inputs of the section, in the order they run.
const MODELS: [&str; 2] = ["mtr", "ptr"];
const CONFIGS: [&str; 3] = ["tiny", "small", "full"];
/// `637f1`: the real scenario with its first track to predict only (batch 1).
const SCENES: [&str; 3] = ["637f", "637f1", "synth4"];
/// Center agents of the synthetic input (the "batch of 4 center agents").
const SYNTH_CENTERS: usize = 4;
/// The trainer's default gradient clip (MTR's official value).
const GRAD_CLIP: f64 = 1000.0;

/// What one child process measures.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Measure {
    Forward,
    Train,
    /// Streamed evaluation (`evaluate_mtr_stream`, metrics included) of `EVAL_SCENES` synthetic
    /// scenes: scenes/s of inference.
    Evaluate,
}

impl Measure {
    fn name(self) -> &'static str {
        match self {
            Measure::Forward => "forward",
            Measure::Train => "train",
            Measure::Evaluate => "evaluate",
        }
    }
}

/// Synthetic scenes of the inference-throughput measurement.
const EVAL_SCENES: usize = 32;

/// Runs every (model, config, scene, measure) in a child process of `exe` and merges the keys
/// the children print into `out`. `--only model` runs this; `PTR_BENCH_MODEL_CONFIGS=tiny,small`
/// (comma list) restricts the widths.
pub fn bench_model(out: &mut Map<String, Value>) {
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            out.insert("model_skipped".into(), format!("current_exe: {e}").into());
            return;
        }
    };
    let configs: Vec<String> = match std::env::var("PTR_BENCH_MODEL_CONFIGS") {
        Ok(v) => v.split(',').map(|s| s.trim().to_string()).collect(),
        Err(_) => CONFIGS.iter().map(|s| s.to_string()).collect(),
    };
    for model in MODELS {
        for config in &configs {
            let runs = SCENES
                .iter()
                .flat_map(|s| [(*s, "forward"), (*s, "train")])
                .chain([("synth", "evaluate")]);
            for (scene, measure) in runs {
                {
                    let run = Command::new(&exe)
                        .args(["--model-child", model, config, scene, measure])
                        .output();
                    let prefix = format!("{model}_{config}_{scene}_{measure}");
                    match run {
                        Ok(o) if o.status.success() => {
                            match serde_json::from_slice::<Map<String, Value>>(&o.stdout) {
                                Ok(m) => out.extend(m),
                                Err(e) => {
                                    out.insert(format!("{prefix}_error"), e.to_string().into());
                                }
                            }
                        }
                        Ok(o) => {
                            let err = String::from_utf8_lossy(&o.stderr);
                            let line = err.lines().last().unwrap_or("no output").to_string();
                            out.insert(format!("{prefix}_error"), line.into());
                        }
                        Err(e) => {
                            out.insert(format!("{prefix}_error"), e.to_string().into());
                        }
                    }
                }
            }
        }
    }
}

/// The child's entry: `args` = `[model, config, scene, measure]`. Prints one JSON object of its
/// keys (or `{prefix}_skipped`) on stdout; exits non-zero on a bad argument.
pub fn model_child<B: AutodiffBackend>(args: &[String]) -> Result<Map<String, Value>, String> {
    let [model, config, scene, measure] = args else {
        return Err("--model-child MODEL CONFIG SCENE forward|train".into());
    };
    let measure = match measure.as_str() {
        "forward" => Measure::Forward,
        "train" => Measure::Train,
        "evaluate" => Measure::Evaluate,
        m => return Err(format!("unknown measure {m:?} (forward|train|evaluate)")),
    };
    let cfg = match model.as_str() {
        "mtr" => MtrConfig::named(config),
        "ptr" => ptr::named(config),
        m => return Err(format!("unknown model {m:?} (mtr|ptr)")),
    }
    .ok_or_else(|| format!("unknown config {config:?}"))?;
    let prefix = format!("{model}_{config}_{scene}");
    let mut out = Map::new();
    if measure == Measure::Evaluate {
        let (sps, agents) = evaluate_rate::<B::Inner>(&cfg)?;
        out.insert(
            format!("{prefix}_evaluate_scenes_per_s"),
            round1(sps).into(),
        );
        out.insert(format!("{prefix}_evaluate_center_agents"), agents.into());
    } else {
        let scenario = match scene.as_str() {
            "637f" => match real_scenario() {
                Ok(s) => s,
                Err(why) => {
                    out.insert(format!("{prefix}_skipped"), why.into());
                    return Ok(out);
                }
            },
            "637f1" => match real_scenario() {
                Ok(mut s) => {
                    s.tracks_to_predict.truncate(1);
                    s
                }
                Err(why) => {
                    out.insert(format!("{prefix}_skipped"), why.into());
                    return Ok(out);
                }
            },
            "synth4" => synthetic_scenario(),
            s => return Err(format!("unknown scene {s:?} (637f|637f1|synth4)")),
        };
        let batch = batch_for(&scenario, &cfg)?;
        out.insert(format!("{prefix}_center_agents"), batch.num_center().into());
        let intention = intention_table(&cfg)?;
        if measure == Measure::Forward {
            let m: Mtr<B::Inner> = cfg.init(intention, &Default::default(), 0);
            let m = m.eval();
            let input = MtrInput::from_batch(&batch, &Default::default());
            let ms = median_ms(|| {
                let o = m.forward(&input);
                std::hint::black_box(o.layers.last().map(|l| l.scores.to_vec_f64()));
            });
            out.insert(format!("{prefix}_forward_ms"), round1(ms).into());
        } else {
            let (total, fl, bw, opt) = train_step::<B>(&cfg, intention, &batch);
            out.insert(format!("{prefix}_train_step_ms"), round1(total).into());
            out.insert(format!("{prefix}_train_forward_loss_ms"), round1(fl).into());
            out.insert(format!("{prefix}_train_backward_ms"), round1(bw).into());
            out.insert(format!("{prefix}_train_optimizer_ms"), round1(opt).into());
        }
    }
    if let Some(mb) = peak_rss_mb() {
        out.insert(
            format!("{prefix}_{}_peak_rss_mb", measure.name()),
            round1(mb).into(),
        );
    }
    Ok(out)
}

/// Medians of (step, forward + loss, backward, clip + AdamW) in ms over 3 steps after 1 warm-up,
/// at a progress past PTR's loss curriculum start (so collision and dynamics are in the step).
fn train_step<B: AutodiffBackend>(
    cfg: &MtrConfig,
    intention: IntentionTable,
    batch: &MtrBatch,
) -> (f64, f64, f64, f64) {
    let mut m: Mtr<B> = cfg.init(intention, &Default::default(), 0);
    m = m.train().require_grad();
    let mut opt = AdamW::new(AdamWConfig::default());
    let total_steps = 100u64;
    let late = (LOSS_CURRICULUM_START * total_steps as f64).ceil() as u64 + 1;
    let mut rows = Vec::new();
    for i in 0..4u64 {
        let ctx = TrainContext::new(0, 0, late + i, Some(total_steps));
        let t0 = Instant::now();
        let (loss, _) = m.train_loss(batch, &ctx);
        let t1 = Instant::now();
        let mut g = loss.backward();
        let t2 = Instant::now();
        clip_grad_norm(&m, &mut g, GRAD_CLIP);
        opt.step(1e-4, &mut m, &g);
        let t3 = Instant::now();
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        if i > 0 {
            rows.push([ms(t0, t3), ms(t0, t1), ms(t1, t2), ms(t2, t3)]);
        }
    }
    let med = |j: usize| {
        let mut v: Vec<f64> = rows.iter().map(|r| r[j]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (med(0), med(1), med(2), med(3))
}

/// Scenes/s and center agents of a streamed evaluation of `EVAL_SCENES` synthetic scenes
/// (fresh weights: the shapes set the time), featurisation and metrics included.
fn evaluate_rate<B: Backend>(cfg: &MtrConfig) -> Result<(f64, usize), String> {
    let m: Mtr<B> = cfg.init(intention_table(cfg)?, &Default::default(), 0);
    let scenes = generate_dataset(&SynthConfig::default(), EVAL_SCENES, 11);
    let sample = if cfg.components.is_empty() {
        SampleConfig::default()
    } else {
        SampleConfig::ptr().with_command_visibility(0.0, false)
    };
    let ev = evaluate_mtr_stream(
        &m,
        scenes.into_iter().map(Ok),
        &sample,
        &StreamEvalConfig::default(),
        |_| {},
    )
    .map_err(|e| e.to_string())?;
    Ok((ev.scenes_per_s(), ev.center_agents))
}

/// The shipped synthetic-world intention points (with the per-command sets PTR's commands read)
/// at `cfg`'s count: the values do not change the time, the sets' presence does.
/// Smaller configs take each set's first `k` points.
fn intention_table(cfg: &MtrConfig) -> Result<IntentionTable, String> {
    let k = cfg.decoder.num_intention_points;
    let mut ip = IntentionPoints::synthetic_default();
    for v in ip
        .per_type
        .values_mut()
        .chain(ip.per_vehicle_command.values_mut())
    {
        v.truncate(k);
    }
    ip.k = k;
    IntentionTable::from_points(&ip, k).map_err(|e| e.to_string())
}

/// The features `cfg` reads (commands and reachable lanes for PTR) of `scenario`, one batch.
fn batch_for(scenario: &Scenario, cfg: &MtrConfig) -> Result<MtrBatch, String> {
    let sample_cfg = if cfg.components.is_empty() {
        SampleConfig::default()
    } else {
        SampleConfig::ptr().for_components(&cfg.components)
    };
    let mut rng = StdRng::seed_from_u64(0);
    let s = build_sample(scenario, &sample_cfg, &mut rng).map_err(|e| e.to_string())?;
    Ok(collate(&[s]))
}

fn real_scenario() -> Result<Scenario, String> {
    let path = fixture("womd/motion_data_one_scenario.tfrecord")
        .ok_or("fixture womd/motion_data_one_scenario.tfrecord not found")?;
    read_scenarios(&path)
        .map_err(|e| e.to_string())?
        .into_iter()
        .next()
        .ok_or_else(|| format!("{}: no scenario", path.display()))
}

/// The first synthetic scene (seeds 0, 1, ...) with `SYNTH_CENTERS` tracks_to_predict.
fn synthetic_scenario() -> Scenario {
    let cfg = SynthConfig {
        max_tracks_to_predict: SYNTH_CENTERS,
        ..SynthConfig::default()
    };
    (0u64..)
        .map(|seed| generate(&cfg, seed))
        .find(|s| s.tracks_to_predict.len() == SYNTH_CENTERS)
        .expect("some seed has the maximum number of tracks to predict")
}

fn round1(v: f64) -> f64 {
    (v * 10.0).round() / 10.0
}

/// This process's peak resident set (`VmHWM` of `/proc/self/status`) in MB (10^6 bytes), or
/// `None` off Linux.
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = s
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb * 1024.0 / 1e6)
}
