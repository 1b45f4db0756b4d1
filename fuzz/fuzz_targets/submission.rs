//! `ptr_models::fuzzing::submission`: submission bytes decoded and scored against the shared real
//! scenario (for which the seed submission was made), when the fixtures are present.
#![no_main]

extern crate ptr_fuzz;

use std::sync::OnceLock;

use ptr_models::scenario::{read_scenarios, Scenario};

static SCENES: OnceLock<Vec<Scenario>> = OnceLock::new();

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let scenes = SCENES.get_or_init(|| {
        ptr_models::scenario::fixtures::fixture("womd/motion_data_one_scenario.tfrecord")
            .map(|p| read_scenarios(p).expect("the shared scenario reads"))
            .unwrap_or_default()
    });
    ptr_models::fuzzing::submission(data, scenes);
});
