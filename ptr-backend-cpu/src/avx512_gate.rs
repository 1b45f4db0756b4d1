//! Test gate of the AVX-512 code paths (the crate's sgemm, the AVX-512 row-kernel wrappers): on a
//! CPU with the features the test runs and prints the path it runs; without them it prints why
//! it skips, or fails instead when `PTR_REQUIRE_AVX512=1` (for hosts known to have AVX-512, so a
//! broken feature check cannot turn the tests into silent skips).

/// Whether `test` of the AVX-512 path `path` runs here; `has` says whether this CPU has the
/// path's features. Panics when it has not and `PTR_REQUIRE_AVX512=1`.
#[track_caller]
pub fn runs(test: &str, path: &str, has: bool) -> bool {
    if has {
        println!("{test}: running {path}");
        return true;
    }
    if std::env::var("PTR_REQUIRE_AVX512").as_deref() == Ok("1") {
        panic!("{test}: PTR_REQUIRE_AVX512=1 but this CPU lacks the AVX-512 features of {path}");
    }
    println!(
        "{test}: skipped {path}: this CPU lacks its AVX-512 features (PTR_REQUIRE_AVX512=1 fails instead)"
    );
    false
}
