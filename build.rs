//! Tells the tests whether the workplace's shared fixtures (`../shared/fixtures`, too big to
//! vendor) are there: tests that need them are compiled as normal tests when they are (or when
//! `CI` is set: CI always has them, so a missing fixture fails there) and as `#[ignore]`d tests,
//! counted as "ignored" in the summary, when they are not. Nothing else depends on it.

use std::path::Path;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(shared_fixtures)");
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=CI");
    let fixtures = Path::new("../shared/fixtures");
    if fixtures.is_dir() {
        // Only watched when present: a missing path would rerun this script on every build.
        println!("cargo::rerun-if-changed=../shared/fixtures");
    }
    if fixtures.is_dir() || std::env::var_os("CI").is_some() {
        println!("cargo::rustc-cfg=shared_fixtures");
    }
}
