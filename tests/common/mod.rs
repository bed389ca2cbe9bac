//! Shared test helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A file vendored into the project under `tests/data/`.
pub fn vendored(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// A file from the workplace's `../shared/fixtures/` (too big to vendor). Returns `None` when it
/// is absent on a developer's machine (the test then returns early, saying so), and fails the
/// test when `CI` is set, because CI always has `../shared`.
pub fn shared_fixture(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/fixtures")
        .join(rel);
    if p.exists() {
        return Some(p);
    }
    if std::env::var_os("CI").is_some() {
        panic!("CI is set but the shared fixture {} is missing", p.display());
    }
    eprintln!("skipping: shared fixture {} not present", p.display());
    None
}
