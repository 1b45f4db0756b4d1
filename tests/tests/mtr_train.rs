//! MTR training end to end on small synthetic sets: the loss falls; resuming from a checkpoint
//! continues with the same losses as an uninterrupted run; a non-finite loss stops with the batch
//! named; and (a few minutes) a trained tiny model beats constant velocity on held-out scenes in
//! minADE and 8 s miss rate.

mod support;

use std::collections::BTreeMap;

use ptr_backend_cpu::CpuAutodiff;
use ptr_models::features::batch::LoaderConfig;
use ptr_models::features::batch::MtrBatch;
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::evaluate::evaluate_baseline;
use ptr_models::models::mtr::{Mtr, MtrConfig};
use ptr_models::train::mtr::{headline_metrics, mtr_output_lr_groups};
use ptr_models::train::{evaluate_mtr, BatchSource, MtrSource, TrainError, Trainer, TrainerConfig};
use support::mtr as s;

type B = CpuAutodiff<f32>;

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ptr-mtr-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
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

#[test]
fn loss_falls_on_a_small_synthetic_set() {
    let scenes = s::scenes(8, 7);
    let sc = s::sample_config(48);
    let cfg = MtrConfig::tiny();
    let model: Mtr<B> = cfg.init(s::intention(&scenes, &sc, 16), &Default::default(), 0);
    let tcfg = TrainerConfig {
        epochs: 8,
        lr: 3e-3,
        progress: false,
        ..TrainerConfig::default()
    };
    let mut t = Trainer::new(model, tcfg).unwrap();
    t.fit(&source(scenes, 48, 4, 1), &mut |_, _| Ok(BTreeMap::new()))
        .unwrap();
    assert_eq!(t.losses.len(), 16);
    let first = mean(&t.losses[..4]);
    let last = mean(&t.losses[12..]);
    // Same 8 scenes every epoch: memorising them must lower the loss substantially.
    assert!(last < 0.7 * first, "loss {first} -> {last}: {:?}", t.losses);
}

#[test]
fn resume_continues_with_identical_losses() {
    let scenes = s::scenes(6, 3);
    let sc = s::sample_config(32);
    let mut cfg = MtrConfig::tiny();
    // Dropout on, so the test also covers the per-step RNG re-seeding.
    cfg.encoder.dropout = 0.1;
    cfg.decoder.dropout = 0.1;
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
    let full_dir = tmpdir("full");
    let mut full = Trainer::new(cfg.init::<B>(ip.clone(), &dev, 2), tcfg(&full_dir, None)).unwrap();
    full.fit(&source(scenes.clone(), 32, 2, 9), &mut |_, _| {
        Ok(BTreeMap::new())
    })
    .unwrap();
    let part_dir = tmpdir("part");
    let mut first =
        Trainer::new(cfg.init::<B>(ip.clone(), &dev, 2), tcfg(&part_dir, Some(4))).unwrap();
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
        tcfg(&part_dir, Some(4)),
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
        tcfg(&part_dir, None),
        &part_dir.join("checkpoints"),
        &dev,
    )
    .unwrap();
    assert_eq!((resumed.state.epoch, resumed.state.batch_in_epoch), (1, 1));
    resumed
        .fit(&source(scenes, 32, 2, 9), &mut |_, _| Ok(BTreeMap::new()))
        .unwrap();
    assert_eq!(full.losses.len(), 6);
    assert_eq!(resumed.losses, full.losses[4..].to_vec());
    let log = std::fs::read_to_string(part_dir.join("train.jsonl")).unwrap();
    assert!(log.lines().count() >= 6 && log.contains("\"loss\""));
    let _ = std::fs::remove_dir_all(full_dir);
    let _ = std::fs::remove_dir_all(part_dir);
}

/// Wraps a source and poisons one feature of batch `bad` with a NaN.
struct Poisoned(MtrSource, usize);

impl BatchSource<MtrBatch> for Poisoned {
    fn num_batches(&self, epoch: u64) -> usize {
        self.0.num_batches(epoch)
    }
    fn batches(
        &self,
        epoch: u64,
        start: usize,
    ) -> Box<dyn Iterator<Item = Result<MtrBatch, String>> + '_> {
        let bad = self.1;
        Box::new(self.0.batches(epoch, start).enumerate().map(move |(i, b)| {
            b.map(|mut b| {
                if start + i == bad {
                    b.obj_trajs.data.iter_mut().for_each(|v| *v = f32::NAN);
                }
                b
            })
        }))
    }
}

#[test]
fn non_finite_loss_stops_and_names_the_batch() {
    let scenes = s::scenes(3, 13);
    let sc = s::sample_config(32);
    let cfg = MtrConfig::tiny();
    let model: Mtr<B> = cfg.init(s::intention(&scenes, &sc, 16), &Default::default(), 0);
    let out = tmpdir("nan");
    let tcfg = TrainerConfig {
        epochs: 1,
        out_dir: Some(out.clone()),
        checkpoint_every: 1,
        progress: false,
        ..TrainerConfig::default()
    };
    let src = Poisoned(source(scenes, 32, 1, 0), 1);
    let first_batch_ids = src.0.batches(0, 1).next().unwrap().unwrap().scenario_ids;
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
    let _ = std::fs::remove_dir_all(out);
}

/// The end-to-end acceptance check of issue 7: the `tiny` MTR trained for `STEPS` steps (batch 4,
/// AdamW lr `LR` with a 20-step linear warm-up and a cosine decay, MTR's global-norm clip 1000,
/// the trajectory regressors' output layers at `OUT_LR` times the learning rate:
/// `train::mtr::mtr_output_lr_groups`) on `TRAIN` synthetic scenes beats constant velocity on
/// `VAL` held-out synthetic scenes (other seeds) in minADE (the `average` breakdown), minADE at
/// 8 s and miss rate at 8 s (means over the object types present). Deterministic (seeded data,
/// init and batch order). The learning curve and the numbers go to stderr.
#[test]
fn tiny_mtr_beats_constant_velocity_on_held_out_scenes() {
    const STEPS: u64 = 960;
    const TRAIN: usize = 240;
    const VAL: usize = 120;
    const POLYLINES: usize = 48;
    const LR: f64 = 5e-3;
    const OUT_LR: f64 = 20.0;
    let train = s::scenes(TRAIN, 100);
    let val = s::scenes(VAL, 200);
    let sc = s::sample_config(POLYLINES);
    let cfg = MtrConfig::tiny();
    let k = cfg.decoder.num_intention_points;
    let model: Mtr<B> = cfg.init(s::intention(&train, &sc, k), &Default::default(), 0);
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
    let mut t = Trainer::new(model, tcfg).unwrap();
    t.fit(&source(train, POLYLINES, 4, 0), &mut |_, _| {
        Ok(BTreeMap::new())
    })
    .unwrap();
    let curve: Vec<String> = t
        .losses
        .chunks(40)
        .map(|c| format!("{}: {:.1}", c[c.len() - 1].0, mean(c)))
        .collect();
    eprintln!("mean loss by 40 steps: {}", curve.join(", "));
    let first = mean(&t.losses[..20]);
    let last = mean(&t.losses[t.losses.len() - 20..]);
    assert!(last < 0.1 * first, "loss {first} -> {last}");
    let m = headline_metrics(&evaluate_mtr(&t.model, &val, &sc, 8).unwrap());
    let cv = headline_metrics(
        &evaluate_baseline(
            val.into_iter().map(Ok),
            Baseline::ConstantVelocity,
            false,
            false,
        )
        .unwrap()
        .report,
    );
    eprintln!("model {m:?}\nconstant velocity {cv:?}");
    for key in ["min_ade", "min_ade_8s", "miss_rate_8s"] {
        assert!(
            m[key] < cv[key],
            "{key}: model {} vs constant velocity {}",
            m[key],
            cv[key]
        );
    }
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
