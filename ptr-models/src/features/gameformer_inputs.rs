//! Every GameFormer open-loop sample of a scenario (`t in range(10, len - 50, 5)`, the official
//! loop) built with the official pipeline and stacked under the GameFormer fixture's `input.*`
//! names, dtypes and metadata (`shared/data/gameformer/README.md` sections 1, 2 and 4.1), as
//! `ptr features --model gameformer` writes them. `input.ref_line` is not written: the model does
//! not read it (`planning_official.rs`).

use std::collections::BTreeMap;

use ptr_core::record::{HostData, HostTensor, TensorFile};

use crate::scenario::Scenario;

use super::array::Array;
use super::error::FeatureError;
use super::planning_sample::{build_planning_sample, PlanningConfig, PlanningSample};

/// The official sample steps: `range(history - 1, len - future, 5)`.
pub fn official_timesteps(num_states: usize, cfg: &PlanningConfig) -> Vec<usize> {
    (cfg.history.saturating_sub(1)..num_states.saturating_sub(cfg.future))
        .step_by(5)
        .collect()
}

/// The official samples of `scenario` at [`official_timesteps`].
pub fn official_samples(scenario: &Scenario) -> Result<Vec<PlanningSample>, FeatureError> {
    let cfg = PlanningConfig::official();
    let sdc = usize::try_from(scenario.sdc_track_index).ok();
    let len = sdc
        .and_then(|i| scenario.tracks.get(i))
        .map_or(0, |t| t.states.len());
    let ts = official_timesteps(len, &cfg);
    if ts.is_empty() {
        return Err(FeatureError::TimeRange {
            scenario: scenario.scenario_id.clone(),
            current: cfg.history as i64 - 1,
            needed: cfg.history,
            future: cfg.future,
            len,
        });
    }
    ts.into_iter()
        .map(|t| build_planning_sample(scenario, t, &cfg))
        .collect()
}

/// One field of every sample stacked along a new first axis.
pub fn stack(samples: &[PlanningSample], f: impl Fn(&PlanningSample) -> &Array) -> HostTensor {
    let mut shape = vec![samples.len()];
    shape.extend_from_slice(&f(&samples[0]).shape);
    HostTensor::f32(
        shape,
        samples.iter().flat_map(|s| f(s).data.clone()).collect(),
    )
}

fn i64s(shape: Vec<usize>, v: Vec<i64>) -> HostTensor {
    HostTensor {
        shape,
        data: HostData::I64(v),
    }
}

/// The stacked `input.*` tensors (B = number of samples) and metadata of the fixture.
pub fn gameformer_input_tensors(scenario: &Scenario) -> Result<TensorFile, FeatureError> {
    let s = official_samples(scenario)?;
    let b = s.len();
    let nn = s[0].track_indices.len() - 1;
    let mut t = BTreeMap::new();
    t.insert("input.ego".into(), stack(&s, |x| &x.ego));
    t.insert("input.neighbors".into(), stack(&s, |x| &x.neighbors));
    t.insert("input.map_lanes".into(), stack(&s, |x| &x.map_lanes));
    t.insert(
        "input.map_crosswalks".into(),
        stack(&s, |x| &x.map_crosswalks),
    );
    t.insert(
        "input.gt_future_states".into(),
        stack(&s, |x| &x.gt_future_states),
    );
    let ts: Vec<i64> = s.iter().map(|x| x.timestep as i64).collect();
    t.insert("input.timestep".into(), i64s(vec![b], ts.clone()));
    t.insert(
        "input.sdc_pose".into(),
        HostTensor::f32(
            vec![b, 3],
            s.iter().flat_map(|x| x.origin.map(|v| v as f32)).collect(),
        ),
    );
    let rows = |f: &dyn Fn(usize) -> i64| -> Vec<i64> {
        s.iter()
            .flat_map(|x| x.track_indices[1..].iter().map(|r| r.map_or(-1, f)))
            .collect()
    };
    let tracks = &scenario.tracks;
    t.insert(
        "input.neighbor_track_index".into(),
        i64s(vec![b, nn], rows(&|i| i as i64)),
    );
    t.insert(
        "input.neighbor_object_id".into(),
        i64s(vec![b, nn], rows(&|i| tracks[i].id as i64)),
    );
    let types: Vec<Vec<i64>> = s
        .iter()
        .map(|x| {
            x.track_indices[1..]
                .iter()
                .map(|r| r.map_or(0, |i| tracks[i].object_type as i64))
                .collect()
        })
        .collect();
    let sdc = scenario.sdc_track_index as usize;
    let metadata = BTreeMap::from([
        ("scenario_id".to_string(), scenario.scenario_id.clone()),
        ("timesteps".to_string(), format!("{ts:?}")),
        ("sdc_track_index".to_string(), sdc.to_string()),
        ("sdc_object_id".to_string(), tracks[sdc].id.to_string()),
        ("neighbor_object_type".to_string(), format!("{types:?}")),
        (
            "source".to_string(),
            "ptr-rs PlanningConfig::official() (GameFormer open_loop_planning/data_process.py); \
             input.ref_line not built"
                .to_string(),
        ),
    ]);
    Ok(TensorFile {
        tensors: t,
        metadata,
    })
}
