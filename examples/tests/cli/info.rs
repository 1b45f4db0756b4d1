//! Runs `ptr info`: exit status 0, the JSON keys, and the parameter count against the parameters
//! of the model built here (allocated and counted tensor by tensor, not the config's formula):
//! `full` (the paper's ~65.8 M), a config read from a JSON file, and PTR (MTR plus every planning
//! component) built with its components.

use crate::support::{keys, ptr, tmpdir};
use ptr_backend_cpu::CpuBackend;
use ptr_core::nn::Module;
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig};

fn info_of(model: &str, config: &str) -> serde_json::Value {
    let out = ptr(&["info", "--model", model, "--config", config]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        keys(&v),
        ["base_params", "components", "config", "model", "params"],
        "{v}"
    );
    assert_eq!(v["model"], model);
    v
}

fn info(config: &str) -> serde_json::Value {
    let v = info_of("mtr", config);
    assert_eq!(v["params"], v["base_params"], "no components: {v}");
    v
}

fn built_params(cfg: &MtrConfig) -> u64 {
    let k = cfg.decoder.num_intention_points;
    let mut table = IntentionTable::fan(k);
    table.vehicle_commands = Some(std::array::from_fn(|_| table.sets[0].clone()));
    let m: Mtr<CpuBackend<f32>> = cfg.init(table, &Default::default(), 0);
    m.num_params() as u64
}

#[test]
fn info_counts_ptr_with_its_components() {
    let v = info_of("ptr", "small");
    assert_eq!(v["config"], "ptr-small");
    let names: Vec<&str> = v["components"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["commands", "reachable_lanes", "collision", "dynamics"]
    );
    let (n, base) = (
        v["params"].as_u64().unwrap(),
        v["base_params"].as_u64().unwrap(),
    );
    let cfg = ptr_models::models::ptr::named("small").unwrap();
    assert_eq!(n, built_params(&cfg));
    assert_eq!(base, MtrConfig::small().num_params() as u64);
    assert!(
        n > base,
        "the lane encoder and branch add parameters: {n} vs {base}"
    );
}

#[test]
fn info_reports_the_parameters_of_the_built_model() {
    let v = info("full");
    assert_eq!(v["config"], "full");
    let n = v["params"].as_u64().unwrap();
    // reference/mtr.md 5.3: about 65.78 M (BatchNorm running statistics excluded).
    assert!((65_700_000..=65_900_000).contains(&n), "{n}");
    assert_eq!(n, built_params(&MtrConfig::full()));

    // A config file: tiny with a third decoder layer.
    let mut cfg = MtrConfig::tiny();
    cfg.name = "tiny-3".into();
    cfg.decoder.num_decoder_layers = 3;
    let tmp = tmpdir();
    let dir = tmp.path();
    let file = dir.join("tiny3.json");
    std::fs::write(&file, serde_json::to_string(&cfg).unwrap()).unwrap();
    let v = info(file.to_str().unwrap());
    assert_eq!(v["config"], "tiny-3");
    let n = v["params"].as_u64().unwrap();
    assert_eq!(n, built_params(&cfg));
    assert_ne!(
        n,
        built_params(&MtrConfig::tiny()),
        "the file's change counts"
    );
}
