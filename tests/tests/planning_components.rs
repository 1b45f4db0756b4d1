//! The planning-component layer on MTR (`ptr_models::planning`, issue 15):
//! - no components is MTR bit for bit on the official-small fixture (forward, every loss scalar,
//!   every gradient), and an inert command component (zero embedding, per-type anchors) adds
//!   exactly nothing;
//! - each command strategy (preset, one-hot, MLP) changes the output, takes the command-specific
//!   anchors, sends gradients through every seam it uses, and trains;
//! - two components compose (commands + collision loss, the collision term entering the total
//!   only from its scheduled progress);
//! - the dynamics loss adds two head channels after MTR's 7 (with MTR's weights copied in, the 7
//!   channels and MTR's losses are MTR's bit for bit; off before its start, the total is MTR's),
//!   trains them, and enters the total with its scheduled weight;
//! - the adapter's current headings (for the collision loss) are the agents' own;
//! - a checkpoint of MTR + commands loads as that model and predicts identically;
//! - bad component configs are errors naming the component and the field;
//! - the reachable-lanes component joins the encoder and every decoder layer, changes the output,
//!   trains every new parameter, loads from a checkpoint as the same model, and fails naming
//!   the input on a batch without lanes.

mod support;

use std::collections::BTreeMap;

use ptr_backend_cpu::{CpuAutodiff, CpuBackend};
use ptr_core::nn::{AutodiffModule, Module, ParamVisitorMut};
use ptr_core::prelude::*;
use ptr_core::record::{load_module, LoadOptions};
use ptr_models::features::batch::MtrBatch;
use ptr_models::features::sample::SampleConfig;
use ptr_models::features::{Command, CommandConfig};
use ptr_models::loss::mtr_loss;
use ptr_models::models::mtr::checkpoint_io::load_mtr_checkpoint;
use ptr_models::models::mtr::official::{batch_from_official_tensors, official_keymap};
use ptr_models::models::mtr::{
    IntentionTable, Mtr, MtrConfig, MtrInput, MtrOutput, MtrTargets, NoHooks,
};
use ptr_models::planning::{
    CollisionConfig, CommandStrategy, CommandsConfig, ComponentConfig, ComponentsConfig,
    DynamicsConfig, LossWeight,
};
use ptr_models::scenario::ObjectType;
use ptr_models::train::checkpoint::{save_checkpoint, TrainerState};
use ptr_models::train::{TrainContext, TrainModel};
use support::mtr as s;
use support::official as o;

type A = CpuAutodiff<f32>;

fn host(t: &Tensor<A, 4>) -> Vec<f32> {
    t.to_vec_f32()
}

/// Every output tensor of two forwards, bit for bit.
fn assert_same_output(a: &MtrOutput<A>, b: &MtrOutput<A>, what: &str) {
    assert_eq!(a.layers.len(), b.layers.len(), "{what}: layers");
    for (l, (x, y)) in a.layers.iter().zip(&b.layers).enumerate() {
        assert_eq!(host(&x.trajs), host(&y.trajs), "{what}: layer {l} trajs");
        assert_eq!(
            x.scores.to_vec_f32(),
            y.scores.to_vec_f32(),
            "{what}: layer {l} scores"
        );
        assert!(
            x.extra.is_none() && y.extra.is_none(),
            "{what}: extra channels"
        );
    }
    assert_eq!(host(&a.dense_trajs), host(&b.dense_trajs), "{what}: dense");
    assert_eq!(
        a.intention_points.to_vec_f32(),
        b.intention_points.to_vec_f32(),
        "{what}: anchors"
    );
}

fn zero_context() -> TrainContext {
    TrainContext::new(0, 0, 0, None)
}

/// Official-small in train mode with dropout 0 (BatchNorm on this batch's statistics), once with
/// an empty component list and once with no component type at all: the forward, every MTR loss
/// scalar and the gradient of every parameter are identical.
#[test]
fn no_components_is_mtr_bit_for_bit_on_the_official_fixture() {
    let Some((w, f)) = o::fixtures() else { return };
    let mut cfg = MtrConfig::official_small();
    cfg.encoder.dropout = 0.0;
    cfg.decoder.dropout = 0.0;
    let points = o::intention_points(&f);
    let table = IntentionTable::from_points(&points, points.k).unwrap();
    let dev = Default::default();
    let mut with: Mtr<A> = cfg.init(table.clone(), &dev, 7);
    let mut plain: Mtr<A, NoHooks> = cfg.init_with(NoHooks, table, &dev, 7);
    load_module(&mut with, &w, &official_keymap(), LoadOptions::strict()).unwrap();
    load_module(&mut plain, &w, &official_keymap(), LoadOptions::strict()).unwrap();
    assert!(with.extensions.is_empty());
    let (with, plain) = (with.require_grad().train(), plain.require_grad().train());
    let batch = batch_from_official_tensors(&f, std::path::Path::new(o::SCENE)).unwrap();
    let input = MtrInput::<A>::from_batch(&batch, &dev);
    let targets = MtrTargets::from_batch(&batch, &dev);
    let (oa, ob) = (with.forward(&input), plain.forward(&input));
    assert_same_output(&oa, &ob, "empty components vs none");
    let (la, lb) = (
        mtr_loss(&oa, &targets, &with.config.loss),
        mtr_loss(&ob, &targets, &plain.config.loss),
    );
    assert_eq!(la.scalars, lb.scalars);
    assert!(with
        .component_losses(&input, &targets, &oa, &zero_context())
        .is_empty());
    let (ga, gb) = (la.total.backward(), lb.total.backward());
    let (ha, hb) = (with.grads_host(&ga), plain.grads_host(&gb));
    assert_eq!(ha.len(), hb.len());
    let mut nonzero = 0;
    for ((pa, a), (pb, b)) in ha.iter().zip(&hb) {
        assert_eq!(pa, pb);
        assert_eq!(a, b, "gradient of {pa}");
        nonzero += usize::from(a.as_ref().is_some_and(|g| g.iter().any(|&v| v != 0.0)));
    }
    // Not vacuous: most parameters have a gradient (MTR's dead set is small, `mtr_model.rs`).
    assert!(
        nonzero > ha.len() / 2,
        "{nonzero} of {} gradients non-zero",
        ha.len()
    );
}

/// Synthetic scenes with commands (all visible) and intention points with command sets.
fn command_data() -> (MtrBatch, IntentionTable, SampleConfig) {
    let scenes = s::scenes(6, 41);
    let mut sc = s::sample_config(32);
    sc.commands = Some(CommandConfig::default());
    let batch = s::batch(&scenes, &sc);
    let table = s::intention(&scenes, &sc, 16);
    (batch, table, sc)
}

fn with_components(list: Vec<ComponentConfig>) -> MtrConfig {
    let mut cfg = MtrConfig::tiny();
    cfg.components = ComponentsConfig(list);
    cfg
}

/// Zeroes every parameter under `prefix`.
fn zero_params<B: Backend, M: Module<B>>(m: &mut M, prefix: &str) -> usize {
    struct Z<'a>(&'a str, usize);
    impl<B: Backend> ParamVisitorMut<B> for Z<'_> {
        fn param<const D: usize>(&mut self, path: &str, p: &mut ptr_core::nn::Param<B, D>) {
            if path.starts_with(self.0) {
                self.1 += 1;
                p.set(p.val().zeros_like());
            }
        }
    }
    let mut z = Z(prefix, 0);
    m.visit_mut("", &mut z);
    z.1
}

/// A command component with a zero embedding and per-type anchors adds exactly zero to MTR's
/// query content: the same outputs as MTR built from the same seed (the components draw their
/// parameters from a stream of their own, so the base parameters are equal).
#[test]
fn an_inert_command_component_changes_nothing() {
    let (batch, table, _) = command_data();
    let dev = Default::default();
    let plain: Mtr<A> = MtrConfig::tiny().init(table.clone(), &dev, 3);
    let cfg = with_components(vec![ComponentConfig::Commands(CommandsConfig {
        command_intention_points: false,
        ..CommandsConfig::default()
    })]);
    let mut cmd: Mtr<A> = cfg.init(table, &dev, 3);
    assert_eq!(zero_params(&mut cmd, "extensions.commands.embedding"), 1);
    let input = MtrInput::<A>::from_batch(&batch, &dev);
    assert_same_output(
        &plain.forward(&input),
        &cmd.forward(&input),
        "inert commands",
    );
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// The input with every command `Unknown` (prediction evaluation).
fn hidden(input: &MtrInput<A>) -> MtrInput<A> {
    let mut h = input.clone();
    h.center_commands = vec![Command::Unknown; h.center_commands.len()];
    h
}

/// The first weight parameter under `prefix`.
fn first_weight(m: &Mtr<A>, prefix: &str) -> String {
    m.param_shapes()
        .into_iter()
        .map(|(p, _)| p)
        .find(|p| p.starts_with(prefix) && p.ends_with("weight"))
        .unwrap_or_else(|| panic!("no weight under {prefix}"))
}

/// Gradient `[rows, cols]` of parameter `path` (panics when absent).
fn grad_of(m: &Mtr<A>, g: &ptr_core::autodiff::Gradients<CpuBackend<f32>>, path: &str) -> Vec<f64> {
    m.grads_host(g)
        .into_iter()
        .find(|(p, _)| p == path)
        .unwrap_or_else(|| panic!("no parameter {path}"))
        .1
        .unwrap_or_else(|| panic!("{path}: no gradient"))
}

#[test]
fn each_command_strategy_changes_the_output_uses_command_anchors_and_trains() {
    let (batch, table, _) = command_data();
    let dev = Default::default();
    let input = MtrInput::<A>::from_batch(&batch, &dev);
    let targets = MtrTargets::from_batch(&batch, &dev);
    let cmds = &input.center_commands;
    let manoeuvre = (0..cmds.len()).find(|&i| {
        input.center_types[i] == ObjectType::Vehicle
            && Command::VEHICLE_MANOEUVRES.contains(&cmds[i])
    });
    let i = manoeuvre.expect("the batch has a vehicle with a manoeuvre command");
    assert!(
        cmds.iter().any(|c| *c != cmds[i]),
        "commands all alike: {cmds:?}"
    );
    for strategy in [
        CommandStrategy::Preset,
        CommandStrategy::OneHot,
        CommandStrategy::Mlp,
    ] {
        // Unit-scale embedding rows (PyTorch's init), so that the untrained output shows the
        // wiring clearly; the default's small rows start the model near MTR (commands.rs).
        let unit = CommandsConfig {
            embed_init_std: 1.0,
            ..CommandsConfig::with_strategy(strategy)
        };
        let cfg = with_components(vec![ComponentConfig::Commands(unit.clone())]);
        let mut m: Mtr<A> = cfg.init(table.clone(), &dev, 5).require_grad();
        // The output depends on the commands through the strategy alone (per-type anchors for
        // everyone; eval mode: no dropout, running statistics) ...
        let mut no_anchors = unit;
        no_anchors.command_intention_points = false;
        let plain_anchors: Mtr<A> = with_components(vec![ComponentConfig::Commands(no_anchors)])
            .init(table.clone(), &dev, 5)
            .eval();
        let (a, b) = no_grad(|| {
            let f = |x: &MtrInput<A>| {
                plain_anchors
                    .forward(x)
                    .layers
                    .last()
                    .unwrap()
                    .trajs
                    .to_vec_f32()
            };
            (f(&input), f(&hidden(&input)))
        });
        let diff = max_abs_diff(&a, &b);
        assert!(
            diff > 1e-4,
            "{strategy:?} without command anchors: given vs unknown differ by {diff}"
        );
        // ... and with the command anchors.
        let ev = m.clone().eval();
        let (given, unknown) = no_grad(|| (ev.forward(&input), ev.forward(&hidden(&input))));
        let last = |o: &MtrOutput<A>| o.layers.last().unwrap().trajs.to_vec_f32();
        let diff = max_abs_diff(&last(&given), &last(&unknown));
        assert!(
            diff > 1e-4,
            "{strategy:?}: commands given vs unknown differ by {diff}"
        );
        // Command anchors: row i takes its command's set, not the vehicles' per-type set.
        let k = table.k;
        let set = Command::VEHICLE_MANOEUVRES
            .iter()
            .position(|c| *c == cmds[i])
            .unwrap();
        let want: Vec<f32> = table.vehicle_commands.as_ref().unwrap()[set]
            .iter()
            .flat_map(|p| *p)
            .collect();
        let anchors = given.intention_points.to_vec_f32();
        assert_eq!(
            &anchors[i * k * 2..(i + 1) * k * 2],
            &want[..],
            "{strategy:?}: anchors"
        );
        let per_type: Vec<f32> = table.sets[0].iter().flat_map(|p| *p).collect();
        assert_ne!(want, per_type, "the command set equals the per-type set");
        // Gradients through every seam the strategy uses.
        let out = m.forward(&input);
        let l = mtr_loss(&out, &targets, &m.config.loss);
        let g = l.total.backward();
        let nonzero = |v: &[f64]| v.iter().any(|&x| x != 0.0);
        match strategy {
            CommandStrategy::Preset | CommandStrategy::Mlp => {
                let e = grad_of(&m, &g, "extensions.commands.embedding.weight");
                let d = e.len() / Command::ALL.len();
                for c in cmds {
                    let row = &e[c.index() * d..(c.index() + 1) * d];
                    assert!(
                        nonzero(row),
                        "{strategy:?}: no gradient on the {c:?} embedding"
                    );
                }
                if strategy == CommandStrategy::Mlp {
                    let f = grad_of(&m, &g, &first_weight(&m, "extensions.commands.fusion"));
                    assert!(nonzero(&f), "Mlp: fusion without gradient");
                }
            }
            CommandStrategy::OneHot => {
                // The agent PointNet's first layer: its last 6 input columns are the one-hot.
                let path = first_weight(&m, "context_encoder.agent_polyline_encoder");
                let wgt = grad_of(&m, &g, &path);
                let cols = m.config.encoder.num_input_attr_agent + 1 + Command::ALL.len();
                assert_eq!(wgt.len() % cols, 0, "{path}: not [out, {cols}]");
                let onehot: Vec<f64> = wgt
                    .chunks(cols)
                    .flat_map(|r| r[cols - Command::ALL.len()..].to_vec())
                    .collect();
                assert!(
                    nonzero(&onehot),
                    "OneHot: the one-hot columns have no gradient"
                );
            }
        }
        // It trains: 12 AdamW steps on the batch lower the loss.
        let first = l.scalars["loss"];
        let mut opt = AdamW::new(AdamWConfig::default());
        let mut last_loss = first;
        for _ in 0..12 {
            let l = mtr_loss(&m.forward(&input), &targets, &m.config.loss);
            last_loss = l.scalars["loss"];
            let g = l.total.backward();
            opt.step(5e-3, &mut m, &g);
        }
        let ratio = last_loss / first;
        eprintln!("{strategy:?}: loss {first:.1} -> {last_loss:.1} ({ratio:.3})");
        // Measured 0.184 / 0.208 / 0.185 (preset / one_hot / mlp); required below 0.5.
        assert!(ratio < 0.5, "{strategy:?}: loss {first} -> {last_loss}");
    }
}

/// Commands and the collision loss together: parameters under their names, the collision term in
/// the training step's scalars, entering the total exactly with its scheduled weight.
#[test]
fn commands_and_collision_compose() {
    let (batch, table, _) = command_data();
    let dev = Default::default();
    let cfg = with_components(vec![
        ComponentConfig::Commands(CommandsConfig::default()),
        ComponentConfig::Collision(CollisionConfig {
            weight: LossWeight {
                weight: 0.5,
                on_from: 0.5,
                ramp: 0.0,
            },
            ..CollisionConfig::default()
        }),
    ]);
    let m: Mtr<A> = cfg.init(table, &dev, 2);
    assert_eq!(m.extensions.names(), ["commands", "collision"]);
    let paths: Vec<String> = m.param_shapes().into_iter().map(|p| p.0).collect();
    assert!(
        paths
            .iter()
            .any(|p| p == "extensions.commands.embedding.weight"),
        "{paths:?}"
    );
    assert!(!paths.iter().any(|p| p.starts_with("extensions.collision")));
    let m = m.eval();
    let step = |progress_step: u64| -> BTreeMap<String, f64> {
        let ctx = TrainContext::new(0, 0, progress_step, Some(100));
        TrainModel::train_loss(&m, &batch, &ctx).1
    };
    let (off, on) = (step(20), step(60));
    assert_eq!(off["loss_collision/weight"], 0.0);
    assert_eq!(on["loss_collision/weight"], 0.5);
    let col = on["loss_collision"];
    assert!(col > 0.0 && col.is_finite(), "collision {col}");
    // Off: logged as 0 and out of the total; on: total = MTR's + 0.5 * collision (f32 sums).
    assert_eq!(off["loss_collision"], 0.0);
    let base = off["loss"];
    let want = base + 0.5 * col;
    assert!(
        (on["loss"] - want).abs() <= 1e-5 * want,
        "{} vs {want}",
        on["loss"]
    );
}

/// Every parameter of `m` as host values by path.
fn params_host<B: Backend, M: Module<B>>(m: &M) -> BTreeMap<String, Vec<f64>> {
    struct H(BTreeMap<String, Vec<f64>>);
    impl<B: Backend> ptr_core::nn::ParamVisitor<B> for H {
        fn param<const D: usize>(&mut self, path: &str, p: &ptr_core::nn::Param<B, D>) {
            self.0.insert(path.to_string(), p.val().to_vec_f64());
        }
    }
    let mut h = H(BTreeMap::new());
    m.visit("", &mut h);
    h.0
}

/// Sets every parameter of `m` from `src` (MTR's); the regression heads' output layers, `e`
/// channels wider per step, take MTR's 7 rows per step and keep their own extra rows.
fn copy_mtr_params<B: Backend, M: Module<B>>(
    m: &mut M,
    src: &BTreeMap<String, Vec<f64>>,
    e: usize,
) -> usize {
    struct C<'a>(&'a BTreeMap<String, Vec<f64>>, usize, usize);
    impl<B: Backend> ParamVisitorMut<B> for C<'_> {
        fn param<const D: usize>(&mut self, path: &str, p: &mut ptr_core::nn::Param<B, D>) {
            let Some(from) = self.0.get(path) else { return };
            let mut v = p.val().to_vec_f64();
            if v.len() == from.len() {
                v.clone_from(from);
            } else {
                // Rows [t, 7 + e] from [t, 7] (weight [out, in] row-major; bias: one column).
                let e = self.1;
                let cols = p.val().dims().get(1).copied().unwrap_or(1);
                let rows = v.len() / cols;
                assert_eq!(rows % (7 + e), 0, "{path}: {rows} rows");
                for r in 0..rows {
                    let (s, c) = (r / (7 + e), r % (7 + e));
                    if c < 7 {
                        let src = (s * 7 + c) * cols;
                        v[r * cols..(r + 1) * cols].copy_from_slice(&from[src..src + cols]);
                    }
                }
            }
            let dev = p.val().device();
            p.set(Tensor::from_vec(v, p.val().dims(), &dev));
            self.2 += 1;
        }
    }
    let mut c = C(src, e, 0);
    m.visit_mut("", &mut c);
    c.2
}

/// The dynamics loss on MTR: its 2 head channels follow MTR's 7 per step, and with MTR's
/// weights copied in (the extra rows keep their own init) the 7 channels and every MTR loss are
/// MTR's bit for bit: each output of the wider head Linear is the same dot product over the same
/// inputs, and the GEMMs reduce over the inner dimension in an order that does not depend on
/// the output width (the crate's AVX-512 sgemm: a fixed KC; faer: measured here). Off before its
/// start:
/// the total is MTR's and the extra rows get no gradient; on: the total is MTR's + 0.5 x the
/// term, and both extra channels of every layer get finite non-zero gradients.
#[test]
fn dynamics_adds_two_head_channels_and_keeps_mtr_exact() {
    let (batch, table, _) = command_data();
    let dev = Default::default();
    let mut base = MtrConfig::tiny();
    base.encoder.dropout = 0.0;
    base.decoder.dropout = 0.0;
    let mut cfg = base.clone();
    cfg.components = ComponentsConfig(vec![ComponentConfig::Dynamics(DynamicsConfig {
        weight: LossWeight {
            weight: 0.5,
            on_from: 0.5,
            ramp: 0.0,
        },
        ..DynamicsConfig::default()
    })]);
    let plain: Mtr<A> = base.init(table.clone(), &dev, 4);
    let mut dynm: Mtr<A> = cfg.init(table, &dev, 4);
    let from = params_host(&plain);
    assert_eq!(copy_mtr_params(&mut dynm, &from, 2), from.len());
    let (plain, dynm) = (plain.require_grad().train(), dynm.require_grad().train());
    let input = MtrInput::<A>::from_batch(&batch, &dev);
    let (op, od) = (plain.forward(&input), dynm.forward(&input));
    let steps = op.layers[0].trajs.dims()[2];
    for (l, (x, y)) in op.layers.iter().zip(&od.layers).enumerate() {
        assert_eq!(host(&x.trajs), host(&y.trajs), "layer {l}: the 7 channels");
        let e = y.extra.as_ref().expect("dynamics: extra channels");
        assert_eq!(e.dims()[2..], [steps, 2], "layer {l}");
    }
    let step = |m: &Mtr<A>, at: u64| {
        TrainModel::train_loss(m, &batch, &TrainContext::new(0, 0, at, Some(100)))
    };
    let (_, sp) = step(&plain, 20);
    let (toff, soff) = step(&dynm, 20);
    assert_eq!(soff["loss_dynamics/weight"], 0.0);
    assert_eq!(soff["loss_dynamics"], 0.0);
    for (k, v) in &sp {
        assert_eq!(soff[k], *v, "{k}: off vs MTR");
    }
    let (ton, son) = step(&dynm, 60);
    assert_eq!(son["loss_dynamics/weight"], 0.5);
    let dynamics = son["loss_dynamics"];
    assert!(
        dynamics > 0.0 && dynamics.is_finite(),
        "dynamics {dynamics}"
    );
    let want = sp["loss"] + 0.5 * dynamics;
    assert!(
        (son["loss"] - want).abs() <= 1e-5 * want,
        "{} vs {want}",
        son["loss"]
    );
    // Gradients of the extra rows (step s: rows 9 s + 7, 9 s + 8 of the output layer).
    let extra_rows = |g: &ptr_core::autodiff::Gradients<CpuBackend<f32>>, l: usize| {
        let path = format!("motion_decoder.motion_reg_heads.{l}.6.weight");
        let w = grad_of(&dynm, g, &path);
        let cols = w.len() / (steps * 9);
        let row = |r: usize| w[r * cols..(r + 1) * cols].to_vec();
        let yaw: Vec<f64> = (0..steps).flat_map(|s| row(9 * s + 7)).collect();
        let speed: Vec<f64> = (0..steps).flat_map(|s| row(9 * s + 8)).collect();
        (yaw, speed)
    };
    let (goff, gon) = (toff.backward(), ton.backward());
    for l in 0..cfg.decoder.num_decoder_layers {
        let (y, v) = extra_rows(&goff, l);
        assert!(
            y.iter().chain(&v).all(|&x| x == 0.0),
            "layer {l}: off but trained"
        );
        let (y, v) = extra_rows(&gon, l);
        for (what, g) in [("yaw", &y), ("speed", &v)] {
            assert!(
                g.iter().all(|x| x.is_finite()) && g.iter().any(|&x| x != 0.0),
                "layer {l}: {what} rows without a finite non-zero gradient"
            );
        }
    }
}

/// The MTR adapter's current headings (the collision loss projects the other boxes with them):
/// each center agent's own heading in its frame is 0, and every agent moving faster than 3 m/s
/// heads along its velocity within 0.35 rad (synthetic tracks follow their lanes; a wrong pair
/// of channels fails both).
#[test]
fn the_adapters_headings_are_the_agents_own() {
    use ptr_models::models::mtr::hooks::agent_headings;
    let (batch, _, _) = command_data();
    let input = MtrInput::<A>::from_batch(&batch, &Default::default());
    let [b, no, t, c] = input.obj_trajs.dims();
    let h = agent_headings(&input).to_vec_f64();
    for (i, &a) in input.track_index_to_predict.iter().enumerate() {
        assert!(
            h[i * no + a].abs() < 1e-6,
            "center {i}: heading {}",
            h[i * no + a]
        );
    }
    let vel = input
        .obj_trajs
        .narrow(2, t - 1, 1)
        .narrow(3, c - 4, 2)
        .to_vec_f64();
    let mut moving = 0;
    for j in 0..b * no {
        let (vx, vy) = (vel[2 * j], vel[2 * j + 1]);
        if vx.hypot(vy) > 3.0 {
            moving += 1;
            let d = (vy.atan2(vx) - h[j]).cos();
            assert!(
                d > 0.35f64.cos(),
                "agent {j}: heading {} vs velocity ({vx}, {vy})",
                h[j]
            );
        }
    }
    assert!(moving >= 10, "only {moving} moving agents");
}

/// MTR + commands saved as a checkpoint loads as MTR + commands (config and intention points
/// with their command sets from the run directory) and predicts the same, bit for bit.
#[test]
fn a_checkpoint_of_mtr_with_commands_loads_as_that_model() {
    let (batch, table, _) = command_data();
    let dev = Default::default();
    let cfg = with_components(vec![ComponentConfig::Commands(
        CommandsConfig::with_strategy(CommandStrategy::Mlp),
    )]);
    let m: Mtr<A> = cfg.init(table.clone(), &dev, 11);
    let run = tempfile::tempdir().unwrap();
    table
        .to_points()
        .save(&run.path().join("intention_points.json"))
        .unwrap();
    let json = serde_json::to_string_pretty(&cfg).unwrap();
    assert!(json.contains("\"mlp\""), "{json}");
    let optim = AdamW::new(AdamWConfig::default());
    save_checkpoint(
        &run.path().join("checkpoints"),
        &m,
        &optim,
        &TrainerState::new(0),
        &json,
    )
    .unwrap();
    let back: Mtr<CpuBackend<f32>> = load_mtr_checkpoint(run.path(), None).unwrap();
    assert_eq!(back.config, cfg);
    assert_eq!(back.extensions.names(), ["commands"]);
    assert_eq!(back.intention, table);
    s::assert_same_predictions(&m, &back, &batch);
}

#[test]
fn bad_component_configs_name_the_component_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, components: serde_json::Value| {
        let mut v = serde_json::to_value(MtrConfig::tiny()).unwrap();
        v["components"] = components;
        let p = dir.path().join(name);
        std::fs::write(&p, v.to_string()).unwrap();
        p
    };
    // Unknown component name: a parse error naming the file and the name.
    let p = write("unknown.json", serde_json::json!([{"comands": {}}]));
    let e = MtrConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("unknown.json") && e.contains("comands"), "{e}");
    // A misspelt field of a known component.
    let p = write(
        "field.json",
        serde_json::json!([{"commands": {"strategi": "mlp"}}]),
    );
    let e = MtrConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("strategi"), "{e}");
    // Wrong width: parses, then building the model names the component and field.
    let p = write(
        "width.json",
        serde_json::json!([{"commands": {"embed_dim": 7}}]),
    );
    let cfg = MtrConfig::load(&p).unwrap();
    let e = cfg
        .try_init::<CpuBackend<f32>>(IntentionTable::fan(16), &Default::default(), 0)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("commands") && e.contains("embed_dim") && e.contains("32"),
        "{e}"
    );
    // A negative embedding init scale: an error naming the field.
    let p = write(
        "std.json",
        serde_json::json!([{"commands": {"embed_init_std": -1.0, "command_intention_points": false}}]),
    );
    let e = MtrConfig::load(&p)
        .unwrap()
        .try_init::<CpuBackend<f32>>(IntentionTable::fan(16), &Default::default(), 0)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("commands") && e.contains("embed_init_std"),
        "{e}"
    );
    // Command anchors asked for, intention points without command sets.
    let p = write("points.json", serde_json::json!([{"commands": {}}]));
    let e = MtrConfig::load(&p)
        .unwrap()
        .try_init::<CpuBackend<f32>>(IntentionTable::fan(16), &Default::default(), 0)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("command_intention_points"), "{e}");
    // Listed twice.
    let mut cfg = with_components(vec![
        ComponentConfig::Collision(CollisionConfig::default()),
        ComponentConfig::Collision(CollisionConfig::default()),
    ]);
    let e = cfg
        .try_init::<CpuBackend<f32>>(IntentionTable::fan(16), &Default::default(), 0)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("collision") && e.contains("twice"), "{e}");
    cfg.components.0.pop();
    assert!(cfg
        .try_init::<CpuBackend<f32>>(IntentionTable::fan(16), &Default::default(), 0)
        .is_ok());
}

/// The teacher-student command visibility, applied by the data source at each batch's progress:
/// all true commands before a step to 0, none after it (VRU stays: the type gives it away), and
/// at 50 % the same commands hidden for the same seed and step (deterministic), other ones for
/// another seed.
#[test]
fn command_visibility_follows_its_schedule_and_is_seeded() {
    use ptr_models::features::batch::LoaderConfig;
    use ptr_models::planning::{CommandVisibility, Ramp};
    use ptr_models::train::{BatchSource, MtrSource};
    let scenes = s::scenes(12, 8);
    let sc = s::sample_config(32).with_command_visibility(1.0, false);
    let source = |seed: u64, visible: Ramp| {
        let loader = LoaderConfig {
            batch_size: 12,
            // Fixed order: a seed changes only the masks.
            shuffle: false,
            seed,
            workers: 1,
            prefetch: 1,
            ..LoaderConfig::default()
        };
        MtrSource::new(scenes.clone(), sc.clone(), loader).with_visibility(CommandVisibility {
            visible,
            sdc_keeps_command: false,
        })
    };
    let commands = |src: &MtrSource, step: u64| -> Vec<Command> {
        let ctx = TrainContext::new(0, 0, step, Some(10));
        let mut it = src.batches(&ctx, 0);
        it.next().unwrap().unwrap().batch.center_commands
    };
    let step_down = Ramp {
        from: 1.0,
        to: 0.0,
        start: 0.5,
        end: 0.5,
    };
    let truth = commands(&source(1, step_down.clone()), 0);
    let after = commands(&source(1, step_down), 6);
    let known = truth
        .iter()
        .filter(|c| !matches!(c, Command::Unknown | Command::Vru))
        .count();
    assert!(known >= 8, "too few known commands to test: {truth:?}");
    let unknown_or_vru = |c: &Command, t: &Command| match t {
        Command::Vru => *c == Command::Vru,
        _ => *c == Command::Unknown,
    };
    assert!(
        after.iter().zip(&truth).all(|(c, t)| unknown_or_vru(c, t)),
        "{after:?}"
    );
    let half = Ramp::constant(0.5);
    let (a, b) = (
        commands(&source(1, half.clone()), 3),
        commands(&source(1, half.clone()), 3),
    );
    assert_eq!(a, b, "same seed and step, different masks");
    let hidden = |v: &[Command]| v.iter().zip(&truth).filter(|(c, t)| c != t).count();
    let n = hidden(&a);
    assert!(n > 0 && n < known, "{n} of {known} hidden at 50 %");
    let other: Vec<Vec<Command>> = (2..6)
        .map(|seed| commands(&source(seed, half.clone()), 3))
        .collect();
    assert!(
        other.iter().any(|o| *o != a),
        "the mask does not depend on the seed"
    );
}

/// A tiny MTR with the reachable-lanes component, and synthetic scenes featurised for it
/// (commands all visible, so vehicles' lanes are filtered by their command; 16 lanes per agent).
fn lanes_data() -> (MtrBatch, IntentionTable, MtrConfig) {
    let cfg = with_components(vec![ComponentConfig::ReachableLanes(
        ptr_models::planning::ReachableLanesConfig::default(),
    )]);
    let scenes = s::scenes(4, 41);
    let mut sc = s::sample_config(32);
    sc.commands = Some(CommandConfig::default());
    sc.reachable = Some(ptr_models::features::reachable_lanes::ReachableLaneConfig {
        num_lanes: 16,
        ..Default::default()
    });
    let sc = sc.for_components(&cfg.components);
    let table = s::intention(&scenes, &sc, 16);
    (s::batch(&scenes, &sc), table, cfg)
}

/// The lane tokens enter the encoder and the lane branch every decoder layer's fusion (built
/// wider by the decoder width); both change the output; one backward gives every new parameter
/// a finite non-zero gradient, except two that are zero as their MTR counterparts are:
/// `ca_qpos_proj` of the lane layers after the first (only layer 0 uses it) and the weight of
/// layer 0's `query_content_mlps` (its input is MTR's zero initial query content; the bias
/// still learns).
#[test]
fn reachable_lanes_join_the_encoder_and_every_decoder_layer() {
    let (batch, table, cfg) = lanes_data();
    let dev = Default::default();
    let mask = batch
        .reachable_lanes_mask
        .as_ref()
        .expect("lanes in the batch");
    let valid_lanes = (0..mask.shape[0] * mask.shape[1])
        .filter(|&i| {
            let p = mask.shape[2];
            mask.data[i * p..(i + 1) * p].iter().any(|&v| v > 0.0)
        })
        .count();
    assert!(valid_lanes >= 8, "{valid_lanes} valid lanes in the batch");
    let m: Mtr<A> = cfg.init(table, &dev, 5);
    let (dd, dm) = (cfg.decoder.d_model, cfg.decoder.map_d_model);
    let shapes: BTreeMap<String, Vec<usize>> = m.param_shapes().into_iter().collect();
    for l in 0..cfg.decoder.num_decoder_layers {
        let w = first_weight(
            &m,
            &format!("motion_decoder.query_feature_fusion_layers.{l}."),
        );
        assert!(
            shapes[&w].contains(&(2 * dd + dm + dd)),
            "{w}: {:?}, want the lane branch's {dd} columns after MTR's {}",
            shapes[&w],
            2 * dd + dm
        );
    }
    // The branch changes the output; with its output projection zeroed, the lanes still do
    // (through the encoder's local attention).
    let input = MtrInput::<A>::from_batch(&batch, &dev);
    let mut no_lanes = input.clone();
    let (l, msk, c) = no_lanes.reachable.clone().unwrap();
    no_lanes.reachable = Some((l, msk.and(&msk.not()), c));
    let last = |m: &Mtr<A>, x: &MtrInput<A>| {
        no_grad(|| m.forward(x).layers.last().unwrap().trajs.to_vec_f32())
    };
    let ev = m.clone().eval();
    let mut cut = ev.clone();
    assert_eq!(
        zero_params(&mut cut, "extensions.reachable_lanes.out_proj"),
        4
    );
    let (full, branchless) = (last(&ev, &input), last(&cut, &input));
    let d = max_abs_diff(&full, &branchless);
    assert!(d > 1e-4, "the lane branch changes the output by {d}");
    let d = max_abs_diff(&branchless, &last(&cut, &no_lanes));
    assert!(
        d > 1e-4,
        "the lane tokens change the encoder's output by {d}"
    );
    // Gradients.
    let m = m.require_grad().train();
    let targets = MtrTargets::from_batch(&batch, &dev);
    let g = mtr_loss(&m.forward(&input), &targets, &m.config.loss)
        .total
        .backward();
    let unused = |p: &str| {
        p.ends_with(".query_content_mlps.0.weight")
            || (1..cfg.decoder.num_decoder_layers)
                .any(|l| p.contains(&format!(".decoder_layers.{l}.ca_qpos_proj.")))
    };
    let (mut checked, mut bad) = (0, Vec::new());
    for (p, grad) in m.grads_host(&g) {
        if !p.starts_with("extensions.reachable_lanes.") {
            continue;
        }
        checked += 1;
        let live = grad.as_ref().is_some_and(|v| v.iter().any(|&x| x != 0.0));
        let finite = grad
            .as_ref()
            .is_none_or(|v| v.iter().all(|x| x.is_finite()));
        if !finite || live == unused(&p) {
            bad.push(format!("{p} (finite {finite}, non-zero {live})"));
        }
    }
    eprintln!("reachable_lanes: {checked} parameters checked");
    assert!(checked >= 60, "{checked} parameters");
    assert!(bad.is_empty(), "gradients: {bad:#?}");
}

/// A batch featurised without reachable lanes fails on the model with the component, naming
/// the missing input.
#[test]
#[should_panic(expected = "the batch has no reachable lanes")]
fn the_lanes_component_without_lanes_in_the_batch_fails_naming_them() {
    let (batch, table, _) = command_data();
    let cfg = with_components(vec![ComponentConfig::ReachableLanes(
        ptr_models::planning::ReachableLanesConfig::default(),
    )]);
    let m: Mtr<A> = cfg.init(table, &Default::default(), 5);
    m.forward(&MtrInput::<A>::from_batch(&batch, &Default::default()));
}

/// A checkpoint of MTR + reachable lanes (after a training-mode forward, so the lane PointNet's
/// batch-norm statistics are no longer their initial values) loads as that model and predicts
/// identically.
#[test]
fn a_checkpoint_with_reachable_lanes_loads_and_predicts_identically() {
    let (batch, table, cfg) = lanes_data();
    let dev = Default::default();
    let input = MtrInput::<A>::from_batch(&batch, &dev);
    let m: Mtr<A> = cfg.init(table.clone(), &dev, 12).train();
    let _ = no_grad(|| m.forward(&input));
    let run = tempfile::tempdir().unwrap();
    table
        .to_points()
        .save(&run.path().join("intention_points.json"))
        .unwrap();
    let json = serde_json::to_string_pretty(&cfg).unwrap();
    assert!(json.contains("\"reachable_lanes\""), "{json}");
    let optim = AdamW::new(AdamWConfig::default());
    let ckpt = run.path().join("checkpoints");
    save_checkpoint(&ckpt, &m, &optim, &TrainerState::new(0), &json).unwrap();
    let back: Mtr<CpuBackend<f32>> = load_mtr_checkpoint(run.path(), None).unwrap();
    assert_eq!(back.config, cfg);
    assert_eq!(back.extensions.names(), ["reachable_lanes"]);
    let a = no_grad(|| m.eval().forward(&input));
    let fresh: Mtr<A> = cfg.init(table, &dev, 12);
    let f = no_grad(|| fresh.eval().forward(&input));
    let last = |o: &MtrOutput<A>| o.layers.last().unwrap().trajs.to_vec_f32();
    assert!(
        max_abs_diff(&last(&a), &last(&f)) > 1e-4,
        "the training forward left the running statistics as they were"
    );
    let b = back
        .eval()
        .forward(&MtrInput::from_batch(&batch, &Default::default()));
    for (x, y) in a.layers.iter().zip(&b.layers) {
        assert_eq!(x.trajs.to_vec_f32(), y.trajs.to_vec_f32());
        assert_eq!(x.scores.to_vec_f32(), y.scores.to_vec_f32());
    }
}
