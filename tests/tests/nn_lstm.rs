//! `ptr_core::nn::Lstm`: parity with PyTorch's `nn.LSTM` on the official GameFormer fixture (its
//! AgentEncoder LSTMs, `shared/data/gameformer/README.md` sections 3 and 4.2), an f64 gradcheck,
//! state passing (a sequence split in two equals the whole) and PyTorch's parameter names and init.

mod nn_common;

use std::collections::BTreeMap;
use std::path::Path;

use nn_common::*;
use ptr_core::nn::{LstmConfig, Module};
use ptr_core::record::{load_tensors, read_safetensors, HostTensor, LoadOptions, TensorFile};
use ptr_core::tensor::Tensor;
use ptr_models::scenario::fixtures::require_fixture;
use rand::rngs::StdRng;
use rand::SeedableRng;

const WEIGHTS: &str = "gameformer/gf_seed0.safetensors";
const SCENE: &str = "gameformer/637f20cafde22ff8.safetensors";

/// The official `nn.LSTM(8, 256, 2, batch_first=True)` under `prefix`, loaded strictly by its
/// PyTorch names (a model built with another seed: every value must come from the file).
fn official_lstm(weights: &TensorFile, prefix: &str, path: &Path) -> ptr_core::nn::Lstm<Cpu> {
    let mut m = LstmConfig::new(8, 256)
        .with_num_layers(2)
        .init::<Cpu>(&dev(), &mut StdRng::seed_from_u64(7));
    let sub: BTreeMap<String, HostTensor> = weights
        .tensors
        .iter()
        .filter_map(|(k, v)| Some((k.strip_prefix(prefix)?.to_string(), v.clone())))
        .collect();
    load_tensors(&mut m, &sub, LoadOptions::strict(), path)
        .unwrap_or_else(|e| panic!("strict load of {prefix}*: {e}"));
    m
}

fn f64s<const D: usize>(t: &Tensor<Cpu, D>) -> Vec<f64> {
    t.to_vec().into_iter().map(f64::from).collect()
}

/// Columns 0..8 (x, y, h, vx, vy, L, W, H) of agent rows `[.., t, 9]` as `[rows, t, 8]`.
fn motion_inputs(f: &TensorFile, key: &str) -> Tensor<Cpu, 3> {
    let h = f
        .get(key)
        .unwrap_or_else(|| panic!("fixture lacks `{key}`"));
    let t = h.shape[h.shape.len() - 2];
    let v = h.to_f64();
    let rows = v.len() / (t * 9);
    let x: Vec<f64> = v
        .chunks_exact(9)
        .flat_map(|r| r[..8].iter().copied())
        .collect();
    Tensor::from_vec(x, [rows, t, 8], &dev())
}

/// The AgentEncoder LSTMs reproduce `enc.ego_lstm_out` and `enc.actor_lstm_out` (all 11 steps of
/// the top layer, 7 samples x 11 agents). Tolerance 1e-6 absolute: the README's measured float32
/// noise of these tensors is 8.5e-8 / 1.3e-7 (max |value| 0.27), i.e. a few ulps of 0.25 (1.5e-8)
/// accumulated over 11 steps x 2 layers of length-264 dot products; an independent f32
/// implementation sums in another order, so we allow ~8x that noise. A wrong gate order or a
/// dropped bias moves the outputs by ~1e-2.
#[test]
fn lstm_matches_official_gameformer_agent_encoder() {
    let (Some(wp), Some(sp)) = (require_fixture(WEIGHTS), require_fixture(SCENE)) else {
        return;
    };
    let w = read_safetensors(&wp).unwrap_or_else(|e| panic!("{e}"));
    let s = read_safetensors(&sp).unwrap_or_else(|e| panic!("{e}"));
    let ego = official_lstm(&w, "encoder.ego_encoder.motion.", &wp);
    let agent = official_lstm(&w, "encoder.agent_encoder.motion.", &wp);
    let atol = 1e-6;

    let x_ego = motion_inputs(&s, "input.ego"); // [7, 11, 8]
    let [b, t, _] = x_ego.dims();
    let out = ego.forward(&x_ego);
    let want = s.get("enc.ego_lstm_out").expect("enc.ego_lstm_out");
    assert_eq!(want.shape, vec![b, t, 256], "enc.ego_lstm_out shape");
    assert_close(
        "ego LSTM vs enc.ego_lstm_out",
        &f64s(&out.output),
        &want.to_f64(),
        0.0,
        atol,
    );
    // h_n of the top layer is the last step's output.
    let last: Tensor<Cpu, 2> = out.output.narrow(1, t - 1, 1).reshape([b, 256]);
    let top: Tensor<Cpu, 2> = out.h.narrow(0, 1, 1).reshape([b, 256]);
    assert_eq!(top.to_vec(), last.to_vec(), "h_n[top] vs output[:, -1]");

    let x_nb = motion_inputs(&s, "input.neighbors"); // [70, 11, 8]
    let n = x_nb.dims()[0] / b;
    let got_nb = agent.forward(&x_nb).output.reshape([b, n, t, 256]);
    let actors = s.get("enc.actor_lstm_out").expect("enc.actor_lstm_out");
    assert_eq!(
        actors.shape,
        vec![b, n + 1, t, 256],
        "enc.actor_lstm_out shape"
    );
    let actors: Tensor<Cpu, 4> = actors.to_tensor(&dev());
    assert_close(
        "agent LSTM vs enc.actor_lstm_out[:, 1..]",
        &f64s(&got_nb),
        &f64s(&actors.narrow(1, 1, n)),
        0.0,
        atol,
    );
}

/// f64 gradcheck of a 2-layer LSTM (b 2, t 3, in 3, h 4) through the outputs and the final
/// `(h, c)`, with respect to every parameter, the input and the initial state.
#[test]
fn lstm_gradcheck() {
    let m = LstmConfig::new(3, 4)
        .with_num_layers(2)
        .init::<Ad64>(&dev(), &mut StdRng::seed_from_u64(1));
    let w = |n: usize, seed: u64| {
        Tensor::<Ad64, 1>::from_vec(rand_vec(n, -1.0, 1.0, seed), [n], &dev())
    };
    gradcheck(
        "lstm",
        m,
        &[
            rand_vec(2 * 3 * 3, -2.0, 2.0, 2),
            rand_vec(2 * 2 * 4, -0.5, 0.5, 3),
            rand_vec(2 * 2 * 4, -0.5, 0.5, 4),
        ],
        true,
        move |m, x| {
            let (h0, c0) = (x[1].reshape([2, 2, 4]), x[2].reshape([2, 2, 4]));
            let o = m.forward_with_state(&x[0].reshape([2, 3, 3]), Some((&h0, &c0)));
            let z = m.forward(&x[0].reshape([2, 3, 3]));
            let flat = |t: &Tensor<Ad64, 3>| t.reshape([t.numel()]);
            flat(&o.output).mul(&w(24, 5)).sum()
                + flat(&o.h).mul(&w(16, 6)).sum()
                + flat(&o.c).mul(&w(16, 7)).sum()
                + flat(&z.output).mul(&w(24, 8)).sum()
        },
    );
}

/// Running the first steps and then the rest from the returned `(h, c)` equals one run over the
/// whole sequence, and a layer stack equals its layers run one after another.
#[test]
fn lstm_state_passing_and_stacking() {
    let m = LstmConfig::new(3, 5)
        .with_num_layers(2)
        .init::<Cpu64>(&dev(), &mut StdRng::seed_from_u64(3));
    let x = Tensor::<Cpu64, 3>::from_vec(rand_vec(2 * 6 * 3, -1.0, 1.0, 9), [2, 6, 3], &dev());
    let whole = m.forward(&x);
    let a = m.forward(&x.narrow(1, 0, 2));
    let b = m.forward_with_state(&x.narrow(1, 2, 4), Some((&a.h, &a.c)));
    let joined = Tensor::cat(&[a.output, b.output], 1);
    assert_close(
        "split run",
        &joined.to_vec(),
        &whole.output.to_vec(),
        1e-12,
        1e-14,
    );
    assert_close("split h_n", &b.h.to_vec(), &whole.h.to_vec(), 1e-12, 1e-14);
    assert_close("split c_n", &b.c.to_vec(), &whole.c.to_vec(), 1e-12, 1e-14);

    let single = |k: usize| ptr_core::nn::Lstm {
        layers: vec![m.layers[k].clone()],
    };
    let l0 = single(0).forward(&x);
    let l1 = single(1).forward(&l0.output);
    assert_eq!(
        l1.output.to_vec(),
        whole.output.to_vec(),
        "stacked vs chained"
    );
    assert_eq!(
        Tensor::cat(&[l0.c, l1.c], 0).to_vec(),
        whole.c.to_vec(),
        "c_n per layer"
    );
}

/// PyTorch's names and shapes (so a state dict loads by name) and `U(-1/sqrt(h), 1/sqrt(h))` init.
#[test]
fn lstm_names_shapes_and_init() {
    let m = LstmConfig::new(8, 16)
        .with_num_layers(2)
        .init::<Cpu>(&dev(), &mut StdRng::seed_from_u64(0));
    let shapes: Vec<(String, Vec<usize>)> = m.param_shapes();
    let want: Vec<(String, Vec<usize>)> = [
        ("weight_ih_l0", vec![64, 8]),
        ("weight_hh_l0", vec![64, 16]),
        ("bias_ih_l0", vec![64]),
        ("bias_hh_l0", vec![64]),
        ("weight_ih_l1", vec![64, 16]),
        ("weight_hh_l1", vec![64, 16]),
        ("bias_ih_l1", vec![64]),
        ("bias_hh_l1", vec![64]),
    ]
    .into_iter()
    .map(|(n, s)| (n.to_string(), s))
    .collect();
    assert_eq!(shapes, want);
    let values: Vec<f64> = m
        .layers
        .iter()
        .flat_map(|l| {
            let mut v = l.weight_ih.val().to_vec();
            v.extend(l.bias_hh.as_ref().expect("bias").val().to_vec());
            v
        })
        .map(f64::from)
        .collect();
    let bound = 0.25; // 1/sqrt(16)
    assert!(
        values.iter().all(|v| v.abs() <= bound),
        "init outside U(-1/4, 1/4)"
    );
    let max = values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(
        max > 0.9 * bound,
        "init max |w| {max} far below the bound {bound}"
    );
    let no_bias = LstmConfig::new(8, 16)
        .with_bias(false)
        .init::<Cpu>(&dev(), &mut StdRng::seed_from_u64(0));
    assert_eq!(
        no_bias.param_shapes().len(),
        2,
        "bias = false has weights only"
    );
}
