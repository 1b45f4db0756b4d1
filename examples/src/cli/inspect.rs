//! `ptr inspect FILE...`: prints, per scenario, a JSON object with exactly the keys of
//! `shared/data/womd/motion_data_one_scenario.summary.json` (see `ptr_models::scenario::summary`).
//! Output is one JSON array over all files (the format of that summary file), or one object per line
//! with `--jsonl`. Keys are printed in the reference file's order.

use std::error::Error;
use std::io::Write;
use std::path::PathBuf;

use ptr_models::scenario::summary::{summarize, ScenarioSummary};
use ptr_models::scenario::ScenarioReader;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// WOMD Scenario TFRecord files (plain or gzip).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// One compact JSON object per line instead of a pretty JSON array.
    #[arg(long)]
    pub jsonl: bool,
    /// Skip bad records (report them on stderr) instead of failing.
    #[arg(long)]
    pub skip_bad: bool,
}

/// The summaries of every scenario in `files`, in order; the first bad record is an error unless
/// `skip_bad`, in which case skipped records are reported on stderr.
pub fn summaries(
    files: &[PathBuf],
    skip_bad: bool,
) -> Result<Vec<ScenarioSummary>, Box<dyn Error>> {
    let mut out = Vec::new();
    for f in files {
        let mut r = ScenarioReader::open(f)?.skip_bad(skip_bad);
        for s in r.by_ref() {
            out.push(summarize(&s?));
        }
        let rep = r.report();
        if rep.skipped > 0 {
            eprintln!("{}: skipped {} bad record(s)", f.display(), rep.skipped);
            for e in &rep.errors {
                eprintln!("  {e}");
            }
        }
    }
    Ok(out)
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    let all = summaries(&args.files, args.skip_bad)?;
    let stdout = std::io::stdout();
    let mut w = stdout.lock();
    if args.jsonl {
        for v in &all {
            writeln!(w, "{}", serde_json::to_string(v)?)?;
        }
    } else {
        writeln!(w, "{}", serde_json::to_string_pretty(&all)?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptr_models::scenario::fixtures::require_fixture;

    /// The printed JSON equals the official summary (same keys in the same order; values compared as
    /// JSON, where the sums came out bit-identical on this file: any last-digit difference would show).
    #[test]
    fn inspect_prints_the_official_summary() {
        let (Some(rec), Some(sum)) = (
            require_fixture("womd/motion_data_one_scenario.tfrecord"),
            require_fixture("womd/motion_data_one_scenario.summary.json"),
        ) else {
            return;
        };
        let got = serde_json::to_string(&summaries(&[rec], false).unwrap()).unwrap();
        let want: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(sum).unwrap()).unwrap();
        let got_v: serde_json::Value = serde_json::from_str(&got).unwrap();
        assert_eq!(got_v, want);
        // Key order of the first object matches the file's order.
        let text = std::fs::read_to_string(
            require_fixture("womd/motion_data_one_scenario.summary.json").unwrap(),
        )
        .unwrap();
        let order = |s: &str| -> Vec<usize> {
            [
                "scenario_id",
                "num_timestamps",
                "track_types",
                "map_point_counts",
                "first_track",
            ]
            .iter()
            .map(|k| s.find(&format!("\"{k}\"")).unwrap())
            .collect()
        };
        let (a, b) = (order(&got), order(&text));
        assert!(a.windows(2).all(|w| w[0] < w[1]) && b.windows(2).all(|w| w[0] < w[1]));
    }
}
