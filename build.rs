//! Tells the tests what this machine has, so that a test that cannot run here is compiled as
//! an `#[ignore]`d test, counted as "ignored" in the summary, instead of passing without
//! checking anything. Nothing but the tests depends on it.
//!
//! - `cfg(shared_fixtures)`: the workplace's shared fixtures (`../shared/fixtures`, too big to
//!   vendor) are there, or `CI` is set (CI always has them, so a missing fixture fails there).
//! - `cfg(gpu_adapter)`: wgpu should find an adapter here: `CI` is set (CI installs lavapipe,
//!   so no adapter fails the GPU tests there), the target is macOS or Windows (Metal, DX12), or
//!   the Vulkan loader has a driver manifest to read: the files or folders `VK_DRIVER_FILES`
//!   (or the older `VK_ICD_FILENAMES`) names when set, else a `*.json` in one of the loader's
//!   system folders (`/etc/vulkan/icd.d`, `/usr/local/share/vulkan/icd.d`,
//!   `/usr/share/vulkan/icd.d`) or among `VK_ADD_DRIVER_FILES`. It is a prediction, not a
//!   probe (a driver can be installed yet fail to open): where it is set the GPU tests run and
//!   a missing adapter FAILS them (`tests/it/gpu_common`), it never turns them into passes.
//!   A driver in another folder needs `VK_DRIVER_FILES` (or `CI`) at build time;
//!   `tests/it/test_hygiene.rs` fails where an adapter opens but the GPU tests were built
//!   ignored.
//!
//! `touch build.rs` after adding or removing `../shared` or a Vulkan driver.

use std::path::Path;

/// The Vulkan loader's system folders of driver manifests (Linux and the BSDs).
const ICD_DIRS: [&str; 3] =
    ["/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d", "/usr/share/vulkan/icd.d"];

/// The loader's driver variables: the first two replace the search (the older name only
/// when the newer is unset), the last adds to it.
const ICD_VARS: [&str; 3] = ["VK_DRIVER_FILES", "VK_ICD_FILENAMES", "VK_ADD_DRIVER_FILES"];

/// A manifest file, or a folder holding one.
fn has_manifest(p: &Path) -> bool {
    if p.is_file() {
        return true;
    }
    std::fs::read_dir(p)
        .is_ok_and(|d| d.flatten().any(|e| e.path().extension().is_some_and(|x| x == "json")))
}

/// The paths a loader variable names, if it is set.
fn listed(var: &str) -> Option<Vec<std::path::PathBuf>> {
    let v = std::env::var_os(var).filter(|v| !v.is_empty())?;
    Some(std::env::split_paths(&v).collect())
}

fn gpu_adapter_expected() -> bool {
    if std::env::var_os("CI").is_some() {
        return true;
    }
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if matches!(os.as_str(), "macos" | "ios" | "windows") {
        return true;
    }
    let added = listed("VK_ADD_DRIVER_FILES").unwrap_or_default();
    if added.iter().any(|p| has_manifest(p)) {
        return true;
    }
    if let Some(only) = listed("VK_DRIVER_FILES").or_else(|| listed("VK_ICD_FILENAMES")) {
        return only.iter().any(|p| has_manifest(p));
    }
    ICD_DIRS.iter().any(|d| has_manifest(Path::new(d)))
}

fn main() {
    println!("cargo::rustc-check-cfg=cfg(shared_fixtures)");
    println!("cargo::rustc-check-cfg=cfg(gpu_adapter)");
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=CI");
    for var in ICD_VARS {
        println!("cargo::rerun-if-env-changed={var}");
    }
    let fixtures = Path::new("../shared/fixtures");
    if fixtures.is_dir() {
        // Only watched when present: a missing path would rerun this script on every build.
        println!("cargo::rerun-if-changed=../shared/fixtures");
    }
    for d in ICD_DIRS {
        if Path::new(d).is_dir() {
            println!("cargo::rerun-if-changed={d}");
        }
    }
    if fixtures.is_dir() || std::env::var_os("CI").is_some() {
        println!("cargo::rustc-cfg=shared_fixtures");
    }
    if gpu_adapter_expected() {
        println!("cargo::rustc-cfg=gpu_adapter");
    }
}
