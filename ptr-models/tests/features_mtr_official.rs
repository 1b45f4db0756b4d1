//! MTR features on the real WOMD scenario against the official MTR pipeline's tensors
//! (`shared/data/mtr/637f20cafde22ff8_small.safetensors`, `input.*`; see its README section 4.1).
//! With `compat_official_typo = true` our sample must equal MTR's to float32 rounding.
//!
//! Tolerance: MTR computes in float32 with torch (matmul-based rotation, pairwise sums); we use the same
//! operation order, so values agree to a few ulp of their magnitude: 2e-5 relative + 2e-5 absolute
//! (world coordinates of ~1e3 m have an ulp of 6e-5 before centering; after centering values are < 300).

use ptr_models::features::mtr_sample::{build_mtr_sample, MtrFeatureConfig};
use ptr_models::scenario::fixtures::require_fixture;
use ptr_models::scenario::read_scenarios;
use safetensors::SafeTensors;

fn f32s(st: &SafeTensors, name: &str) -> (Vec<f32>, Vec<usize>) {
    let t = st.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    let data = match t.dtype() {
        safetensors::Dtype::F32 => t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect(),
        safetensors::Dtype::I64 => t
            .data()
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes(b.try_into().unwrap()) as f32)
            .collect(),
        d => panic!("{name}: dtype {d:?}"),
    };
    (data, t.shape().to_vec())
}

fn compare(name: &str, got: &[f32], got_shape: &[usize], want: &(Vec<f32>, Vec<usize>)) -> f32 {
    assert_eq!(got_shape, &want.1[..], "{name}: shape");
    let mut worst = 0.0f32;
    let mut at = 0;
    for (i, (&g, &w)) in got.iter().zip(&want.0).enumerate() {
        let err = (g - w).abs() / (2e-5 + 2e-5 * w.abs());
        if err > worst {
            worst = err;
            at = i;
        }
    }
    assert!(
        worst <= 1.0,
        "{name}: flat index {at}: got {}, want {} (shape {:?})",
        got[at],
        want.0[at],
        want.1
    );
    worst
}

#[test]
fn mtr_inputs_match_the_official_pipeline() {
    let (Some(womd), Some(mtr)) = (
        require_fixture("womd/motion_data_one_scenario.tfrecord"),
        require_fixture("mtr/637f20cafde22ff8_small.safetensors"),
    ) else {
        return;
    };
    let scen = read_scenarios(&womd).unwrap().remove(0);
    let bytes = std::fs::read(&mtr).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let cfg = MtrFeatureConfig {
        compat_official_typo: true,
        ..Default::default()
    };
    let s = build_mtr_sample(&scen, &cfg).unwrap();

    let want_tip = f32s(&st, "input.track_index_to_predict");
    assert_eq!(
        s.track_index_to_predict
            .iter()
            .map(|&v| v as f32)
            .collect::<Vec<_>>(),
        want_tip.0
    );
    assert_eq!(
        s.obj_ids.iter().map(|&v| v as f32).collect::<Vec<_>>(),
        f32s(&st, "input.obj_ids").0
    );
    assert_eq!(
        s.obj_types
            .iter()
            .map(|&v| v as i32 as f32)
            .collect::<Vec<_>>(),
        f32s(&st, "input.obj_types").0
    );
    assert_eq!(
        s.center_objects_id
            .iter()
            .map(|&v| v as f32)
            .collect::<Vec<_>>(),
        f32s(&st, "input.center_objects_id").0
    );
    assert_eq!(
        s.center_gt_final_valid_idx
            .iter()
            .map(|&v| v as f32)
            .collect::<Vec<_>>(),
        f32s(&st, "input.center_gt_final_valid_idx").0
    );
    for (name, a) in [
        ("input.obj_trajs", &s.obj_trajs),
        ("input.obj_trajs_mask", &s.obj_trajs_mask),
        ("input.obj_trajs_pos", &s.obj_trajs_pos),
        ("input.obj_trajs_last_pos", &s.obj_trajs_last_pos),
        ("input.obj_trajs_future_state", &s.obj_trajs_future_state),
        ("input.obj_trajs_future_mask", &s.obj_trajs_future_mask),
        ("input.center_gt_trajs", &s.center_gt_trajs),
        ("input.center_gt_trajs_mask", &s.center_gt_trajs_mask),
        ("input.center_objects_world", &s.center_objects_world),
        ("input.center_gt_trajs_src", &s.center_gt_trajs_src),
        ("input.map_polylines_mask", &s.map_polylines_mask),
        ("input.map_polylines", &s.map_polylines),
        ("input.map_polylines_center", &s.map_polylines_center),
    ] {
        let w = compare(name, &a.data, &a.shape, &f32s(&st, name));
        eprintln!("{name}: worst error {w:.3} of tolerance");
    }
}

#[test]
fn fixed_pedestrian_flag_on_the_real_scenario() {
    let Some(womd) = require_fixture("womd/motion_data_one_scenario.tfrecord") else {
        return;
    };
    let scen = read_scenarios(&womd).unwrap().remove(0);
    let s = build_mtr_sample(&scen, &MtrFeatureConfig::default()).unwrap();
    // the first center agent is a pedestrian (README 4.1): its own row carries the pedestrian flag
    assert_eq!(
        s.center_objects_type[0],
        ptr_models::scenario::ObjectType::Pedestrian
    );
    let row = s.obj_trajs.slice(&[0, s.track_index_to_predict[0], 10]);
    assert_eq!(&row[6..10], &[0.0, 1.0, 0.0, 1.0]);
    let peds = s
        .obj_types
        .iter()
        .filter(|t| **t == ptr_models::scenario::ObjectType::Pedestrian)
        .count();
    assert!(peds > 0);
    // by hand, in f64 from the raw states with mtr.md 1.3/1.4's formulas: center agent 1, every kept
    // object at the current step: x' = dx cos(-h) - dy sin(-h), y' = dx sin(-h) + dy cos(-h),
    // sin/cos of the relative heading, rotated velocity. Tolerance 1e-3 m: f32 storage of ~1e3 m
    // world coordinates rounds to 6e-5 m, so 1e-3 catches any formula error (the smallest is ~1e-2).
    let c = &scen.tracks[s.center_track_indices[1]].states[10];
    let a = -(c.heading as f64);
    for (oi, &ti) in s.obj_track_indices.iter().enumerate() {
        let o = &scen.tracks[ti].states[10];
        let f = s.obj_trajs.slice(&[1, oi, 10]);
        if !o.valid {
            assert!(f.iter().all(|&v| v == 0.0));
            continue;
        }
        let (dx, dy) = (o.center_x - c.center_x, o.center_y - c.center_y);
        let x = dx * a.cos() - dy * a.sin();
        let y = dx * a.sin() + dy * a.cos();
        assert!(
            (f[0] as f64 - x).abs() < 1e-3 && (f[1] as f64 - y).abs() < 1e-3,
            "object {oi}: {:?} vs {x} {y}",
            &f[..2]
        );
        let rh = (o.heading - c.heading) as f64;
        assert!((f[23] as f64 - rh.sin()).abs() < 1e-5 && (f[24] as f64 - rh.cos()).abs() < 1e-5);
        let (vx, vy) = (o.velocity_x as f64, o.velocity_y as f64);
        assert!((f[25] as f64 - (vx * a.cos() - vy * a.sin())).abs() < 1e-4);
        assert!((f[26] as f64 - (vx * a.sin() + vy * a.cos())).abs() < 1e-4);
        assert_eq!(f[21], 1.0);
        assert!((f[22] - scen.timestamps_seconds[10] as f32).abs() < 1e-6);
    }
    // shapes and finiteness
    assert_eq!(s.obj_trajs.shape, vec![3, 55, 11, 29]);
    assert_eq!(s.map_polylines.shape, vec![3, 768, 20, 9]);
    assert!(
        s.obj_trajs.all_finite()
            && s.map_polylines.all_finite()
            && s.obj_trajs_future_state.all_finite()
    );
}

/// The tensor file `ptr features` writes (`sample_to_official_tensors`), against every `input.*`
/// tensor of the fixture, with and without the official pedestrian-flag typo.
///
/// Ordering freedom: agents keep the scenario's track order (objects without a valid past dropped),
/// as MTR. Polylines are ordered by the distance of their center to the point 30 m ahead; MTR's
/// `topk` ranks world-frame centers, ours agent-frame ones, so polylines whose distances differ by
/// less than float32 rounding of world coordinates (< 1e-3 m; several such pairs exist in this
/// scenario) could come out swapped. `polyline_order` normalises that: a polyline that does not
/// match its position must match one within 8 positions whose distance differs by < 1e-3 m.
#[test]
fn official_tensor_file_matches_fixture() {
    use ptr_core::record::read_safetensors;
    use ptr_models::models::mtr::official::sample_to_official_tensors;
    let (Some(womd), Some(mtr)) = (
        require_fixture("womd/motion_data_one_scenario.tfrecord"),
        require_fixture("mtr/637f20cafde22ff8_small.safetensors"),
    ) else {
        return;
    };
    let scen = read_scenarios(&womd).unwrap().remove(0);
    let fx = read_safetensors(&mtr).unwrap();
    for typo in [true, false] {
        let cfg = MtrFeatureConfig {
            compat_official_typo: typo,
            ..Default::default()
        };
        let ours = sample_to_official_tensors(&build_mtr_sample(&scen, &cfg).unwrap());
        let want_keys: Vec<&String> = fx
            .tensors
            .keys()
            .filter(|k| k.starts_with("input."))
            .collect();
        assert_eq!(
            ours.tensors.keys().collect::<Vec<_>>(),
            want_keys,
            "the same input.* names"
        );
        let perm = polyline_order(&ours, &fx);
        for (name, t) in &ours.tensors {
            let w = fx.get(name).unwrap();
            assert_eq!(t.shape, w.shape, "{name}: shape");
            assert_eq!(
                std::mem::discriminant(&t.data),
                std::mem::discriminant(&w.data),
                "{name}: dtype"
            );
            let (mut g, want) = (t.to_f64(), w.to_f64());
            if name.starts_with("input.map_polylines") {
                g = permute_dim1(&g, &t.shape, &perm);
            }
            let mut worst = 0.0f64;
            for (i, (&a, &b)) in g.iter().zip(&want).enumerate() {
                // Channel 7 of obj_trajs is the pedestrian flag, checked below.
                if name == "input.obj_trajs" && i % 29 == 7 {
                    continue;
                }
                worst = worst.max((a - b).abs() / (2e-5 + 2e-5 * b.abs()));
            }
            assert!(worst <= 1.0, "{name} (typo {typo}): {worst} of tolerance");
        }
        // The pedestrian flag: always 0 in MTR (and with the typo); without it, 1 exactly at the
        // valid steps of pedestrians.
        let (g, w) = (
            ours.get("input.obj_trajs").unwrap().to_f64(),
            fx.get("input.obj_trajs").unwrap().to_f64(),
        );
        let mask = fx.get("input.obj_trajs_mask").unwrap().to_f64();
        let types = fx.get("input.obj_types").unwrap().to_i64();
        let (no, th) = (types.len(), 11);
        let mut flagged = 0;
        for (row, &m) in mask.iter().enumerate() {
            let obj = (row / th) % no;
            assert_eq!(w[row * 29 + 7], 0.0, "MTR never sets the pedestrian flag");
            let want = if !typo && m != 0.0 && types[obj] == 2 {
                1.0
            } else {
                0.0
            };
            assert_eq!(
                g[row * 29 + 7],
                want,
                "pedestrian flag at row {row} (typo {typo})"
            );
            flagged += (want == 1.0) as usize;
        }
        assert!(typo || flagged > 0, "some pedestrian steps carry the flag");
    }
}

/// For each of our polylines (per center agent), the fixture polyline it equals (see above).
fn polyline_order(
    ours: &ptr_core::record::TensorFile,
    fx: &ptr_core::record::TensorFile,
) -> Vec<usize> {
    let (g, w) = (
        ours.get("input.map_polylines").unwrap(),
        fx.get("input.map_polylines").unwrap(),
    );
    let (b, nm) = (w.shape[0], w.shape[1]);
    let per = w.shape[2] * w.shape[3];
    let (gv, wv) = (g.to_f64(), w.to_f64());
    let centers = fx.get("input.map_polylines_center").unwrap().to_f64();
    let dist = |i: usize| (centers[3 * i] - 30.0).hypot(centers[3 * i + 1]);
    let same = |i: usize, j: usize| {
        gv[i * per..(i + 1) * per]
            .iter()
            .zip(&wv[j * per..(j + 1) * per])
            .all(|(a, b)| (a - b).abs() <= 2e-5 + 2e-5 * b.abs())
    };
    let mut perm = Vec::with_capacity(b * nm);
    for s in 0..b {
        for p in 0..nm {
            let i = s * nm + p;
            if same(i, i) {
                perm.push(p);
                continue;
            }
            let j = (p.saturating_sub(8)..(p + 9).min(nm))
                .find(|&q| same(i, s * nm + q))
                .unwrap_or_else(|| panic!("agent {s} polyline {p}: no matching fixture polyline"));
            assert!(
                (dist(s * nm + j) - dist(i)).abs() < 1e-3,
                "agent {s}: polyline {p} is the fixture's {j}, not a near tie"
            );
            perm.push(j);
        }
        let mut seen = perm[s * nm..].to_vec();
        seen.sort_unstable();
        assert!(
            seen.iter().enumerate().all(|(a, &b)| a == b),
            "a permutation"
        );
    }
    perm
}

/// Reorders dim 1 of `[b, nm, ...]` so that position `perm[s * nm + p]` holds our polyline `p`.
fn permute_dim1(v: &[f64], shape: &[usize], perm: &[usize]) -> Vec<f64> {
    let (b, nm) = (shape[0], shape[1]);
    let per: usize = shape[2..].iter().product();
    let mut out = vec![0.0; v.len()];
    for s in 0..b {
        for p in 0..nm {
            let (src, dst) = ((s * nm + p) * per, (s * nm + perm[s * nm + p]) * per);
            out[dst..dst + per].copy_from_slice(&v[src..src + per]);
        }
    }
    out
}
