//! The documentation points only at what the repository holds: every relative link in the
//! Markdown pages resolves, and every file a page or a source comment cites in backticks
//! (`src/…`, `docs/…`, `shaders/…`, or a bare shader or page name) exists. The dated lab
//! notebook in `docs/perf-log/` keeps the paths of its day, so only its links are checked.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Folders of the repository's own files (no build outputs).
const TREE: [&str; 9] =
    ["src", "tests", "shaders", "scripts", "docs", "benches", "python", ".ci", "examples"];
const SKIP: [&str; 4] = ["target", "__pycache__", ".pytest_cache", "node_modules"];

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if !SKIP.contains(&name.as_str()) && !name.starts_with('.') || name == ".ci" {
                walk(&p, out);
            }
        } else {
            out.push(p);
        }
    }
}

fn repo_files() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for d in TREE {
        walk(&root().join(d), &mut out);
    }
    for f in ["README.md", "BENCHMARKS.md", "Cargo.toml", "build.rs", "rustfmt.toml"] {
        out.push(root().join(f));
    }
    out
}

fn markdown_pages(files: &[PathBuf]) -> Vec<PathBuf> {
    let mut pages: Vec<PathBuf> =
        files.iter().filter(|p| p.extension().is_some_and(|x| x == "md")).cloned().collect();
    pages.retain(|p| p.exists());
    pages
}

/// `[text](target)` targets on a line.
fn link_targets(line: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        match after.find(')') {
            Some(j) => {
                out.push(&after[..j]);
                rest = &after[j..];
            }
            None => break,
        }
    }
    out
}

/// Backticked spans on a line that name a repository file.
fn cited_paths(line: &str) -> Vec<&str> {
    let prefixes = [
        "src/",
        "tests/",
        "shaders/",
        "scripts/",
        "docs/",
        "benches/",
        "python/",
        ".ci/",
        "examples/",
    ];
    let bare_ext = [".md", ".toml", ".wgsl", ".sh", ".py"];
    line.split('`')
        .skip(1)
        .step_by(2)
        .filter(|s| !s.is_empty() && !s.contains(char::is_whitespace))
        // Patterns and placeholders (`tests/it/NAME.rs`, `sequences/<id>.json`, globs) name no one file.
        .filter(|s| !s.contains(['*', '<', '{', '$', '…']) && !s.contains("NAME"))
        .filter(|s| {
            prefixes.iter().any(|p| s.starts_with(p))
                || (!s.contains('/') && bare_ext.iter().any(|e| s.ends_with(e)))
        })
        .map(|s| s.split(':').next().unwrap_or(s).trim_end_matches(['.', ',']))
        .collect()
}

#[test]
fn every_relative_link_and_cited_file_exists() {
    let files = repo_files();
    let names: HashSet<String> = files
        .iter()
        .filter_map(|p| p.file_name())
        .map(|n| n.to_string_lossy().into_owned())
        .collect();
    let exists = |cited: &str, from_dir: &Path| -> bool {
        if !cited.contains('/') {
            return names.contains(cited);
        }
        root().join(cited).exists() || from_dir.join(cited).exists()
    };
    let mut missing = Vec::new();
    let (mut links, mut cites) = (0, 0);
    let pages = markdown_pages(&files);
    assert!(pages.len() >= 10, "README, BENCHMARKS and the docs pages: {}", pages.len());
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap();
        let dir = page.parent().unwrap();
        let notebook = page.components().any(|c| c.as_os_str() == "perf-log");
        let rel = page.strip_prefix(root()).unwrap().display().to_string();
        for (n, line) in text.lines().enumerate() {
            for t in link_targets(line) {
                let path = t.split('#').next().unwrap_or("");
                if path.is_empty() || path.contains("://") || path.starts_with("mailto:") {
                    continue;
                }
                links += 1;
                if !dir.join(path).exists() {
                    missing.push(format!("{rel}:{}: link {t}", n + 1));
                }
            }
            if notebook {
                continue;
            }
            for c in cited_paths(line) {
                cites += 1;
                if !exists(c, dir) {
                    missing.push(format!("{rel}:{}: cites `{c}`", n + 1));
                }
            }
        }
    }
    for src in
        files.iter().filter(|p| p.extension().is_some_and(|x| x == "rs" || x == "py" || x == "sh"))
    {
        let Ok(text) = std::fs::read_to_string(src) else { continue };
        let rel = src.strip_prefix(root()).unwrap().display().to_string();
        for (n, line) in text.lines().enumerate() {
            let l = line.trim_start();
            if !(l.starts_with("//") || l.starts_with('#')) {
                continue;
            }
            for c in cited_paths(l) {
                cites += 1;
                if !exists(c, src.parent().unwrap()) {
                    missing.push(format!("{rel}:{}: cites `{c}`", n + 1));
                }
            }
        }
    }
    assert!(
        links > 20 && cites > 50,
        "checked {links} links and {cites} citations (too few: the scan is broken)"
    );
    assert!(missing.is_empty(), "{} broken:\n{}", missing.len(), missing.join("\n"));
}

#[test]
fn the_link_and_citation_scanners_find_what_they_should() {
    assert_eq!(
        link_targets("see [a](docs/a.md) and [b](https://x.org/y) or [c](#top)"),
        ["docs/a.md", "https://x.org/y", "#top"]
    );
    assert_eq!(cited_paths("in `src/gpu/interface.rs:12`, `common.wgsl` and `x + y`, not `tests/it/NAME.rs`, `docs/*.md` nor `src/…`"), ["src/gpu/interface.rs", "common.wgsl"]);
}

#[test]
fn readme_is_short() {
    let lines = std::fs::read_to_string(root().join("README.md")).unwrap().lines().count();
    assert!(lines <= 200, "README.md has {lines} lines (the rest belongs in docs/)");
}
