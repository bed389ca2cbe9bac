//! Shared test helpers.

use std::path::{Path, PathBuf};

/// A file vendored into the project under `tests/data/`.
pub fn vendored(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// A file from the workplace's `../shared/fixtures/` (too big to vendor). Tests that call this
/// carry `#[cfg_attr(not(shared_fixtures), ignore = "…")]`: `build.rs` sets `shared_fixtures`
/// when the folder exists or `CI` is set, so where it is absent they show as *ignored* in the
/// summary instead of passing without checking anything, and where it should be they fail.
pub fn shared_fixture(rel: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures").join(rel);
    assert!(
        p.exists(),
        "shared fixture {} is missing (this test is enabled because ../shared/fixtures existed or CI \
         is set when the tests were built; `touch build.rs` after adding or removing it)",
        p.display()
    );
    p
}
