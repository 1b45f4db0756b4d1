//! Locating the shared test fixtures (`shared/data`, see `shared/data/README.md`) from tests, benches
//! and examples: `<workspace>/../shared/data`, then `<workspace>/shared/data`, then `/work/shared/data`.

use std::path::PathBuf;

/// The shared fixture directory, if one exists.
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

/// A fixture file path, if the fixture directory and the file exist.
pub fn fixture(rel: &str) -> Option<PathBuf> {
    fixture_dir().map(|d| d.join(rel)).filter(|p| p.is_file())
}

/// For tests: the fixture path, or `None` after printing why it is skipped. Panics when
/// `PTR_REQUIRE_FIXTURES=1`, so CI cannot silently skip.
pub fn require_fixture(rel: &str) -> Option<PathBuf> {
    match fixture(rel) {
        Some(p) => Some(p),
        None => {
            if std::env::var("PTR_REQUIRE_FIXTURES").is_ok_and(|v| v == "1") {
                panic!("fixture {rel} not found and PTR_REQUIRE_FIXTURES=1");
            }
            eprintln!("skipping: fixture {rel} not found (looked in ../shared/data and /work/shared/data)");
            None
        }
    }
}
