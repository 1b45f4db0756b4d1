//! GameFormer-lite and PTR-GameFormer training end to end on small synthetic sets
//! (`ptr_models::train::gameformer`): resuming from a checkpoint continues with the same losses
//! as an uninterrupted run (dropout and the neighbours' command masking included) and the run
//! directory loads back as the trained model, and a short training run of a narrow lite plans
//! better than constant velocity at 5 s on held-out scenes.

use std::collections::BTreeMap;
use std::sync::Arc;

use ptr_backend_cpu::CpuAutodiff;
use ptr_core::nn::Module;
use ptr_models::features::batch::LoaderConfig;
use ptr_models::features::planning_sample::PlanningConfig;
use ptr_models::models::gameformer::checkpoint_io::{
    is_gameformer_checkpoint, load_gameformer, load_gameformer_checkpoint, save_gameformer,
};
use ptr_models::models::gameformer::planning::ptr_gameformer;
use ptr_models::models::gameformer::GameFormerConfig;
use ptr_models::planning::CommandVisibility;
use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
use ptr_models::scenario::Scenario;
use ptr_models::train::gameformer::{
    evaluate_gameformer_planning, gameformer_output_lr_groups, make_planning_batch,
    GameFormerSource, LaneFeatures,
};
use ptr_models::train::planning_eval::constant_velocity_planning;
use ptr_models::train::{Recipe, Trainer, TrainerConfig};

type B = CpuAutodiff<f32>;

fn source(
    scenes: Vec<Scenario>,
    feats: PlanningConfig,
    cfg: &GameFormerConfig,
    bs: usize,
    seed: u64,
) -> GameFormerSource {
    GameFormerSource {
        lanes: LaneFeatures::for_model(cfg),
        scenarios: Arc::new(scenes),
        sample: Arc::new(feats),
        loader: LoaderConfig {
            batch_size: bs,
            seed,
            workers: 2,
            prefetch: 2,
            ..LoaderConfig::default()
        },
        visibility: Some(CommandVisibility::paper()),
    }
}

/// Small widths and maps (the resume test needs few steps, not a good model).
fn small() -> (GameFormerConfig, PlanningConfig) {
    let cfg = GameFormerConfig {
        d_model: 32,
        n_heads: 4,
        d_ffn: 64,
        encoder_layers: 1,
        levels: 1,
        modes: 3,
        neighbors: 3,
        map_points: 20,
        segment: 10,
        dropout: 0.1,
        ..GameFormerConfig::lite()
    };
    let feats = PlanningConfig {
        num_neighbors: 3,
        lanes_per_agent: 2,
        lane_points: 20,
        crosswalks_per_agent: 1,
        crosswalk_points: 20,
        ..PlanningConfig::default()
    };
    (cfg, feats)
}

/// PTR-GameFormer (commands, reachable lanes, collision, dynamics; dropout on) trained 6 steps, and trained 4
/// steps then resumed from its checkpoint by a model of another init seed: the last 2 losses
/// are identical, so the resumed run sees the same batches, command draws, dropout masks and
/// curriculum weights.
#[test]
fn resume_continues_with_identical_losses() {
    let (cfg, feats) = small();
    let cfg = ptr_gameformer(cfg);
    let scenes = generate_dataset(&SynthConfig::light(), 6, 11);
    let dev = Default::default();
    let tcfg = |out: &std::path::Path, max_steps: Option<u64>| TrainerConfig {
        epochs: 2,
        lr: 1e-3,
        seed: 5,
        max_steps,
        log_every: 1,
        out_dir: Some(out.to_path_buf()),
        progress: false,
        lr_multipliers: gameformer_output_lr_groups(&cfg, 20.0),
        ..TrainerConfig::default()
    };
    let (full_tmp, part_tmp) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let src = || source(scenes.clone(), feats.clone(), &cfg, 2, 9);
    let mut full =
        Trainer::new(cfg.init::<B>(&dev, 2).unwrap(), tcfg(full_tmp.path(), None)).unwrap();
    full.fit(&src(), &mut |_, _| Ok(BTreeMap::new())).unwrap();
    assert_eq!(full.losses.len(), 6);
    let mut first = Trainer::new(
        cfg.init::<B>(&dev, 2).unwrap(),
        tcfg(part_tmp.path(), Some(4)),
    )
    .unwrap();
    first.fit(&src(), &mut |_, _| Ok(BTreeMap::new())).unwrap();
    assert_eq!(first.state.step, 4);
    drop(first);
    let mut resumed = Trainer::resume(
        cfg.init::<B>(&dev, 77).unwrap(),
        tcfg(part_tmp.path(), None),
        &part_tmp.path().join("checkpoints"),
        &dev,
    )
    .unwrap();
    resumed
        .fit(&src(), &mut |_, _| Ok(BTreeMap::new()))
        .unwrap();
    assert_eq!(resumed.losses, full.losses[4..].to_vec());
    // The run directory loads as the trained model (config.json with its components, strict
    // weights): the same plans as the trainer's own model.
    let loaded = load_gameformer_checkpoint::<B>(full_tmp.path(), &dev).unwrap();
    assert_eq!(loaded.config, cfg);
    assert!(is_gameformer_checkpoint(full_tmp.path()));
    let levels = |m: &ptr_models::models::gameformer::GameFormer<B>| {
        let lanes = LaneFeatures::for_model(&cfg);
        let batch = make_planning_batch(&scenes, (&feats, lanes.as_ref()), &[0, 1], 1.0, 0, (0, 0))
            .unwrap()
            .batch;
        let mut m = m.clone();
        m.set_training(false);
        let out = m.forward_agents(&batch.input::<B>(&dev), Some(&batch.agents()));
        out.levels
            .iter()
            .map(|l| (l.interactions.to_vec_f32(), l.scores.to_vec_f32()))
            .collect::<Vec<_>>()
    };
    assert_eq!(levels(&full.model), levels(&loaded));
    let log = std::fs::read_to_string(part_tmp.path().join("train.jsonl")).unwrap();
    for key in [
        "level_k_loss",
        "loss_collision",
        "loss_dynamics",
        "level1/interaction",
    ] {
        assert!(log.contains(key), "{key} not logged: {log}");
    }
}

/// The lite (`GameFormerConfig::lite()`) trained as `train_gameformer --quick` trains it (recipe
/// `quick` with GameFormer's lr 1e-3: 480 steps of batch 4, cosine, output-row lr groups; the
/// synthetic world's 240 training scenes of seed 0; about 6 min on 2 cores) and scored on 60
/// held-out scenes (420 views) under the planning protocol: its plan beats constant velocity's at
/// 3 and 5 s on the same views, and is better than the untrained model's at 1, 3 and 5 s. Measured
/// in release (`train_gameformer --quick`, 120 held-out scenes), seeds 0 / 1: pe 3 s 3.31 / 3.08
/// against constant velocity's 3.99 / 3.96 m, pe 5 s 9.05 / 8.65 against 10.15 / 9.71 m; at 240
/// steps it beat constant velocity at 5 s in one of two seeds only, so the test pays for 480.
#[test]
fn training_beats_constant_velocity() {
    let cfg = GameFormerConfig::lite();
    let train = generate_dataset(&SynthConfig::default(), 240, 0);
    let val = generate_dataset(&SynthConfig::default(), 60, 1_000_003);
    let dev = Default::default();
    let model = cfg.init::<B>(&dev, 0).unwrap();
    let before = evaluate_gameformer_planning(&model, &val, 8).report;
    let mut recipe = Recipe::quick();
    recipe.lr = 1e-3;
    recipe.max_seconds = None;
    let groups = gameformer_output_lr_groups(&cfg, recipe.output_lr_factor.unwrap());
    let mut tcfg = recipe.trainer_config(0, None, groups);
    tcfg.eval_every = 0;
    let src = GameFormerSource {
        scenarios: Arc::new(train),
        sample: Arc::new(cfg.planning_features()),
        loader: recipe.loader_config(0),
        visibility: None,
        lanes: None,
    };
    let mut trainer = Trainer::new(model, tcfg).unwrap();
    trainer.fit(&src, &mut |_, _| Ok(BTreeMap::new())).unwrap();
    assert_eq!(trainer.state.step, 480);
    let after = evaluate_gameformer_planning(&trainer.model, &val, 8).report;
    let cv = constant_velocity_planning(&val).report;
    assert_eq!(after.instances, cv.instances);
    eprintln!("untrained {before:?}\ntrained {after:?}\ncv {cv:?}");
    let pairs = [
        (before.planning_error_1s, after.planning_error_1s),
        (before.planning_error_3s, after.planning_error_3s),
        (before.planning_error_5s, after.planning_error_5s),
    ];
    for (b, a) in pairs {
        assert!(a < b, "untrained {b:.2} -> trained {a:.2} m");
    }
    for (what, a, c) in [
        ("3 s", after.planning_error_3s, cv.planning_error_3s),
        ("5 s", after.planning_error_5s, cv.planning_error_5s),
    ] {
        assert!(
            a < c,
            "{what}: trained {a:.2} m, constant velocity {c:.2} m"
        );
    }
}

/// One training pass of PTR-GameFormer (the small config with all four components, dropout off)
/// on wgpu (lavapipe in CI) against the CPU backend, from the same weights (drawn on the CPU and
/// loaded on both: the backends' random streams differ) and batch:
/// - every level's trajectories, scores and extra channels within 1e-4 of the CPU's (max |.| a
///   few tens of metres; float32 with other summation orders);
/// - the gradient of every parameter under a smooth loss of all those outputs (fixed weights)
///   within 1e-3 of its largest |grad| plus 1e-6 (the level-k loss itself is not compared: its
///   joint best mode is an argmin over nearly equal untrained modes, which flips between backends
///   on rounding, README 6 of the fixture);
/// - the full training loss (level-k, collision, dynamics at progress 0.6) on wgpu is finite and
///   its backward reaches every parameter the smooth loss reaches.
#[test]
fn wgpu_training_pass_matches_cpu() {
    use ptr_core::prelude::{AutodiffBackend, Tensor};
    use ptr_models::train::gameformer::{gameformer_loss, make_planning_batch, GameFormerBatch};
    use ptr_models::train::TrainContext;
    type Gpu = ptr_core::autodiff::Autodiff<ptr_backend_wgpu::WgpuBackend>;
    if !ptr_backend_wgpu::available_or_skip("GameFormer training pass on wgpu") {
        return;
    }
    let (cfg, feats) = small();
    let cfg = GameFormerConfig {
        dropout: 0.0,
        ..ptr_gameformer(cfg)
    };
    let scenes = generate_dataset(&SynthConfig::light(), 3, 11);
    let lanes = LaneFeatures::for_model(&cfg);
    let batch = make_planning_batch(
        &scenes,
        (&feats, lanes.as_ref()),
        &[0, 1, 2],
        1.0,
        0,
        (0, 0),
    )
    .unwrap()
    .batch;
    type Grads = BTreeMap<String, Option<Vec<f64>>>;
    // The CPU-drawn weights, loaded on both backends.
    let tmp = tempfile::tempdir().unwrap();
    let weights = tmp.path().join("model.safetensors");
    save_gameformer(&cfg.init::<B>(&Default::default(), 4).unwrap(), &weights).unwrap();
    fn pass<A: AutodiffBackend>(
        weights: &std::path::Path,
        batch: &GameFormerBatch,
    ) -> (Vec<Vec<f32>>, Grads) {
        use ptr_core::nn::AutodiffModule;
        let dev = Default::default();
        let m = load_gameformer::<A>(weights, &dev)
            .unwrap()
            .train()
            .require_grad();
        let out = m.forward_agents(&batch.input::<A>(&dev), Some(&batch.agents()));
        let mut outputs = Vec::new();
        let mut loss: Option<Tensor<A, 1>> = None;
        let mut add = |t: Tensor<A, 1>| {
            let w = Tensor::from_vec(
                (0..t.dims()[0])
                    .map(|i| ((i as f32) * 0.37).sin())
                    .collect(),
                t.dims(),
                &dev,
            );
            let term = t.mul(&w).sum();
            loss = Some(match loss.take() {
                Some(l) => l.add(&term),
                None => term,
            });
        };
        for l in &out.levels {
            for t in [Some(&l.interactions), l.extra.as_ref()]
                .into_iter()
                .flatten()
            {
                let n = t.dims().iter().product();
                outputs.push(t.to_vec_f32());
                add(t.clone().reshape([n]));
            }
            let n = l.scores.dims().iter().product();
            outputs.push(l.scores.to_vec_f32());
            add(l.scores.clone().reshape([n]));
        }
        let grads = loss.unwrap().backward();
        (outputs, m.grads_host(&grads).into_iter().collect())
    }
    let (cpu_out, cpu) = pass::<B>(&weights, &batch);
    let (gpu_out, gpu) = pass::<Gpu>(&weights, &batch);
    let mut worst_out = 0f32;
    for (a, b) in cpu_out.iter().zip(&gpu_out) {
        for (x, y) in a.iter().zip(b) {
            worst_out = worst_out.max((x - y).abs());
        }
    }
    eprintln!("outputs: max |cpu - wgpu| = {worst_out:.3e}");
    assert!(worst_out <= 1e-4, "outputs differ by {worst_out:e}");
    let mut worst = (0.0f64, String::new());
    let mut compared = 0;
    for (path, g) in &cpu {
        // A few parameters are outside GameFormer's graph (the lane decoder layers' query-position
        // projections past the first: GameFormer's lane branch has no query position).
        let Some(g) = g.as_ref() else {
            assert!(gpu[path].is_none(), "{path}: a gradient on wgpu only");
            continue;
        };
        compared += 1;
        let h = gpu[path]
            .as_ref()
            .unwrap_or_else(|| panic!("{path}: no gradient on wgpu"));
        let scale = g.iter().fold(0f64, |m, v| m.max(v.abs()));
        let dev = g.iter().zip(h).fold(0f64, |m, (a, b)| m.max((a - b).abs()));
        let ratio = dev / (1e-3 * scale + 1e-6);
        if ratio > worst.0 {
            worst = (ratio, path.clone());
        }
        assert!(
            ratio <= 1.0,
            "{path}: max |cpu - wgpu| {dev:.3e}, max |grad| {scale:.3e}"
        );
    }
    assert!(compared * 10 > cpu.len() * 9, "{compared} of {}", cpu.len());
    eprintln!(
        "{compared} of {} gradients; worst {:.3} x tolerance at {}",
        cpu.len(),
        worst.0,
        worst.1
    );

    use ptr_core::nn::AutodiffModule;
    let m = cfg
        .init::<Gpu>(&Default::default(), 4)
        .unwrap()
        .train()
        .require_grad();
    let (loss, scalars, _) = gameformer_loss(&m, &batch, &TrainContext::new(0, 0, 21, Some(35)));
    assert!(scalars["loss_collision/weight"] > 0.0 && scalars["loss_dynamics/weight"] > 0.0);
    assert!(loss.scalar_f64().is_finite(), "{scalars:?}");
    let grads = loss.backward();
    for (path, g) in m.grads_host(&grads) {
        match (g, &cpu[&path]) {
            (Some(g), _) => assert!(g.iter().all(|v| v.is_finite()), "{path}"),
            (None, Some(_)) => panic!("{path}: no gradient of the training loss on wgpu"),
            (None, None) => {}
        }
    }
}
