//! Runs `ptr cluster` on shards written by `ptr synth`: exit status 0, the intention-point file's
//! schema (`k`, `per_type`, `per_vehicle_command`, k points per set), and with k = 1 each type's
//! point against the mean of its agents' ground-truth endpoints in the agent frame, computed here
//! from the scenarios read with the library (k-means with one center is the mean).

use std::collections::BTreeMap;

use crate::support::{keys, ptr, read_all, synth, tmpdir};
use ptr_models::features::intention_points::IntentionPoints;
use ptr_models::features::MtrFeatureConfig;

/// Per type: the center agents' last valid future positions in their frame at the current step
/// (x forward), for every track to predict of a type MTR predicts with a valid future step.
fn endpoints(glob: &str) -> BTreeMap<String, Vec<[f64; 2]>> {
    let types = MtrFeatureConfig::default().object_types;
    let mut out: BTreeMap<String, Vec<[f64; 2]>> = BTreeMap::new();
    for s in read_all(glob) {
        let cur = s.current_index();
        for r in &s.tracks_to_predict {
            let t = &s.tracks[r.track_index as usize];
            if !types.contains(&t.object_type) {
                continue;
            }
            let Some(g) = t.states[cur + 1..].iter().rev().find(|x| x.valid) else {
                continue;
            };
            let c = &t.states[cur];
            let (dx, dy) = (g.center_x - c.center_x, g.center_y - c.center_y);
            let (sn, cs) = (c.heading as f64).sin_cos();
            out.entry(t.object_type.proto_name().to_string())
                .or_default()
                .push([dx * cs + dy * sn, -dx * sn + dy * cs]);
        }
    }
    out
}

fn cluster(glob: &str, out: &std::path::Path, k: usize) -> (serde_json::Value, String) {
    let o = out.display().to_string();
    let res = ptr(&[
        "cluster",
        "--scenarios",
        glob,
        "--out",
        &o,
        "--k",
        &k.to_string(),
    ]);
    let text = std::fs::read_to_string(out).unwrap();
    (
        serde_json::from_str(&text).unwrap(),
        String::from_utf8_lossy(&res.stderr).into_owned(),
    )
}

#[test]
fn cluster_writes_k_points_per_set_and_the_mean_for_k_1() {
    let tmp = tmpdir();
    let dir = tmp.path();
    let glob = synth(&dir.join("shards"), 8, 3);
    let want = endpoints(&glob);
    assert!(want.contains_key("TYPE_VEHICLE"), "{:?}", want.keys());

    let (v, stderr) = cluster(&glob, &dir.join("k4.json"), 4);
    assert_eq!(keys(&v), ["k", "per_type", "per_vehicle_command"]);
    assert_eq!(v["k"], 4);
    assert_eq!(
        keys(&v["per_type"]),
        want.keys().cloned().collect::<Vec<_>>()
    );
    for (name, set) in v["per_type"]
        .as_object()
        .unwrap()
        .iter()
        .chain(v["per_vehicle_command"].as_object().unwrap())
    {
        let pts = set.as_array().unwrap();
        assert_eq!(pts.len(), 4, "{name}: {set}");
        assert!(pts
            .iter()
            .all(|p| p.as_array().is_some_and(|xy| xy.len() == 2)));
    }
    // The endpoints counted per type, as the tool reports them.
    for (name, e) in &want {
        let line = format!("{name}: {} endpoints", e.len());
        assert!(stderr.contains(&line), "no `{line}` in:\n{stderr}");
    }
    IntentionPoints::load(&dir.join("k4.json")).expect("the file loads as intention points");

    let (v, _) = cluster(&glob, &dir.join("k1.json"), 1);
    for (name, e) in &want {
        let mean = [0, 1].map(|i| e.iter().map(|p| p[i]).sum::<f64>() / e.len() as f64);
        let got = &v["per_type"][name][0];
        // Endpoints are f32 in the features and the point is stored as f32: 1e-3 m over
        // endpoints of tens of metres.
        for i in 0..2 {
            let g = got[i].as_f64().unwrap();
            assert!(
                (g - mean[i]).abs() < 1e-3,
                "{name}: point {got} vs mean {mean:?}"
            );
        }
    }
}
