//! FRED split files: one sequence id per line, written `N/`. The canonical and challenging
//! splits are vendored from the FRED repository (Apache-2.0, see `data/fred/README.md`).

use crate::error::{Error, Result};
use std::path::Path;

/// Which half of a split.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Half {
    Train,
    Test,
}

/// Ids of a named split: `canonical` (184 train / 47 test) or `challenging` (172 / 59).
pub fn named(name: &str, half: Half) -> Option<Vec<u32>> {
    let text = match (name, half) {
        ("canonical", Half::Train) => include_str!("../../data/fred/splits/train_split.txt"),
        ("canonical", Half::Test) => include_str!("../../data/fred/splits/test_split.txt"),
        ("challenging", Half::Train) => {
            include_str!("../../data/fred/splits/challenging_train_split.txt")
        }
        ("challenging", Half::Test) => {
            include_str!("../../data/fred/splits/challenging_test_split.txt")
        }
        _ => return None,
    };
    // The vendored files are checked by the tests below; a parse failure here is impossible.
    parse(text, Path::new(name)).ok()
}

/// Read a split file of ids.
pub fn read(path: &Path) -> Result<Vec<u32>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::read(path, e))?;
    parse(&text, path)
}

/// Parse split text: `N/` or `N` per line; blank lines ignored.
pub fn parse(text: &str, path: &Path) -> Result<Vec<u32>> {
    let mut ids = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let s = line.trim();
        if s.is_empty() {
            continue;
        }
        let s = s.strip_suffix('/').unwrap_or(s);
        let id = s.parse::<u32>().map_err(|_| {
            Error::parse(path, i + 1, format!("{line:?} is not a sequence id like `12/`"))
        })?;
        ids.push(id);
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vendored_splits_have_the_published_sizes_and_do_not_overlap() {
        for (name, train, test) in [("canonical", 184, 47), ("challenging", 172, 59)] {
            let tr = named(name, Half::Train).unwrap();
            let te = named(name, Half::Test).unwrap();
            assert_eq!((tr.len(), te.len()), (train, test), "{name}");
            assert!(te.iter().all(|id| !tr.contains(id)), "{name}");
            let mut all: Vec<u32> = tr.iter().chain(&te).copied().collect();
            all.sort();
            all.dedup();
            assert_eq!(all.len(), 231, "{name} covers FRED's 231 sequences");
        }
        assert_eq!(named("canonical", Half::Test).unwrap()[..3], [8, 9, 12]);
        assert!(named("nope", Half::Test).is_none());
    }

    #[test]
    fn a_bad_split_line_names_the_line() {
        let e = parse("1/\nx/\n", Path::new("s.txt")).unwrap_err().to_string();
        assert_eq!(e, "s.txt:2: \"x/\" is not a sequence id like `12/`");
    }
}
