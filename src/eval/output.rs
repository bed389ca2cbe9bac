//! Output paths: checked before any computation (a run of hours must not end in "no such
//! folder"), and written atomically: each file goes to a temporary file beside its destination
//! and is renamed over it, and a set of files is renamed only once every member was written, so
//! a failed write never leaves half a set (or half a file) behind.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// `-` (stdout) or a file whose folder exists and accepts new files.
pub fn check_file(path: &Path, flag: &str) -> Result<()> {
    if path == Path::new("-") {
        return Ok(());
    }
    if path.is_dir() {
        return Err(Error::Usage(format!("{flag} {}: is a folder, expected a file", path.display())));
    }
    let dir = parent_of(path);
    if !dir.is_dir() {
        return Err(Error::Usage(format!("{flag} {}: folder {} does not exist", path.display(), dir.display())));
    }
    probe(&dir, flag, path)
}

/// A folder for outputs: created when missing (its parent must exist), and it must accept new
/// files.
pub fn check_dir(dir: &Path, flag: &str) -> Result<()> {
    if !dir.exists() {
        let parent = parent_of(dir);
        if !parent.is_dir() {
            return Err(Error::Usage(format!("{flag} {}: folder {} does not exist", dir.display(), parent.display())));
        }
        std::fs::create_dir(dir).map_err(|e| Error::Usage(format!("{flag} {}: cannot create: {e}", dir.display())))?;
    } else if !dir.is_dir() {
        return Err(Error::Usage(format!("{flag} {}: not a folder", dir.display())));
    }
    probe(dir, flag, dir)
}

fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Creating (and dropping) a temporary file is the only reliable writability test (permissions,
/// read-only mounts, ACLs).
fn probe(dir: &Path, flag: &str, shown: &Path) -> Result<()> {
    tempfile::Builder::new()
        .prefix(".rotorcast-probe-")
        .tempfile_in(dir)
        .map(drop)
        .map_err(|e| Error::Usage(format!("{flag} {}: cannot write there: {e}", shown.display())))
}

/// Write one file atomically (temporary file in the same folder, then rename).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut set = Staged::default();
    set.add(path, bytes)?;
    set.commit()
}

/// A set of outputs written to temporary files first and renamed into place together by
/// [`Staged::commit`]; dropped uncommitted, nothing of it appears.
#[derive(Default)]
pub struct Staged {
    files: Vec<(tempfile::NamedTempFile, PathBuf)>,
    stdout: Vec<u8>,
}

impl Staged {
    /// Stage `bytes` for `path` (`-`: standard output, written at commit).
    pub fn add(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        if path == Path::new("-") {
            self.stdout.extend_from_slice(bytes);
            return Ok(());
        }
        let mut tmp = self.temp_for(path)?;
        tmp.write_all(bytes).and_then(|_| tmp.flush()).map_err(|e| Error::write(path, e))?;
        self.files.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Stage a file that a library writes by path (plotters' backends): `write` gets a temporary
    /// path with the destination's extension (the bitmap backend picks the format by it).
    pub fn add_by_path(&mut self, path: &Path, write: impl FnOnce(&Path) -> std::result::Result<(), String>) -> Result<()> {
        let tmp = self.temp_for(path)?;
        write(tmp.path()).map_err(|e| Error::write(path, std::io::Error::other(e)))?;
        self.files.push((tmp, path.to_path_buf()));
        Ok(())
    }

    fn temp_for(&self, path: &Path) -> Result<tempfile::NamedTempFile> {
        let suffix = path.extension().map_or(String::new(), |e| format!(".{}", e.to_string_lossy()));
        let tmp = tempfile::Builder::new()
            .prefix(".rotorcast-")
            .suffix(&suffix)
            .tempfile_in(parent_of(path))
            .map_err(|e| Error::write(path, e))?;
        // Temporary files are private (0600); an output is an ordinary file.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644)).map_err(|e| Error::write(path, e))?;
        }
        Ok(tmp)
    }

    /// Rename every staged file into place, then write what goes to stdout.
    pub fn commit(self) -> Result<()> {
        for (tmp, dest) in self.files {
            tmp.persist(&dest).map_err(|e| Error::write(&dest, e.error))?;
        }
        if !self.stdout.is_empty() {
            let mut out = std::io::stdout().lock();
            out.write_all(&self.stdout).and_then(|_| out.flush()).map_err(Error::stdout)?;
        }
        Ok(())
    }
}

/// Print to stdout; a closed pipe becomes [`Error::BrokenPipe`] (the run ends quietly).
pub fn print(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes()).and_then(|_| out.flush()).map_err(Error::stdout)
}
