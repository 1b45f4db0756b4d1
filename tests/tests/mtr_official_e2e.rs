//! End to end against the official MTR on the real scenario 637f20cafde22ff8: our features from
//! the WOMD record (with the official pedestrian-flag typo, as the official checkpoint was
//! trained), written as `input.*` tensors and read back (the `ptr features` path), the official
//! weights imported into a checkpoint directory (`ptr import-mtr`) and loaded back, then our
//! forward (`ptr forward`): the fixture's encoder, decoder and final predictions.
//!
//! Our features equal the official ones to float32 rounding, not bit for bit: about 1 ulp in
//! positions (up to 2.3e-5 m on a 110 m polyline center; `features_mtr_official.rs`). Two effects
//! follow, and the tolerances here account for them (the forward test on the fixture's own inputs
//! keeps the tight ones):
//! - KNN near-ties: in 2 of the 2469 encoder rows the 16th and 17th neighbours are at distances
//!   that 1-ulp position changes reorder, so one neighbour differs. Checked: every differing row
//!   swaps neighbours whose squared distances differ by < 1e-3 m^2. Those tokens (and the tokens
//!   that attend to them in layer 1) change by up to 3e-2 and are compared only after the decoder;
//! - the other encoder tokens see the rounding through the sine embeddings (2 pi rad/m) and the
//!   features: they moved by 3.8e-6 (agents) and 5.8e-6 (map), 1.9 and 1.7 times README 5's
//!   noise; allowed 8 times the noise (1.6e-5 and 2.7e-5);
//! - the decoder's outputs are then within 7.2 times README 5's noise (seen, the layer-0 map branch
//!   that attends to the near-tie tokens), allowed 16 times; index tensors must be equal and the
//!   NMS picks exact.

mod support;

use ptr_backend_cpu::{CpuAutodiff, CpuBackend};
use ptr_core::record::{read_safetensors, write_safetensors};
use ptr_models::features::{build_mtr_sample, MtrFeatureConfig};
use ptr_models::models::mtr::checkpoint_io::{import_official_checkpoint, load_mtr_checkpoint};
use ptr_models::models::mtr::official::{batch_from_official_tensors, sample_to_official_tensors};
use ptr_models::models::mtr::trace::official_outputs;
use ptr_models::models::mtr::{Mtr, MtrConfig, MtrInput};
use ptr_models::scenario::fixtures::require_fixture;
use ptr_models::scenario::read_scenarios;
use support::official as o;

type B = CpuBackend<f32>;

/// Our KNN on our positions against the fixture's `enc.knn_index_pair_token` `[b, n, k]`: the rows
/// whose neighbour sets differ must be near-ties; returns `(agent, token)` of those rows and of
/// every token that has one of them as a neighbour (their layer-1 input changed).
fn knn_near_ties(input: &MtrInput<B>, f: &ptr_core::record::TensorFile) -> Vec<(usize, usize)> {
    use ptr_core::prelude::*;
    use ptr_models::models::mtr::encoder::any_valid;
    let &[nb, n, k] = o::shape(f, "enc.knn_index_pair_token").as_slice() else {
        panic!("enc.knn_index_pair_token: not [b, n, k]")
    };
    let pos = Tensor::cat(&[input.obj_last_pos.clone(), input.map_center.clone()], 1);
    assert_eq!(pos.dims()[..2], [nb, n], "our tokens vs the fixture's");
    let valid = BoolTensor::cat(&[any_valid(&input.obj_mask), any_valid(&input.map_mask)], 1);
    let ours = ptr_core::nn::knn_neighbours(&pos, &valid, k).to_vec();
    let want = f.get("enc.knn_index_pair_token").unwrap().to_i64();
    let p = pos.to_vec_f64();
    let d2 = |s: usize, a: usize, b: i64| {
        let (a, b) = ((s * n + a) * 3, (s * n + b as usize) * 3);
        (0..3).map(|c| (p[a + c] - p[b + c]).powi(2)).sum::<f64>()
    };
    let mut bad = Vec::new();
    for r in 0..nb * n {
        let (s, tok) = (r / n, r % n);
        let (mut a, mut b) = (
            ours[r * k..(r + 1) * k].to_vec(),
            want[r * k..(r + 1) * k].to_vec(),
        );
        a.sort_unstable();
        b.sort_unstable();
        if a == b {
            continue;
        }
        let only_ours: Vec<i64> = a.iter().filter(|x| !b.contains(x)).copied().collect();
        let only_theirs: Vec<i64> = b.iter().filter(|x| !a.contains(x)).copied().collect();
        assert_eq!(only_ours.len(), only_theirs.len());
        for (&x, &y) in only_ours.iter().zip(&only_theirs) {
            let (dx, dy) = (d2(s, tok, x), d2(s, tok, y));
            eprintln!(
                "agent {s} token {tok}: neighbour {x} (d2 {dx:.6}) instead of {y} (d2 {dy:.6})"
            );
            assert!(
                (dx - dy).abs() < 1e-3,
                "agent {s} token {tok}: not a near tie"
            );
        }
        bad.push((s, tok));
    }
    assert!(bad.len() <= 4, "{} KNN rows differ", bad.len());
    let mut affected = bad.clone();
    for r in 0..nb * n {
        let s = r / n;
        if want[r * k..(r + 1) * k]
            .iter()
            .any(|&j| bad.contains(&(s, j as usize)))
        {
            affected.push((s, r % n));
        }
    }
    affected
}

#[test]
fn features_import_forward_give_official_predictions() {
    let Some((w, f)) = o::fixtures() else { return };
    let Some(rec) = require_fixture(o::TFRECORD) else {
        return;
    };
    let tmp = tempfile::tempdir().expect("temporary directory");
    let dir = tmp.path();

    let scen = read_scenarios(&rec).unwrap().remove(0);
    let cfg = MtrFeatureConfig {
        compat_official_typo: true,
        ..Default::default()
    };
    let inputs = dir.join("inputs.safetensors");
    write_safetensors(
        &inputs,
        &sample_to_official_tensors(&build_mtr_sample(&scen, &cfg).unwrap()),
    )
    .unwrap();

    let run_dir = dir.join("imported");
    import_official_checkpoint::<CpuAutodiff>(
        &w,
        &MtrConfig::official_small(),
        &o::intention_points(&f),
        &run_dir,
    )
    .unwrap();
    let model: Mtr<B> = load_mtr_checkpoint(&run_dir, None).unwrap();

    let file = read_safetensors(&inputs).unwrap();
    let batch = batch_from_official_tensors(&file, &inputs).unwrap();
    let input = MtrInput::<B>::from_batch(&batch, &Default::default());
    let got = official_outputs(&model, &input);
    let affected = knn_near_ties(&input, &f);
    // Agent tokens come first, then the map tokens.
    let no = o::shape(&f, "input.obj_trajs")[1];
    for (name, off) in [("enc.obj_feature", 0), ("enc.map_feature", no)] {
        let tol = 8.0 * o::noise_of(name);
        let (g, w) = (got[name].to_f64(), f.get(name).unwrap().to_f64());
        assert_eq!(got[name].shape, o::shape(&f, name), "{name}: shape");
        let (n, d) = (got[name].shape[1], got[name].shape[2]);
        let mut dev = 0.0f64;
        for (i, (a, b)) in g.iter().zip(&w).enumerate() {
            let (s, tok) = (i / (n * d), off + (i / d) % n);
            if !affected.contains(&(s, tok)) {
                dev = dev.max((a - b).abs());
            }
        }
        eprintln!("{name} (tokens off the near-ties): max dev {dev:.3e} (tol {tol:.1e})");
        assert!(dev <= tol, "{name}: {dev}");
    }
    o::check_decoder(&got, &f, 16.0, true);
}
