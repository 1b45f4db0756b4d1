//! MTR training end to end on small synthetic sets: resuming from a checkpoint continues with the
//! same losses as an uninterrupted run; a non-finite loss stops with the batch named; evaluation
//! lists the scenes it could not score; and one shared training run (a few minutes, `trained()`)
//! of the tiny model beats constant velocity on the same held-out scenes by a measured margin
//! while the untrained model loses, and lowers the held-out loss in a way that depends on each
//! agent's inputs (not only on the output scale).

mod support;

use std::collections::BTreeMap;
use std::sync::OnceLock;

use ptr_backend_cpu::CpuAutodiff;
use ptr_core::nn::Module;
use ptr_core::prelude::*;
use ptr_models::features::array::Array;
use ptr_models::features::batch::LoaderConfig;
use ptr_models::features::batch::MtrBatch;
use ptr_models::features::reachable_lanes::ReachableLaneConfig;
use ptr_models::features::sample::SampleConfig;
use ptr_models::loss::mtr_loss;
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::evaluate::evaluate_baseline;
use ptr_models::models::mtr::checkpoint_io::load_mtr_checkpoint;
use ptr_models::models::mtr::IntentionTable;
use ptr_models::models::mtr::{Mtr, MtrConfig, MtrInput, MtrTargets};
use ptr_models::planning::{
    CommandStrategy, CommandVisibility, CommandsConfig, ComponentConfig, ComponentsConfig, Ramp,
};
use ptr_models::scenario::{ObjectType, Scenario};
use ptr_models::train::mtr::{headline_metrics, mtr_output_lr_groups};
use ptr_models::train::{
    evaluate_mtr, BatchSource, Loaded, MtrBatchError, MtrSource, TrainContext, TrainError, Trainer,
    TrainerConfig,
};
use support::mtr as s;

type B = CpuAutodiff<f32>;

/// A fresh directory of this test's own, removed when the guard drops.
fn tmpdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temporary directory")
}

fn source(
    scenes: Vec<ptr_models::scenario::Scenario>,
    polylines: usize,
    bs: usize,
    seed: u64,
) -> MtrSource {
    MtrSource::new(
        scenes,
        s::sample_config(polylines),
        LoaderConfig {
            batch_size: bs,
            seed,
            workers: 2,
            prefetch: 2,
            ..LoaderConfig::default()
        },
    )
}

fn mean(v: &[(u64, f64)]) -> f64 {
    v.iter().map(|x| x.1).sum::<f64>() / v.len() as f64
}

/// Wraps a source and records the context of every `batches` call.
struct Recording(MtrSource, std::sync::Mutex<Vec<TrainContext>>);

impl BatchSource<MtrBatch> for Recording {
    type Error = MtrBatchError;
    fn num_batches(&self, epoch: u64) -> usize {
        self.0.num_batches(epoch)
    }
    fn batches(
        &self,
        ctx: &TrainContext,
        start: usize,
    ) -> Box<dyn Iterator<Item = Result<Loaded<MtrBatch>, MtrBatchError>> + '_> {
        self.1.lock().unwrap().push(*ctx);
        self.0.batches(ctx, start)
    }
}

fn recording(scenes: &[Scenario]) -> Recording {
    Recording(source(scenes.to_vec(), 32, 2, 9), Default::default())
}

/// `(epoch, step, total_steps, progress)` of each recorded context.
fn contexts(r: &Recording) -> Vec<(u64, u64, Option<u64>, f64)> {
    let v = r.1.lock().unwrap();
    v.iter()
        .map(|c| (c.epoch, c.step, c.total_steps, c.progress))
        .collect()
}

/// Also: the data source sees the training context of the step it serves, also after a resume;
/// a scene that cannot be featurised is dropped from its batch and counted, and the count
/// survives the resume.
#[test]
fn resume_continues_with_identical_losses() {
    let mut scenes = s::scenes(6, 3);
    // Scene 5 cannot be featurised (no track of a type MTR predicts): its batch keeps its other
    // scene, once per epoch.
    for r in scenes[5].tracks_to_predict.clone() {
        scenes[5].tracks[r.track_index as usize].object_type = ObjectType::Other;
    }
    let sc = s::sample_config(32);
    let mut cfg = MtrConfig::tiny();
    // Dropout on, so the test also covers the per-step RNG re-seeding, also inside a planning
    // component (the command embedding's dropout, MLP fusion).
    cfg.encoder.dropout = 0.1;
    cfg.decoder.dropout = 0.1;
    cfg.components = ComponentsConfig(vec![ComponentConfig::Commands(CommandsConfig {
        dropout: 0.1,
        ..CommandsConfig::with_strategy(CommandStrategy::Mlp)
    })]);
    let ip = s::intention(&scenes, &sc, 16);
    let dev = Default::default();
    let tcfg = |out: &std::path::Path, max_steps: Option<u64>| TrainerConfig {
        epochs: 2,
        lr: 1e-3,
        seed: 5,
        max_steps,
        log_every: 1,
        out_dir: Some(out.to_path_buf()),
        progress: false,
        ..TrainerConfig::default()
    };
    // 6 scenes, batch 2: 3 batches per epoch, 6 steps; interrupt after step 4 (mid-epoch 2).
    let (full_tmp, part_tmp) = (tmpdir(), tmpdir());
    let (full_dir, part_dir) = (full_tmp.path(), part_tmp.path());
    let mut full = Trainer::new(cfg.init::<B>(ip.clone(), &dev, 2), tcfg(full_dir, None)).unwrap();
    let rec = recording(&scenes);
    full.fit(&rec, &mut |_, _| Ok(BTreeMap::new())).unwrap();
    // Total 2 epochs x 3 batches; progress step / 6 (exact in binary: 3/6).
    assert_eq!(contexts(&rec), [(0, 0, Some(6), 0.0), (1, 3, Some(6), 0.5)]);
    assert_eq!(full.state.skipped_scenes, 2);
    let mut first =
        Trainer::new(cfg.init::<B>(ip.clone(), &dev, 2), tcfg(part_dir, Some(4))).unwrap();
    first
        .fit(&source(scenes.clone(), 32, 2, 9), &mut |_, _| {
            Ok(BTreeMap::new())
        })
        .unwrap();
    assert_eq!(first.state.step, 4);
    drop(first);
    // Resumed at its step limit: no further step (and nothing written to the checkpoint).
    let mut at_limit = Trainer::resume(
        cfg.init::<B>(ip.clone(), &dev, 77),
        tcfg(part_dir, Some(4)),
        &part_dir.join("checkpoints"),
        &dev,
    )
    .unwrap();
    at_limit
        .fit(&source(scenes.clone(), 32, 2, 9), &mut |_, _| {
            Ok(BTreeMap::new())
        })
        .unwrap();
    assert_eq!(at_limit.state.step, 4);
    assert!(at_limit.losses.is_empty(), "{:?}", at_limit.losses);
    drop(at_limit);
    // A fresh model (different init seed: the checkpoint must replace everything).
    let mut resumed = Trainer::resume(
        cfg.init::<B>(ip, &dev, 77),
        tcfg(part_dir, None),
        &part_dir.join("checkpoints"),
        &dev,
    )
    .unwrap();
    assert_eq!((resumed.state.epoch, resumed.state.batch_in_epoch), (1, 1));
    let rec = recording(&scenes);
    resumed.fit(&rec, &mut |_, _| Ok(BTreeMap::new())).unwrap();
    assert_eq!(contexts(&rec), [(1, 4, Some(6), 4.0 / 6.0)]);
    assert_eq!(full.losses.len(), 6);
    assert_eq!(resumed.losses, full.losses[4..].to_vec());
    assert_eq!(resumed.state.skipped_scenes, full.state.skipped_scenes);
    let log = std::fs::read_to_string(part_dir.join("train.jsonl")).unwrap();
    assert!(log.lines().count() >= 6 && log.contains("\"loss\""));
    let last: serde_json::Value = serde_json::from_str(log.lines().last().unwrap()).unwrap();
    assert_eq!(last["skipped_scenes"].as_f64(), Some(2.0), "{log}");
}

/// Wraps a source and changes what it serves: `f(step, batch index in the epoch, batch)`.
struct Tampered<F>(MtrSource, F);

type Served = Result<Loaded<MtrBatch>, MtrBatchError>;

impl<F: Fn(u64, usize, Served) -> Served + Send + Sync> BatchSource<MtrBatch> for Tampered<F> {
    type Error = MtrBatchError;
    fn num_batches(&self, epoch: u64) -> usize {
        self.0.num_batches(epoch)
    }
    fn batches(&self, ctx: &TrainContext, start: usize) -> Box<dyn Iterator<Item = Served> + '_> {
        let (f, step) = (&self.1, ctx.step);
        Box::new(
            self.0
                .batches(ctx, start)
                .enumerate()
                .map(move |(i, b)| f(step + i as u64, start + i, b)),
        )
    }
}

/// `src` with one feature of batch `bad` poisoned with a NaN.
fn poisoned(src: MtrSource, bad: usize) -> Tampered<impl Fn(u64, usize, Served) -> Served> {
    Tampered(src, move |_, b, served: Served| {
        served.map(|mut l| {
            if b == bad {
                l.batch
                    .obj_trajs
                    .data
                    .iter_mut()
                    .for_each(|v| *v = f32::NAN);
            }
            l
        })
    })
}

/// `src` failing at step `fail`, as a run killed there: the steps before it and their checkpoints
/// are the uninterrupted run's (a `max_steps` limit would not do: it shortens the run, and with
/// it the progress that the schedules read).
fn fails_at(src: MtrSource, fail: u64) -> Tampered<impl Fn(u64, usize, Served) -> Served> {
    Tampered(src, move |step, b, served: Served| {
        if step == fail {
            return Err(MtrBatchError {
                epoch: 0,
                batch: b,
                failures: Vec::new(),
            });
        }
        served
    })
}

#[test]
fn non_finite_loss_stops_and_names_the_batch() {
    let scenes = s::scenes(3, 13);
    let sc = s::sample_config(32);
    let cfg = MtrConfig::tiny();
    let model: Mtr<B> = cfg.init(s::intention(&scenes, &sc, 16), &Default::default(), 0);
    let tmp = tmpdir();
    let out = tmp.path();
    let tcfg = TrainerConfig {
        epochs: 1,
        out_dir: Some(out.to_path_buf()),
        checkpoint_every: 1,
        progress: false,
        ..TrainerConfig::default()
    };
    let src = poisoned(source(scenes, 32, 1, 0), 1);
    let epoch0 = TrainContext::new(0, 0, 0, None);
    let first_batch_ids = src.0.batches(&epoch0, 1).next().unwrap().unwrap();
    let first_batch_ids = first_batch_ids.batch.scenario_ids;
    let mut t = Trainer::new(model, tcfg).unwrap();
    match t.fit(&src, &mut |_, _| Ok(BTreeMap::new())) {
        Err(TrainError::NonFinite {
            batch,
            batch_desc,
            step,
            ..
        }) => {
            assert_eq!((batch, step), (1, 1));
            assert!(batch_desc.contains(&first_batch_ids[0]), "{batch_desc}");
        }
        other => panic!("expected a non-finite loss error, got {other:?}"),
    }
    // The last good checkpoint (after step 1) is the one on disk.
    let latest = std::fs::read_to_string(out.join("checkpoints/LATEST")).unwrap();
    assert_eq!(latest.trim(), "ckpt-000000001");
}

/// A scene that cannot be featurised (its tracks to predict are all of a type MTR does not
/// predict) is listed in `skipped` with the reason, left out of `scored`, and the other scenes are
/// scored; the count of scenes is never silently smaller than the input.
#[test]
fn evaluation_lists_the_scenes_it_could_not_score() {
    let mut scenes = s::scenes(3, 21);
    let sc = s::sample_config(32);
    for r in scenes[1].tracks_to_predict.clone() {
        scenes[1].tracks[r.track_index as usize].object_type = ObjectType::Other;
    }
    let model: Mtr<B> =
        MtrConfig::tiny().init(s::intention(&scenes, &sc, 16), &Default::default(), 0);
    let ev = evaluate_mtr(&model, &scenes, &sc, 2).unwrap();
    let id = |i: usize| scenes[i].scenario_id.clone();
    assert_eq!(ev.scored, vec![id(0), id(2)]);
    assert_eq!(ev.skipped.len(), 1, "{:?}", ev.skipped);
    assert_eq!(ev.skipped[0].scenario_id, id(1));
    assert!(ev.skipped[0].reason.contains(&id(1)), "{}", ev.skipped[0]);
}

/// The one training run the end-to-end tests share (trained on first use): the `tiny` MTR
/// trained for `STEPS` steps (batch 4, AdamW lr `LR` with a 20-step linear warm-up and a cosine
/// decay, MTR's global-norm clip 1000, the trajectory regressors' output layers at `OUT_LR` times
/// the learning rate: `train::mtr::mtr_output_lr_groups`) on `TRAIN` synthetic scenes, the same
/// model before training, and `VAL` held-out synthetic scenes (other seeds). Deterministic
/// (seeded data, init and batch order). The learning curve goes to stderr.
struct Trained {
    untrained: Mtr<B>,
    model: Mtr<B>,
    val: Vec<Scenario>,
    sample: SampleConfig,
}

fn trained() -> &'static Trained {
    static RUN: OnceLock<Trained> = OnceLock::new();
    RUN.get_or_init(|| {
        const STEPS: u64 = 960;
        const TRAIN: usize = 240;
        const VAL: usize = 120;
        const POLYLINES: usize = 48;
        const LR: f64 = 5e-3;
        const OUT_LR: f64 = 20.0;
        let train = s::scenes(TRAIN, 100);
        let val = s::scenes(VAL, 200);
        let sample = s::sample_config(POLYLINES);
        let cfg = MtrConfig::tiny();
        let k = cfg.decoder.num_intention_points;
        let untrained: Mtr<B> = cfg.init(s::intention(&train, &sample, k), &Default::default(), 0);
        let tcfg = TrainerConfig {
            epochs: 1000,
            lr: LR,
            warmup_steps: 20,
            cosine_steps: Some(STEPS),
            max_steps: Some(STEPS),
            progress: false,
            lr_multipliers: mtr_output_lr_groups(&cfg, OUT_LR),
            ..TrainerConfig::default()
        };
        let mut t = Trainer::new(untrained.clone(), tcfg).unwrap();
        t.fit(&source(train, POLYLINES, 4, 0), &mut |_, _| {
            Ok(BTreeMap::new())
        })
        .unwrap();
        assert_eq!(t.losses.len() as u64, STEPS);
        let curve: Vec<String> = t
            .losses
            .chunks(40)
            .map(|c| format!("{}: {:.1}", c[c.len() - 1].0, mean(c)))
            .collect();
        eprintln!("mean loss by 40 steps: {}", curve.join(", "));
        Trained {
            untrained,
            model: t.model,
            val,
            sample,
        }
    })
}

/// Headline metrics of `model` on the held-out scenes, after checking that every scene was scored.
fn scored_on_all(run: &Trained, model: &Mtr<B>) -> BTreeMap<String, f64> {
    let ev = evaluate_mtr(model, &run.val, &run.sample, 8).unwrap();
    let ids: Vec<String> = run.val.iter().map(|s| s.scenario_id.clone()).collect();
    assert!(ev.skipped.is_empty(), "skipped scenes: {:?}", ev.skipped);
    assert_eq!(
        ev.scored, ids,
        "the model was not scored on every held-out scene"
    );
    headline_metrics(&ev.report)
}

fn constant_velocity(val: &[Scenario]) -> BTreeMap<String, f64> {
    let cv = evaluate_baseline(
        val.iter().cloned().map(Ok),
        Baseline::ConstantVelocity,
        false,
        false,
    )
    .unwrap();
    assert_eq!(cv.scenarios, val.len(), "constant velocity skipped scenes");
    headline_metrics(&cv.report)
}

/// The end-to-end acceptance check of issue 7: the trained tiny MTR beats constant velocity on the
/// same `VAL` held-out scenes (none skipped, checked) in minADE (the `average` breakdown), minADE
/// at 8 s and miss rate at 8 s (means over the object types present), each by a margin: the
/// model's value at most `MARGIN` times constant velocity's. Negative control: the same model
/// before training, scored the same way, loses to constant velocity on each metric (so passing
/// needs what training learnt, not something the evaluation gives any model).
#[test]
fn tiny_mtr_beats_constant_velocity_on_held_out_scenes() {
    let run = trained();
    let m = scored_on_all(run, &run.model);
    let m0 = scored_on_all(run, &run.untrained);
    let cv = constant_velocity(&run.val);
    eprintln!("model {m:?}\nuntrained {m0:?}\nconstant velocity {cv:?}");
    // Measured (960 steps), model / constant velocity on the held-out scenes:
    //   seeds of `trained()` (train 100, val 200, init 0): minADE 0.970 / 1.384 (0.70), minADE 8 s
    //   1.657 / 2.400 (0.69), miss rate 8 s 0.255 / 0.358 (0.71); untrained 7.13, 10.0, 0.79;
    //   seeds 101, 301, 1: 0.64, 0.63, 0.92;  seeds 102, 302, 2: 0.63, 0.60, 0.56.
    // A change of rounding (kernels, opt level) can perturb 960 steps as much as another seed,
    // so the margins hold for all three: minADE at most 0.85 x (half the smallest gap); the 8 s
    // miss rate, which varies most across seeds, at most 0.95 x.
    const MARGIN: [(&str, f64); 3] = [
        ("min_ade", 0.85),
        ("min_ade_8s", 0.85),
        ("miss_rate_8s", 0.95),
    ];
    for (key, margin) in MARGIN {
        assert!(
            m[key] <= margin * cv[key],
            "{key}: model {} vs constant velocity {} (required: at most {margin} x)",
            m[key],
            cv[key]
        );
        assert!(
            m0[key] > cv[key] && m0[key] > m[key],
            "{key}: the untrained model ({}) does not lose to constant velocity ({}) and the \
             trained model ({})",
            m0[key],
            cv[key],
            m[key]
        );
    }
}

/// Mean MTR loss per center agent (eval mode, no graph) over `batches`; with `permute`, each
/// center agent's targets (its future, the dense futures of its scene's objects, its goal) are
/// another center agent's of the same type, half the type's agents further on in the batch.
fn held_out_loss(model: &Mtr<B>, batches: &[MtrBatch], permute: bool) -> f64 {
    let mut m = model.clone();
    m.set_training(false);
    let dev = Default::default();
    let (mut sum, mut n) = (0.0, 0usize);
    for b in batches {
        let t = if permute {
            mismatched_targets(b)
        } else {
            b.clone()
        };
        let l = no_grad(|| {
            let out = m.forward(&MtrInput::from_batch(b, &dev));
            mtr_loss(&out, &MtrTargets::from_batch(&t, &dev), &m.config.loss)
                .total
                .scalar_f64()
        });
        sum += l * b.num_center() as f64;
        n += b.num_center();
    }
    sum / n as f64
}

/// `b` with the target fields of center agent `i` taken from `perm[i]`: a cyclic shift by half
/// within each object type (a pedestrian's future stays a pedestrian's).
fn mismatched_targets(b: &MtrBatch) -> MtrBatch {
    let n = b.num_center();
    let mut perm: Vec<usize> = (0..n).collect();
    let mut types = Vec::new();
    for t in &b.center_objects_type {
        if !types.contains(t) {
            types.push(*t);
        }
    }
    for ty in types {
        let idx: Vec<usize> = (0..n).filter(|&i| b.center_objects_type[i] == ty).collect();
        for (j, &i) in idx.iter().enumerate() {
            perm[i] = idx[(j + idx.len() / 2) % idx.len()];
        }
    }
    let rows = |a: &Array| {
        let w = a.data.len() / n;
        let mut out = a.clone();
        for (i, &p) in perm.iter().enumerate() {
            out.data[i * w..(i + 1) * w].copy_from_slice(&a.data[p * w..(p + 1) * w]);
        }
        out
    };
    let mut t = b.clone();
    t.center_gt_trajs = rows(&b.center_gt_trajs);
    t.center_gt_trajs_mask = rows(&b.center_gt_trajs_mask);
    t.obj_trajs_future_state = rows(&b.obj_trajs_future_state);
    t.obj_trajs_future_mask = rows(&b.obj_trajs_future_mask);
    t.center_gt_final_valid_idx = perm
        .iter()
        .map(|&p| b.center_gt_final_valid_idx[p])
        .collect();
    t
}

/// Held-out loss, not training loss: the trained model's loss on the held-out scenes is far below
/// the untrained one's, and below the loss of the same predictions scored against another agent's
/// future (`mismatched_targets`) by a margin. Fitting the output scale alone (a prediction that
/// ignores the scene) lowers both the same way, so only the second check shows the predictions
/// depend on each agent's inputs.
#[test]
fn held_out_loss_falls_and_depends_on_the_inputs() {
    let run = trained();
    let batches: Vec<MtrBatch> = run
        .val
        .chunks(40)
        .map(|c| s::batch(c, &run.sample))
        .collect();
    let before = held_out_loss(&run.untrained, &batches, false);
    let after = held_out_loss(&run.model, &batches, false);
    let shuffled = held_out_loss(&run.model, &batches, true);
    eprintln!("held-out loss: untrained {before:.3}, trained {after:.3}, mismatched targets {shuffled:.3}");
    // Measured (seeds 100/200/0; 101/301/1; 102/302/2): untrained 33794, 29842, 29632; trained
    // 480, 282, 296; mismatched targets 770300, 1305376, 1138070 (1600 x to 4600 x: the trained
    // model's modes are tight around each agent's own future). A prediction that ignores the
    // inputs scores the same against any agent's future of the type (ratio ~1: a model trained
    // on zeroed inputs gave 1.0000001), so 10 x cannot be reached by fitting the output scale;
    // trained / untrained measured 0.010 to 0.014, required below 0.05. The ratios assume a
    // positive loss (as measured).
    assert!(after > 0.0, "held-out loss {after}");
    assert!(after < 0.05 * before, "held-out loss {before} -> {after}");
    assert!(
        shuffled > 10.0 * after,
        "held-out loss {after} with each agent's own targets vs {shuffled} with another agent's: \
         the predictions do not depend on the agent's inputs"
    );
}

/// A parameter group at factor `f` moves `f` times as far as plain AdamW in the same step; the
/// other parameters move exactly as with plain AdamW (`train::trainer::LrGroups`).
#[test]
fn lr_groups_scale_the_adamw_update() {
    use ptr_core::nn::LinearConfig;
    use ptr_core::optim::{AdamW, AdamWConfig};
    use ptr_core::prelude::*;
    use ptr_models::train::trainer::LrGroups;
    use ptr_models::train::LrGroup;
    use rand::SeedableRng;

    let dev = Default::default();
    let lin = LinearConfig::new(3, 2)
        .init::<B>(&dev, &mut rand::rngs::StdRng::seed_from_u64(4))
        .require_grad();
    let x = Tensor::<B, 2>::from_vec(vec![0.5f32, -1.0, 2.0, 1.5, 0.25, -0.75], [2, 3], &dev);
    let groups = vec![LrGroup::new("weight", 3.0)];
    let step = |grouped: bool| {
        let mut m = lin.clone();
        let grads = m.forward(&x).square().sum().backward();
        let g = LrGroups::snapshot(if grouped { &groups } else { &[] }, &m);
        AdamW::<B>::new(AdamWConfig::default()).step(1e-2, &mut m, &grads);
        g.apply(&mut m);
        m
    };
    let (plain, grouped) = (step(false), step(true));
    let v = |t: &Tensor<B, 2>| t.to_vec_f32();
    let (w0, w1, w3) = (
        v(lin.weight.val()),
        v(plain.weight.val()),
        v(grouped.weight.val()),
    );
    for i in 0..w0.len() {
        let (d1, d3) = (w1[i] - w0[i], w3[i] - w0[i]);
        // Adam's first step moves each weight by about lr; f32 rounding of the blend ~1e-7.
        assert!(
            d1.abs() > 1e-3 && (d3 - 3.0 * d1).abs() < 1e-6,
            "{i}: {d1} {d3}"
        );
    }
    let b = |m: &ptr_core::nn::Linear<B>| m.bias.as_ref().unwrap().val().to_vec_f32();
    assert_eq!(b(&plain), b(&grouped));
}

/// PTR (`models::ptr`: MTR plus commands, reachable lanes, collision and dynamics) on tiny widths,
/// its losses switched on at progress 1/2 so that the resumed half of the run has them, commands
/// visible by a schedule that falls over the run, dropout in the command embedding.
fn ptr_run() -> (MtrConfig, IntentionTable, SampleConfig, CommandVisibility) {
    let mut cfg = ptr_models::models::ptr::ptr_config(MtrConfig::tiny());
    for c in &mut cfg.components.0 {
        match c {
            ComponentConfig::Commands(x) => x.dropout = 0.1,
            ComponentConfig::Collision(x) => x.weight.on_from = 0.5,
            ComponentConfig::Dynamics(x) => x.weight.on_from = 0.5,
            _ => {}
        }
    }
    let mut sc = s::sample_config(32).with_command_visibility(1.0, true);
    sc.reachable = Some(ReachableLaneConfig {
        num_lanes: 16,
        ..Default::default()
    });
    let sc = sc.for_components(&cfg.components);
    let mut ip = s::intention(&s::scenes(6, 3), &sc, 16);
    if ip.vehicle_commands.is_none() {
        ip.vehicle_commands = Some(std::array::from_fn(|_| ip.sets[0].clone()));
    }
    let vis = CommandVisibility {
        visible: Ramp {
            from: 0.9,
            to: 0.1,
            start: 0.3,
            end: 1.0,
        },
        sdc_keeps_command: true,
    };
    (cfg, ip, sc, vis)
}

/// PTR with every component on resumes exactly: a run killed before step 5 and resumed from its
/// last checkpoint continues with the uninterrupted run's losses (the collision and dynamics
/// terms on from progress 1/2, the command visibility falling); the checkpoint loads as PTR and
/// predicts bit for bit like the trained model.
#[test]
fn ptr_resumes_with_identical_losses_and_loads_as_ptr() {
    const STOP: u64 = 4;
    let scenes = s::scenes(6, 3);
    let (cfg, ip, sc, vis) = ptr_run();
    let dev = Default::default();
    let src = || {
        let mut m = MtrSource::new(
            scenes.clone(),
            sc.clone(),
            LoaderConfig {
                batch_size: 2,
                seed: 9,
                workers: 2,
                prefetch: 2,
                ..LoaderConfig::default()
            },
        );
        m.visibility = Some(vis.clone());
        m
    };
    let tcfg = |out: &std::path::Path| TrainerConfig {
        epochs: 2,
        lr: 1e-3,
        seed: 5,
        log_every: 1,
        checkpoint_every: 1,
        out_dir: Some(out.to_path_buf()),
        progress: false,
        ..TrainerConfig::default()
    };
    let (full_tmp, part_tmp) = (tmpdir(), tmpdir());
    let (full_dir, part_dir) = (full_tmp.path(), part_tmp.path());
    let mut full = Trainer::new(cfg.init::<B>(ip.clone(), &dev, 2), tcfg(full_dir)).unwrap();
    full.fit(&src(), &mut |_, _| Ok(BTreeMap::new())).unwrap();
    let mut first = Trainer::new(cfg.init::<B>(ip.clone(), &dev, 2), tcfg(part_dir)).unwrap();
    let killed = first.fit(&fails_at(src(), STOP), &mut |_, _| Ok(BTreeMap::new()));
    assert!(killed.is_err(), "the failing batch stops the run");
    assert_eq!(first.state.step, STOP);
    drop(first);
    let mut resumed = Trainer::resume(
        cfg.init::<B>(ip.clone(), &dev, 77),
        tcfg(part_dir),
        &part_dir.join("checkpoints"),
        &dev,
    )
    .unwrap();
    resumed
        .fit(&src(), &mut |_, _| Ok(BTreeMap::new()))
        .unwrap();
    assert_eq!(full.losses.len(), 6);
    assert_eq!(resumed.losses, full.losses[STOP as usize..].to_vec());
    // The terms that switch on at 1/2 are in the log after it, not before.
    let log = std::fs::read_to_string(full_dir.join("train.jsonl")).unwrap();
    let steps: Vec<serde_json::Value> = log
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .filter(|e: &serde_json::Value| e.get("loss").is_some())
        .collect();
    let has = |e: &serde_json::Value, k: &str| e.as_object().unwrap().keys().any(|x| x.contains(k));
    assert!(steps.iter().any(|e| has(e, "collision")), "{log}");
    assert!(steps.iter().any(|e| has(e, "dynamics")), "{log}");

    // The trained model's checkpoint loads as PTR and predicts the same.
    ip.to_points()
        .save(&full_dir.join("intention_points.json"))
        .unwrap();
    let back: Mtr<ptr_backend_cpu::CpuBackend<f32>> = load_mtr_checkpoint(full_dir, None).unwrap();
    assert_eq!(back.config, cfg);
    assert_eq!(
        back.extensions.names(),
        ["commands", "reachable_lanes", "collision", "dynamics"]
    );
    s::assert_same_predictions(&full.model, &back, &s::batch(&scenes[..2], &sc));
}

/// PTR `small` and `full` (every component) build, save, load as themselves and predict the same,
/// bit for bit, on one synthetic scene with its reachable lanes (768 map polylines, as the full
/// decoder collects 256 + 128 of them); their parameter counts are `ptr info`'s.
#[test]
fn ptr_small_and_full_save_load_and_predict_identically() {
    let scenes = s::scenes(1, 8);
    let mut sc = s::sample_config(768).with_command_visibility(1.0, true);
    sc.reachable = Some(ReachableLaneConfig::default());
    for (name, params) in [("small", 2_114_258), ("full", 78_027_030)] {
        let cfg = ptr_models::models::ptr::named(name).unwrap();
        let sc = sc.for_components(&cfg.components);
        let k = cfg.decoder.num_intention_points;
        let mut ip = IntentionTable::fan(k);
        ip.vehicle_commands = Some(std::array::from_fn(|_| ip.sets[0].clone()));
        let m: Mtr<B> = cfg.init(ip.clone(), &Default::default(), 4);
        assert_eq!(m.num_params(), params, "{name}");
        let run = tmpdir();
        ip.to_points()
            .save(&run.path().join("intention_points.json"))
            .unwrap();
        let optim = ptr_core::optim::AdamW::new(ptr_core::optim::AdamWConfig::default());
        let json = serde_json::to_string(&cfg).unwrap();
        ptr_models::train::checkpoint::save_checkpoint(
            &run.path().join("checkpoints"),
            &m,
            &optim,
            &ptr_models::train::TrainerState::new(0),
            &json,
        )
        .unwrap();
        let back: Mtr<ptr_backend_cpu::CpuBackend<f32>> =
            load_mtr_checkpoint(run.path(), None).unwrap();
        assert_eq!(back.config, cfg, "{name}");
        s::assert_same_predictions(&m, &back, &s::batch(&scenes, &sc));
    }
}

/// Training streamed from shards (`train::stream`, `train_mtr --stream`): one shard has a record
/// whose payload is overwritten in the middle (its data checksum fails). The run completes, the
/// bad record is skipped and counted, and a run stopped after 3 steps and resumed from its
/// checkpoint continues with the losses of the uninterrupted run (the resumed stream reads past
/// the trained batches' records without decoding them).
#[test]
fn streamed_training_skips_a_corrupt_record_and_resumes_exactly() {
    use ptr_models::scenario::write_scenarios;
    use ptr_models::train::mtr::mtr_stream;
    use ptr_models::train::stream::StreamConfig;
    let scenes = s::scenes(8, 4);
    let dir = tmpdir();
    let shards: Vec<_> = (0..2)
        .map(|i| dir.path().join(format!("shard-{i}.tfrecord")))
        .collect();
    write_scenarios(&shards[0], &scenes[..4]).unwrap();
    write_scenarios(&shards[1], &scenes[4..]).unwrap();
    let mut bytes = std::fs::read(&shards[1]).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid..mid + 64].fill(0xAA);
    std::fs::write(&shards[1], bytes).unwrap();
    let sc = s::sample_config(32);
    let cfg = MtrConfig::tiny();
    let ip = s::intention(&scenes, &sc, 16);
    let dev = Default::default();
    let stream = || {
        let c = StreamConfig {
            shards: shards.clone(),
            batch_size: 2,
            shuffle_buffer: 3,
            seed: 4,
            workers: 2,
            prefetch: 2,
            batches_per_epoch: None,
        };
        mtr_stream(sc.clone(), None, c).unwrap()
    };
    let tcfg = |out: &std::path::Path, max_steps: Option<u64>| TrainerConfig {
        epochs: 2,
        lr: 1e-3,
        seed: 5,
        max_steps,
        out_dir: Some(out.to_path_buf()),
        progress: false,
        ..TrainerConfig::default()
    };
    let (full_tmp, part_tmp) = (tmpdir(), tmpdir());
    let src = stream();
    let mut full = Trainer::new(
        cfg.init::<B>(ip.clone(), &dev, 2),
        tcfg(full_tmp.path(), None),
    )
    .unwrap();
    full.fit(&src, &mut |_, _| Ok(BTreeMap::new())).unwrap();
    assert_eq!(src.num_batches(0), 4, "8 records framed");
    // The corrupt record, once per epoch; every other scene trained on.
    assert_eq!(src.bad_records(), 2);
    assert_eq!(full.state.skipped_scenes, 2);
    assert_eq!(full.state.scenes_seen, 14);
    let mut first = Trainer::new(
        cfg.init::<B>(ip.clone(), &dev, 2),
        tcfg(part_tmp.path(), Some(3)),
    )
    .unwrap();
    first
        .fit(&stream(), &mut |_, _| Ok(BTreeMap::new()))
        .unwrap();
    drop(first);
    let mut resumed = Trainer::resume(
        cfg.init::<B>(ip, &dev, 77),
        tcfg(part_tmp.path(), None),
        &part_tmp.path().join("checkpoints"),
        &dev,
    )
    .unwrap();
    resumed
        .fit(&stream(), &mut |_, _| Ok(BTreeMap::new()))
        .unwrap();
    assert_eq!(full.losses.len(), resumed.state.step as usize);
    assert_eq!(resumed.losses, full.losses[3..].to_vec());

    // A stream that can serve nothing (its one shard is not a TFRecord) is an error naming the
    // epoch, not an endless loop.
    let junk = dir.path().join("junk.tfrecord");
    std::fs::write(&junk, b"not a tfrecord at all").unwrap();
    let nothing = mtr_stream(
        sc.clone(),
        None,
        StreamConfig {
            shards: vec![junk],
            batch_size: 2,
            shuffle_buffer: 3,
            seed: 4,
            workers: 1,
            prefetch: 1,
            batches_per_epoch: Some(2),
        },
    )
    .unwrap();
    let mut t = Trainer::new(
        cfg.init::<B>(s::intention(&scenes, &sc, 16), &dev, 2),
        tcfg(tmpdir().path(), None),
    )
    .unwrap();
    let e = t
        .fit(&nothing, &mut |_, _| Ok(BTreeMap::new()))
        .unwrap_err();
    assert!(matches!(e, TrainError::NoBatches { epoch: 0 }), "{e}");
}
