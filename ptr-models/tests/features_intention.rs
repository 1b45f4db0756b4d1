//! Intention points: clustering per type and per vehicle command, JSON round trip, set choice, and the
//! shipped synthetic default.

use ptr_models::features::commands::{Command, CommandConfig};
use ptr_models::features::intention_points::{EndpointCollector, IntentionPoints};
use ptr_models::features::mtr_sample::{build_mtr_sample, MtrFeatureConfig};
use ptr_models::features::toy::t_junction;
use ptr_models::scenario::ObjectType;

#[test]
fn per_type_and_per_command_sets_and_fallbacks() {
    let mut col = EndpointCollector::default();
    for i in 0..200 {
        let f = i as f64;
        col.add(
            ObjectType::Vehicle,
            Command::LeftTurn,
            [20.0 + f % 7.0, 25.0 + f % 5.0],
        );
        col.add(
            ObjectType::Vehicle,
            Command::RightTurn,
            [15.0 + f % 7.0, -20.0 - f % 5.0],
        );
        col.add(
            ObjectType::Vehicle,
            Command::Straight,
            [40.0 + f % 30.0, f % 3.0 - 1.0],
        );
        col.add(ObjectType::Vehicle, Command::Unknown, [60.0, 0.0]);
        col.add(
            ObjectType::Pedestrian,
            Command::Vru,
            [f % 9.0, f % 4.0 - 2.0],
        );
    }
    let ip = col.cluster(8, 3);
    assert_eq!(ip.k, 8);
    assert_eq!(
        ip.per_type.keys().collect::<Vec<_>>(),
        vec!["TYPE_PEDESTRIAN", "TYPE_VEHICLE"]
    );
    assert_eq!(
        ip.per_vehicle_command.keys().collect::<Vec<_>>(),
        vec!["LEFT_TURN", "RIGHT_TURN", "STRAIGHT"]
    );
    let left = ip
        .for_agent(ObjectType::Vehicle, Some(Command::LeftTurn))
        .unwrap();
    assert_eq!(left.len(), 8);
    assert!(left
        .iter()
        .all(|p| p[1] >= 25.0 && p[1] <= 29.0 && p[0] >= 20.0 && p[0] <= 26.0));
    // Unknown vehicles, vehicles with a command that has no set, and VRUs use the per-type sets
    let veh = ip.per_type["TYPE_VEHICLE"].as_slice();
    assert_eq!(
        ip.for_agent(ObjectType::Vehicle, Some(Command::Unknown))
            .unwrap(),
        veh
    );
    assert_eq!(
        ip.for_agent(ObjectType::Vehicle, Some(Command::Stationary))
            .unwrap(),
        veh
    );
    assert_eq!(ip.for_agent(ObjectType::Vehicle, None).unwrap(), veh);
    assert_eq!(
        ip.for_agent(ObjectType::Pedestrian, Some(Command::LeftTurn))
            .unwrap(),
        ip.per_type["TYPE_PEDESTRIAN"].as_slice()
    );
    assert!(ip.for_agent(ObjectType::Cyclist, None).is_none());
    // seeded: same result again
    assert_eq!(col.cluster(8, 3), ip);
    // JSON round trip, and a wrong-size file is rejected
    let dir = tempfile::tempdir().expect("temporary directory");
    let p = dir.path().join("ip.json");
    ip.save(&p).unwrap();
    assert_eq!(IntentionPoints::load(&p).unwrap(), ip);
    let mut bad = ip.clone();
    bad.per_type.get_mut("TYPE_VEHICLE").unwrap().pop();
    bad.save(&p).unwrap();
    assert!(IntentionPoints::load(&p)
        .unwrap_err()
        .to_string()
        .contains("TYPE_VEHICLE"));
}

#[test]
fn endpoints_from_samples_are_gt_final_positions() {
    let s = t_junction();
    let m = build_mtr_sample(&s, &MtrFeatureConfig::default()).unwrap();
    let mut col = EndpointCollector::default();
    col.add_sample(&s, &m, &CommandConfig::default());
    // SDC drives 10 m/s straight for 8 s: endpoint (80, 0), command straight
    let v = &col.per_type["TYPE_VEHICLE"];
    assert_eq!(v.len(), 1);
    assert!((v[0][0] - 80.0).abs() < 1e-3 && v[0][1].abs() < 1e-3);
    assert_eq!(col.per_vehicle_command["STRAIGHT"].len(), 1);
    assert_eq!(col.per_type["TYPE_PEDESTRIAN"].len(), 1);
    assert_eq!(col.per_type["TYPE_CYCLIST"].len(), 1);
}

#[test]
fn shipped_synthetic_default_is_plausible() {
    let ip = IntentionPoints::synthetic_default();
    assert_eq!(ip.k, 64);
    for t in ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"] {
        assert_eq!(ip.per_type[t].len(), 64, "{t}");
    }
    for c in ["LEFT_TURN", "STRAIGHT", "RIGHT_TURN", "STATIONARY"] {
        assert_eq!(ip.per_vehicle_command[c].len(), 64, "{c}");
    }
    let mean = |v: &[[f32; 2]]| {
        let n = v.len() as f32;
        (
            v.iter().map(|p| p[0]).sum::<f32>() / n,
            v.iter().map(|p| p[1]).sum::<f32>() / n,
        )
    };
    // left turns end to the left (y > 0), right turns to the right, stationary near the origin,
    // straight far ahead with little lateral offset
    assert!(mean(&ip.per_vehicle_command["LEFT_TURN"]).1 > 3.0);
    assert!(mean(&ip.per_vehicle_command["RIGHT_TURN"]).1 < -3.0);
    let st = mean(&ip.per_vehicle_command["STATIONARY"]);
    assert!(st.0.hypot(st.1) < 3.0, "{st:?}");
    let sf = mean(&ip.per_vehicle_command["STRAIGHT"]);
    assert!(sf.0 > 10.0 && sf.1.abs() < 3.0, "{sf:?}");
    let ped = ip.per_type["TYPE_PEDESTRIAN"]
        .iter()
        .map(|p| p[0].hypot(p[1]))
        .fold(0.0, f32::max);
    let veh = ip.per_type["TYPE_VEHICLE"]
        .iter()
        .map(|p| p[0].hypot(p[1]))
        .fold(0.0, f32::max);
    assert!(ped < veh);
}

#[test]
fn bad_intention_point_files_give_errors_naming_the_file_and_set() {
    let good = serde_json::to_value(IntentionPoints::synthetic_default()).unwrap();

    // Not JSON at all.
    let e = IntentionPoints::from_json("{ not json", "bad.json").unwrap_err();
    assert!(e.to_string().starts_with("bad.json:"), "{e}");

    // A set with the wrong number of points.
    let mut short = good.clone();
    let sets = short["per_type"].as_object_mut().unwrap();
    let (name, pts) = sets.iter_mut().next().unwrap();
    let name = name.clone();
    pts.as_array_mut().unwrap().pop();
    let e = IntentionPoints::from_json(&short.to_string(), "short.json").unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("short.json") && msg.contains(&name), "{msg}");

    // A missing file.
    let e = IntentionPoints::load(std::path::Path::new("/nonexistent/ip.json")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/ip.json"), "{e}");
}

/// Unknown keys, wrong types and missing fields are errors naming the file and the key; only
/// `per_vehicle_command` may be left out (MTR's per-type sets).
#[test]
fn intention_point_keys_are_checked() {
    let good = serde_json::to_value(IntentionPoints::synthetic_default()).unwrap();
    let err = |v: &serde_json::Value| {
        IntentionPoints::from_json(&v.to_string(), "ip.json")
            .expect_err("a bad file must not load")
            .to_string()
    };

    // A misspelt optional key would otherwise leave the command sets silently empty.
    let mut typo = good.clone();
    let sets = typo
        .as_object_mut()
        .unwrap()
        .remove("per_vehicle_command")
        .unwrap();
    typo["per_vehicle_commands"] = sets;
    let msg = err(&typo);
    assert!(
        msg.starts_with("ip.json:") && msg.contains("per_vehicle_commands"),
        "{msg}"
    );

    let mut wrong = good.clone();
    wrong["per_type"]["TYPE_CYCLIST"][3] = serde_json::json!([1.0, "2"]);
    let msg = err(&wrong);
    assert!(msg.contains("per_type.TYPE_CYCLIST[3][1]"), "{msg}");

    let mut no_k = good.clone();
    no_k.as_object_mut().unwrap().remove("k");
    let msg = err(&no_k);
    assert!(msg.contains("missing field `k`"), "{msg}");

    let mut per_type_only = good.clone();
    per_type_only
        .as_object_mut()
        .unwrap()
        .remove("per_vehicle_command");
    let ip = IntentionPoints::from_json(&per_type_only.to_string(), "mtr.json").unwrap();
    assert!(ip.per_vehicle_command.is_empty() && ip.per_type.len() == 3);
}
