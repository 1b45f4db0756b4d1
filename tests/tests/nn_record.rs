//! Records: save -> load reproduces outputs bit for bit (parameters and BatchNorm buffers), load
//! errors name the missing / unexpected / mis-shaped keys and leave the module untouched, key-map
//! hooks (split/pack of in-projections, transpose, renames), configs beside the weights, atomic
//! writes and optimiser state round trips.

mod nn_common;

use nn_common::*;
use ptr_core::backend::Backend;
use ptr_core::nn::transformer::{Attend, EncoderLayer, EncoderLayerConfig};
use ptr_core::nn::{AutodiffModule, Module, PolylineEncoder, PolylineEncoderConfig};
use ptr_core::optim::{AdamW, AdamWConfig};
use ptr_core::record::{
    load_module, load_with_config, module_to_tensors, read_safetensors, save_module,
    save_with_config, write_safetensors, HostTensor, KeyMap, LoadOptions, RecordError, TensorFile,
};
use ptr_core::tensor::{BoolTensor, Tensor};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A directory of the calling test's own (removed on drop): tests run in parallel, and one
/// test's atomic write in progress must not show up in another's directory listing.
fn tmp_dir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("ptr-nn-record-")
        .tempdir()
        .expect("temporary directory")
}

#[derive(Clone, Debug)]
struct Net<B: Backend> {
    poly: PolylineEncoder<B>,
    layer: EncoderLayer<B>,
}
ptr_core::impl_module!(Net { poly, layer => "encoder" });

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct NetConfig {
    poly: PolylineEncoderConfig,
    layer: EncoderLayerConfig,
}

impl NetConfig {
    fn small() -> Self {
        NetConfig {
            poly: PolylineEncoderConfig::new(3, 8, 3, 1).with_d_out(8),
            layer: EncoderLayerConfig::new(8, 2, 16),
        }
    }
    fn init<B: Backend>(&self, seed: u64) -> Net<B> {
        let mut r = StdRng::seed_from_u64(seed);
        Net {
            poly: self.poly.init(&Default::default(), &mut r),
            layer: self.layer.init(&Default::default(), &mut r),
        }
    }
}

fn run<B: Backend>(net: &Net<B>) -> Vec<B::FloatElem> {
    let x = Tensor::<B, 4>::from_vec(
        rand_vec(2 * 3 * 4 * 3, -1.0, 1.0, 1),
        [2, 3, 4, 3],
        &Default::default(),
    );
    let v = BoolTensor::<B, 3>::from_vec(
        (0..24).map(|i| i % 5 != 4).collect(),
        [2, 3, 4],
        &Default::default(),
    );
    let f = net.poly.forward(&x, &v);
    net.layer.forward(&f, None, &Attend::Global(None)).to_vec()
}

#[test]
fn save_load_reproduces_outputs_bit_for_bit() {
    let cfg = NetConfig::small();
    let net = cfg.init::<Cpu>(1);
    // Train-mode passes move the BatchNorm running statistics away from their init.
    for _ in 0..3 {
        run(&net);
    }
    let net = net.eval();
    let want = run(&net);
    let dir = tmp_dir();
    let path = dir.path().join("net.safetensors");
    save_with_config(&net, &cfg, &path).unwrap();
    assert!(path.with_extension("json").is_file());
    let (cfg2, loaded) = load_with_config(&path, |c: &NetConfig| c.init::<Cpu>(99)).unwrap();
    assert_eq!(cfg2, cfg);
    let loaded = loaded.eval();
    assert_eq!(
        run(&loaded),
        want,
        "outputs differ after a save/load round trip"
    );
    assert_eq!(module_to_tensors(&loaded), module_to_tensors(&net));
    assert!(net
        .buffer_paths()
        .contains(&"poly.pre_mlps.1.running_var".to_string()));
    assert!(module_to_tensors(&net).contains_key("encoder.self_attn.in_proj_weight"));
    // The directory is this test's own: it holds the two outputs and no temporary file.
    let mut files: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        ["net.json", "net.safetensors"],
        "files left beside the outputs"
    );
    // f64 modules round trip in f64.
    let n64 = cfg.init::<Cpu64>(3).eval();
    let p64 = dir.path().join("net64.safetensors");
    save_module(&n64, &p64, BTreeMap::new()).unwrap();
    let mut back = cfg.init::<Cpu64>(4).eval();
    load_module(&mut back, &p64, &KeyMap::new(), LoadOptions::strict()).unwrap();
    assert_eq!(run(&back), run(&n64));
}

#[test]
fn load_errors_name_the_keys() {
    let cfg = NetConfig::small();
    let net = cfg.init::<Cpu>(1);
    let dir = tmp_dir();
    let path = dir.path().join("ok.safetensors");
    save_module(&net, &path, BTreeMap::new()).unwrap();

    // Shape mismatch: a wider model.
    let mut wide = NetConfig {
        poly: PolylineEncoderConfig::new(3, 8, 3, 1).with_d_out(8),
        layer: EncoderLayerConfig::new(8, 2, 32),
    }
    .init::<Cpu>(2);
    let before = module_to_tensors(&wide);
    let err = load_module(&mut wide, &path, &KeyMap::new(), LoadOptions::strict()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("encoder.linear1.weight")
            && msg.contains("[32, 8]")
            && msg.contains("[16, 8]"),
        "{msg}"
    );
    assert!(matches!(err, RecordError::Mismatch { .. }));
    assert_eq!(
        module_to_tensors(&wide),
        before,
        "a failed load changes nothing"
    );

    // Missing and unexpected keys.
    let mut file = read_safetensors(&path).unwrap();
    file.tensors.remove("encoder.norm2.bias");
    file.tensors
        .insert("encoder.extra".into(), HostTensor::f32(vec![1], vec![0.0]));
    let bad = dir.path().join("bad.safetensors");
    write_safetensors(&bad, &file).unwrap();
    let mut m = cfg.init::<Cpu>(3);
    let msg = load_module(&mut m, &bad, &KeyMap::new(), LoadOptions::strict())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("missing keys: encoder.norm2.bias"), "{msg}");
    assert!(msg.contains("unexpected keys: encoder.extra"), "{msg}");
    assert!(msg.contains("bad.safetensors"), "{msg}");
    let report = load_module(&mut m, &bad, &KeyMap::new(), LoadOptions::lenient()).unwrap();
    assert_eq!(report.missing, ["encoder.norm2.bias"]);

    // A broken file is an error naming the file, not a panic.
    let junk = dir.path().join("junk.safetensors");
    std::fs::write(&junk, b"not a safetensors file").unwrap();
    let msg = load_module(&mut m, &junk, &KeyMap::new(), LoadOptions::strict())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("junk.safetensors"), "{msg}");
}

#[test]
fn key_maps_split_pack_transpose_and_rename() {
    let cfg = NetConfig::small();
    let net = cfg.init::<Cpu>(5).eval();
    let want = run(&net);
    // A foreign checkpoint: separate q/k/v projections, a `model.` prefix, transposed FFN
    // weights and a BatchNorm counter.
    let tensors = module_to_tensors(&net);
    let foreign = KeyMap::new()
        .split_in_proj()
        .rename_prefix("", "model.")
        .transpose("linear1.weight")
        .apply(tensors.clone(), "mem".as_ref())
        .unwrap();
    assert!(foreign.contains_key("model.encoder.self_attn.q_proj.weight"));
    assert_eq!(
        foreign["model.encoder.self_attn.v_proj.bias"].shape,
        vec![8]
    );
    assert_eq!(foreign["model.encoder.linear1.weight"].shape, vec![8, 16]);
    let mut file = TensorFile {
        tensors: foreign,
        metadata: BTreeMap::new(),
    };
    file.tensors.insert(
        "model.poly.pre_mlps.1.num_batches_tracked".into(),
        HostTensor {
            shape: vec![],
            data: ptr_core::record::HostData::I64(vec![3]),
        },
    );
    let dir = tmp_dir();
    let path = dir.path().join("foreign.safetensors");
    write_safetensors(&path, &file).unwrap();
    let back = KeyMap::pytorch()
        .select_prefix("model.")
        .transpose("linear1.weight")
        .pack_in_proj();
    let mut m = cfg.init::<Cpu>(6).eval();
    let report = load_module(&mut m, &path, &back, LoadOptions::strict()).unwrap();
    assert!(report.is_clean(), "{report}");
    assert_eq!(run(&m), want);
}

#[test]
fn adamw_state_round_trip_continues_identically() {
    #[derive(Clone, Debug)]
    struct P<B: Backend> {
        w: ptr_core::nn::Param<B, 2>,
        b: ptr_core::nn::Param<B, 1>,
    }
    ptr_core::impl_module!(P { w, b });
    let init = || {
        P::<Ad> {
            w: ptr_core::nn::Param::new(Tensor::from_vec(
                rand_vec(6, -1.0, 1.0, 7),
                [2, 3],
                &dev(),
            )),
            b: ptr_core::nn::Param::new(Tensor::from_vec(rand_vec(2, -1.0, 1.0, 8), [2], &dev())),
        }
        .require_grad()
    };
    let loss = |m: &P<Ad>| {
        let x = Tensor::<Ad, 2>::from_vec(rand_vec(3, -1.0, 1.0, 9), [1, 3], &dev());
        x.matmul_t(m.w.val(), false, true)
            .add(&m.b.val().reshape([1, 2]))
            .square()
            .sum()
    };
    let mut m = init();
    let mut opt = AdamW::<Ad>::new(AdamWConfig::default());
    for _ in 0..2 {
        let g = loss(&m).backward();
        opt.step(1e-2, &mut m, &g);
    }
    let dir = tmp_dir();
    let path = dir.path().join("adamw.safetensors");
    opt.save(&path).unwrap();
    let wpath = dir.path().join("p.safetensors");
    save_module(&m, &wpath, BTreeMap::new()).unwrap();
    let mut opt2 = AdamW::<Ad>::load(&path, &dev()).unwrap();
    assert_eq!(opt2.state["w"].step, 2);
    let mut m2 = init();
    load_module(&mut m2, &wpath, &KeyMap::new(), LoadOptions::strict()).unwrap();
    let mut m2 = m2.require_grad();
    for _ in 0..2 {
        let g = loss(&m).backward();
        opt.step(1e-2, &mut m, &g);
        let g2 = loss(&m2).backward();
        opt2.step(1e-2, &mut m2, &g2);
    }
    assert_eq!(module_to_tensors(&m), module_to_tensors(&m2));
    // A weights file is not an optimiser state.
    assert!(AdamW::<Ad>::load(&wpath, &dev()).is_err());
}
