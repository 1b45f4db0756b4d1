//! Shared by the metrics tests (`mod metrics_fixtures;`): where the shared fixtures live, and how a
//! test that needs them skips (or fails under `PTR_REQUIRE_FIXTURES=1`) when they are absent.
#![allow(dead_code)]

use std::path::PathBuf;

/// The shared data directory: `<workspace>/../shared/data`, then `/work/shared/data`.
pub fn fixture_dir() -> Option<PathBuf> {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    [
        manifest.join("../../shared/data"),
        manifest.join("../shared/data"),
        PathBuf::from("/work/shared/data"),
    ]
    .into_iter()
    .find(|p| p.is_dir())
}

/// The path of a fixture file, or `None` (after printing why) when it is absent. Panics instead when
/// `PTR_REQUIRE_FIXTURES=1`.
pub fn fixture(rel: &str) -> Option<PathBuf> {
    let found = fixture_dir().map(|d| d.join(rel)).filter(|p| p.exists());
    if found.is_none() {
        if std::env::var("PTR_REQUIRE_FIXTURES").as_deref() == Ok("1") {
            panic!("fixture {rel} not found and PTR_REQUIRE_FIXTURES=1");
        }
        eprintln!(
            "skipping: fixture {rel} not found (looked in ../shared/data and /work/shared/data)"
        );
    }
    found
}

fn main() {}
