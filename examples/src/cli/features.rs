//! `ptr features --scenario FILE --out F.safetensors`: MTR's model inputs for the scenario's tracks
//! to predict, written as the official MTR pipeline's `input.*` tensors (names, layout and dtypes of
//! `create_scene_level_data` + `collate_batch`; `shared/data/mtr/README.md` section 4.1), so that
//! they can be compared with the official code or fed to `ptr forward`.
//!
//! ```text
//! ptr features --scenario scenario.tfrecord --out inputs.safetensors --official-typo
//! ```
//! `--official-typo` reproduces MTR's `'TYPE_PEDESTRAIN'` test (the pedestrian flag, channel 7 of
//! `input.obj_trajs`, is then always 0): official checkpoints were trained on such inputs. Without it
//! pedestrians carry their flag. A file with several scenarios needs `--scenario-id`.
//!
//! `--model gameformer` writes GameFormer's open-loop inputs instead: every sample `t in range(10,
//! len - 50, 5)` of the official pipeline stacked under the GameFormer fixture's `input.*` names
//! (`shared/data/gameformer/README.md` section 4.1; `input.ref_line` is not built).

use std::error::Error;
use std::path::PathBuf;

use clap::Parser;
use ptr_core::record::write_safetensors;
use ptr_models::features::gameformer_inputs::gameformer_input_tensors;
use ptr_models::features::{build_mtr_sample, MtrFeatureConfig};
use ptr_models::models::mtr::official::sample_to_official_tensors;
use ptr_models::scenario::read_scenarios;

#[derive(Parser, Debug)]
pub struct Args {
    /// A WOMD Scenario TFRecord file (optionally gzip).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Which scenario of the file (required when it holds several).
    #[arg(long)]
    pub scenario_id: Option<String>,
    /// Output safetensors file.
    #[arg(long)]
    pub out: PathBuf,
    /// Whose inputs: `mtr` or `gameformer`.
    #[arg(long, default_value = "mtr")]
    pub model: String,
    /// Reproduce the official pedestrian-flag typo (for official checkpoints).
    #[arg(long)]
    pub official_typo: bool,
    /// Map polylines per center agent (MTR's NUM_OF_SRC_POLYLINES).
    #[arg(long, default_value_t = 768)]
    pub polylines: usize,
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    let scenarios = read_scenarios(&args.scenario)?;
    let scen = match &args.scenario_id {
        Some(id) => scenarios
            .into_iter()
            .find(|s| &s.scenario_id == id)
            .ok_or_else(|| format!("{}: no scenario {id}", args.scenario.display()))?,
        None if scenarios.len() == 1 => scenarios.into_iter().next().unwrap_or_default(),
        None => {
            return Err(format!(
                "{}: {} scenarios, choose one with --scenario-id",
                args.scenario.display(),
                scenarios.len()
            )
            .into())
        }
    };
    let fail = |e: &dyn std::fmt::Display| {
        format!(
            "{}: scenario {}: {e}",
            args.scenario.display(),
            scen.scenario_id
        )
    };
    match args.model.as_str() {
        "mtr" => {}
        "gameformer" => {
            let file = gameformer_input_tensors(&scen).map_err(|e| fail(&e))?;
            write_safetensors(&args.out, &file)?;
            eprintln!(
                "wrote {} ({} GameFormer samples)",
                args.out.display(),
                file.tensors["input.timestep"].numel()
            );
            return Ok(());
        }
        m => return Err(format!("--model {m}: expected mtr or gameformer").into()),
    }
    let cfg = MtrFeatureConfig {
        compat_official_typo: args.official_typo,
        num_of_src_polylines: args.polylines,
        ..MtrFeatureConfig::default()
    };
    let sample = build_mtr_sample(&scen, &cfg).map_err(|e| fail(&e))?;
    let file = sample_to_official_tensors(&sample);
    write_safetensors(&args.out, &file)?;
    eprintln!(
        "wrote {} ({} center agents, {} objects, {} polylines)",
        args.out.display(),
        sample.track_index_to_predict.len(),
        sample.obj_ids.len(),
        sample.map_polylines.shape[1]
    );
    Ok(())
}
