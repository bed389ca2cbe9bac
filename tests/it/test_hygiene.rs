//! The test suite itself: no test may pass without checking anything. A test that
//! needs `../shared/fixtures` is ignored, visibly, where they are absent, and runs (failing if
//! they are missing) where they are present or `CI` is set; a test that needs a GPU adapter is
//! ignored where `build.rs` expects none, and runs (failing without one) where it expects one.
//! And every test is in the one test binary, `tests/it`.

use std::path::Path;

/// The marker of a test that needs a GPU adapter:
/// `#[cfg_attr(not(gpu_adapter), ignore = "no GPU adapter on this machine …")]`, or, for one that
/// also needs the fixtures, `all(shared_fixtures, not(gpu_adapter))` (never two `ignore`s).
const GPU_MARKER: [&str; 2] = ["not(gpu_adapter)", "ignore = \"no GPU adapter on this machine"];

fn tests_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests")
}

fn test_sources() -> Vec<(String, String)> {
    let dir = tests_dir().join("it");
    let mut out = Vec::new();
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "rs")
            && p.file_name().is_some_and(|n| n != "test_hygiene.rs" && n != "main.rs")
        {
            out.push((p.display().to_string(), std::fs::read_to_string(&p).unwrap()));
        }
    }
    for helper in ["common/mod.rs", "gpu_common/mod.rs", "hdf5_support/mod.rs"] {
        let p = dir.join(helper);
        out.push((p.display().to_string(), std::fs::read_to_string(&p).unwrap()));
    }
    assert!(out.len() > 20, "found the test files");
    out
}

#[test]
fn build_script_enables_shared_fixture_tests_exactly_when_they_can_run() {
    let present = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures").is_dir();
    let ci = std::env::var_os("CI").is_some();
    // `build.rs` decides at build time; a stale build (fixtures added since) also fails here.
    assert_eq!(cfg!(shared_fixtures), present || ci, "present {present}, CI {ci}");
}

/// Where `build.rs` expected no adapter, none opens now: GPU tests ignored on a machine whose
/// adapter build.rs missed (a driver installed since the build, or one outside the folders it
/// reads) would skip checks that could run. Where it expected one, the GPU tests themselves
/// fail without it.
#[test]
fn gpu_tests_are_ignored_only_where_no_adapter_opens() {
    if cfg!(gpu_adapter) {
        return;
    }
    let dev = rotorcast::gpu::GpuDevice::open(rotorcast::gpu::Need::Any)
        .expect("an adapter was found but failed to open");
    if let Some(d) = dev {
        panic!(
            "the GPU tests were built ignored (no cfg(gpu_adapter): no Vulkan driver manifest found at build time, CI unset), \
             but {} opens: `touch build.rs` after installing a driver, or set VK_DRIVER_FILES (or CI) when building",
            rotorcast::gpu::describe(&d.info)
        );
    }
}

#[test]
fn every_test_file_is_a_module_of_the_one_test_binary() {
    let dir = tests_dir();
    // A file directly in tests/ would not be built at all (Cargo.toml: `autotests = false`).
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        assert!(
            p.extension().is_none_or(|x| x != "rs"),
            "{}: tests go in tests/it/ (with a `mod` line in tests/it/main.rs)",
            p.display()
        );
    }
    let main = std::fs::read_to_string(dir.join("it/main.rs")).unwrap();
    for e in std::fs::read_dir(dir.join("it")).unwrap() {
        let p = e.unwrap().path();
        // proptest reads a module's saved failures from tests/proptest-regressions/NAME.txt
        // (its default: beside the folder of main.rs), not from beside the module.
        assert!(
            p.extension().is_none_or(|x| x != "proptest-regressions"),
            "{}: proptest never reads it here (tests/proptest-regressions/NAME.txt)",
            p.display()
        );
        let name = p.file_stem().unwrap().to_string_lossy().into_owned();
        let module = if p.is_dir() {
            p.join("mod.rs").is_file()
        } else {
            p.extension().is_some_and(|x| x == "rs") && name != "main"
        };
        if module {
            assert!(
                main.lines().any(|l| l.trim_start().starts_with(&format!("mod {name};"))),
                "tests/it/main.rs lacks `mod {name};`: {} is never compiled",
                p.display()
            );
        }
    }
}

#[test]
fn no_test_returns_early_or_prints_a_skip_instead_of_being_ignored() {
    for (path, text) in test_sources() {
        assert!(
            !text.contains("eprintln!(\"skipping") && !text.contains("println!(\"skipping"),
            "{path}: prints a skip instead of #[ignore]"
        );
        assert!(!text.contains("SKIPPED"), "{path}: prints a skip instead of #[ignore]");
        for bad in ["else { return", "else {\n        return", "else { continue"] {
            for (i, _) in text.match_indices(bad) {
                let before = &text[text[..i].rfind('\n').map_or(0, |k| k + 1)..i];
                assert!(
                    !before.contains("shared_fixture")
                        && !before.contains("folder(")
                        && !before.contains("gpu"),
                    "{path}: a fixture or adapter lookup returns early: {before}"
                );
            }
        }
    }
}

/// A test's attributes after its `#[test]` (up to its `fn`), on one line with the spaces that
/// rustfmt puts inside a wrapped attribute removed: `#[cfg_attr(not(x), ignore = "…")]`.
fn attributes(part: &str) -> String {
    let head: Vec<&str> = part.lines().take_while(|l| !l.trim_start().starts_with("fn ")).collect();
    head.join(" ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace("( ", "(")
        .replace(", )", ")")
        .replace(" )", ")")
}

#[test]
fn every_test_reading_shared_fixtures_is_marked_ignorable() {
    let marker = "#[cfg_attr(not(shared_fixtures), ignore";
    for (path, text) in test_sources() {
        let parts: Vec<&str> = text.split("#[test]").collect();
        for part in &parts[1..] {
            // The test's own body: up to the next top-level item.
            let body = part.split("\n}\n").next().unwrap_or(part);
            let uses = body.contains("shared_fixture(")
                || ["b_multichunk_2M", "c_empty", "d_deep_btree_chunk16"]
                    .iter()
                    .any(|n| body.contains(&format!("(\"{n}\"")));
            let guarded = body.contains("cfg!(shared_fixtures)");
            if uses && !guarded {
                let attrs = attributes(part);
                assert!(
                    attrs.contains(marker),
                    "{path}: a test reads ../shared without {marker}: {}",
                    attrs
                );
            }
        }
    }
}

#[test]
fn every_test_needing_a_gpu_adapter_is_marked_ignorable() {
    let mut marked = 0;
    for (path, text) in test_sources() {
        let parts: Vec<&str> = text.split("#[test]").collect();
        for part in &parts[1..] {
            let body = part.split("\n}\n").next().unwrap_or(part);
            // `gpu_common::found()` is for tests that check either way; these need an adapter.
            let uses =
                ["gpu()", "own_gpu()", "= adapter()", "GpuStages::open(", "GpuDevice::open("]
                    .iter()
                    .any(|c| body.contains(c));
            if uses {
                let attrs = attributes(part);
                assert!(GPU_MARKER.iter().all(|m| attrs.contains(m)), "{path}: a test needs a GPU adapter without #[cfg_attr(not(gpu_adapter), ignore = …)]: {attrs}");
                marked += 1;
            }
        }
    }
    assert!(marked >= 10, "found the GPU tests ({marked})");
}

/// The code is formatted as `rustfmt.toml` says (`cargo fmt --check`, the library's crate and
/// the Python module's), so a change shows only what it changes.
#[test]
fn the_code_is_formatted_with_rustfmt_toml() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    for manifest in ["Cargo.toml", "python/Cargo.toml"] {
        let out = std::process::Command::new(&cargo)
            .args(["fmt", "--check", "--manifest-path", manifest])
            .current_dir(root)
            .output()
            .expect("run cargo fmt (rustfmt is part of the default Rust toolchain)");
        let diff = String::from_utf8_lossy(&out.stdout);
        let files: Vec<&str> = diff.lines().filter_map(|l| l.strip_prefix("Diff in ")).collect();
        assert!(
            out.status.success(),
            "{manifest}: `cargo fmt` would change {} places ({}); run `cargo fmt`{}",
            files.len(),
            files.iter().take(5).copied().collect::<Vec<_>>().join(", "),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
