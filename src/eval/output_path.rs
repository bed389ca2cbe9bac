//! Output paths, one helper for every command's outputs: checked before any computation (a run
//! of hours must not end in "no such folder"), then written through what the path names. A
//! symlink is followed to its target; a FIFO, a device or a socket is written in place (so
//! `/dev/full` gives a write error and a FIFO's reader gets the bytes); a regular file, or a
//! new one, goes to a temporary file beside the resolved target and is renamed over it, and a
//! set of files is renamed only once every member was written, so a failed write never leaves
//! half a set (or half a file) behind. Every failure to write an output is [`Error::Write`]
//! (exit 1).

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Symlinks followed before giving up (Linux's own limit).
const MAX_LINKS: usize = 40;

/// What an output path leads to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Target {
    /// `-`.
    Stdout,
    /// A regular file, existing or new (after following symlinks): written to a temporary file
    /// beside it and renamed over it.
    Regular(PathBuf),
    /// A FIFO, device or socket: opened and written in place.
    Direct(PathBuf),
}

fn write_err(path: &Path, kind: std::io::ErrorKind, msg: String) -> Error {
    Error::write(path, std::io::Error::new(kind, msg))
}

/// Follow `path`'s symlinks to what it names. A folder is an error: outputs are files.
pub fn resolve(path: &Path) -> Result<Target> {
    if path == Path::new("-") {
        return Ok(Target::Stdout);
    }
    let mut p = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&p).map_err(|e| Error::write(path, e))?;
                p = if to.is_absolute() { to } else { parent_of(&p).join(to) };
            }
            Ok(m) if m.is_dir() => {
                return Err(write_err(
                    path,
                    std::io::ErrorKind::IsADirectory,
                    "is a folder, expected a file".into(),
                ))
            }
            Ok(m) if m.is_file() => return Ok(Target::Regular(p)),
            Ok(_) => return Ok(Target::Direct(p)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Target::Regular(p)),
            Err(e) => return Err(Error::write(path, e)),
        }
    }
    Err(write_err(path, std::io::ErrorKind::Other, format!("more than {MAX_LINKS} symbolic links")))
}

/// `-` (stdout) or a file that can be written: a FIFO or device as it is, a regular file when
/// the folder of its resolved target exists and accepts new files.
pub fn check_file(path: &Path, flag: &str) -> Result<()> {
    match resolve(path).map_err(|e| flagged(e, flag))? {
        Target::Stdout | Target::Direct(_) => Ok(()),
        Target::Regular(p) => {
            let dir = parent_of(&p);
            if !dir.is_dir() {
                return Err(write_err(
                    path,
                    std::io::ErrorKind::NotFound,
                    format!("folder {} does not exist ({flag})", dir.display()),
                ));
            }
            probe(&dir, flag, path)
        }
    }
}

/// Name the option in a write error about its path.
fn flagged(e: Error, flag: &str) -> Error {
    match e {
        Error::Write { path, source } => {
            write_err(&path, source.kind(), format!("{source} ({flag})"))
        }
        other => other,
    }
}

/// A folder for outputs: created when missing (its parent must exist), and it must accept new
/// files.
pub fn check_dir(dir: &Path, flag: &str) -> Result<()> {
    if !dir.exists() {
        let parent = parent_of(dir);
        if !parent.is_dir() {
            return Err(write_err(
                dir,
                std::io::ErrorKind::NotFound,
                format!("folder {} does not exist ({flag})", parent.display()),
            ));
        }
        std::fs::create_dir(dir).map_err(|e| flagged(Error::write(dir, e), flag))?;
    } else if !dir.is_dir() {
        return Err(write_err(
            dir,
            std::io::ErrorKind::NotADirectory,
            format!("not a folder ({flag})"),
        ));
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
        .map_err(|e| flagged(Error::write(shown, e), flag))
}

/// A temporary file beside `dest` (same file system, so the rename is atomic), with `dest`'s
/// permissions when it exists and an ordinary file's (0644) otherwise: temporary files are
/// private (0600).
fn temp_beside(dest: &Path, shown: &Path) -> Result<tempfile::NamedTempFile> {
    let suffix = dest.extension().map_or(String::new(), |e| format!(".{}", e.to_string_lossy()));
    let tmp = tempfile::Builder::new()
        .prefix(".rotorcast-")
        .suffix(&suffix)
        .tempfile_in(parent_of(dest))
        .map_err(|e| Error::write(shown, e))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let perms = std::fs::metadata(dest)
            .map(|m| m.permissions())
            .unwrap_or_else(|_| std::fs::Permissions::from_mode(0o644));
        tmp.as_file().set_permissions(perms).map_err(|e| Error::write(shown, e))?;
    }
    Ok(tmp)
}

/// Write `bytes` into a FIFO or device in place.
fn write_direct(dest: &Path, shown: &Path, bytes: &[u8]) -> Result<()> {
    let mut f =
        std::fs::OpenOptions::new().write(true).open(dest).map_err(|e| Error::write(shown, e))?;
    f.write_all(bytes).and_then(|_| f.flush()).map_err(|e| Error::write(shown, e))
}

/// Write one file (see the module docs: through symlinks, in place for FIFOs and devices,
/// atomically for regular files).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut set = Staged::default();
    set.add(path, bytes)?;
    set.commit()
}

/// One staged output.
enum Entry {
    /// A temporary file to rename over `dest`.
    Temp { tmp: tempfile::NamedTempFile, dest: PathBuf, shown: PathBuf },
    /// Bytes for a FIFO or device, written at commit.
    Direct { dest: PathBuf, shown: PathBuf, bytes: Vec<u8> },
}

/// A set of outputs written to temporary files first and put into place together by
/// [`Staged::commit`]; dropped uncommitted, nothing of it appears.
#[derive(Default)]
pub struct Staged {
    files: Vec<Entry>,
    stdout: Vec<u8>,
}

impl Staged {
    /// Stage `bytes` for `path` (`-`: standard output, written at commit).
    pub fn add(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        match resolve(path)? {
            Target::Stdout => self.stdout.extend_from_slice(bytes),
            Target::Direct(dest) => self.files.push(Entry::Direct {
                dest,
                shown: path.to_path_buf(),
                bytes: bytes.to_vec(),
            }),
            Target::Regular(dest) => {
                let mut tmp = temp_beside(&dest, path)?;
                tmp.write_all(bytes)
                    .and_then(|_| tmp.flush())
                    .map_err(|e| Error::write(path, e))?;
                self.files.push(Entry::Temp { tmp, dest, shown: path.to_path_buf() });
            }
        }
        Ok(())
    }

    /// Stage a file that a library writes by path (plotters' backends): `write` gets a temporary
    /// path with the destination's extension (the bitmap backend picks the format by it).
    pub fn add_by_path(
        &mut self,
        path: &Path,
        write: impl FnOnce(&Path) -> std::result::Result<(), String>,
    ) -> Result<()> {
        let by_path = |tmp: &tempfile::NamedTempFile| {
            write(tmp.path()).map_err(|e| Error::write(path, std::io::Error::other(e)))
        };
        match resolve(path)? {
            Target::Regular(dest) => {
                let tmp = temp_beside(&dest, path)?;
                by_path(&tmp)?;
                self.files.push(Entry::Temp { tmp, dest, shown: path.to_path_buf() });
            }
            target => {
                // Nowhere beside a FIFO, device or stdout to stage: a private temporary file,
                // read back.
                let suffix =
                    path.extension().map_or(String::new(), |e| format!(".{}", e.to_string_lossy()));
                let tmp = tempfile::Builder::new()
                    .prefix(".rotorcast-")
                    .suffix(&suffix)
                    .tempfile()
                    .map_err(|e| Error::write(path, e))?;
                by_path(&tmp)?;
                let bytes = std::fs::read(tmp.path()).map_err(|e| Error::write(path, e))?;
                match target {
                    Target::Direct(dest) => {
                        self.files.push(Entry::Direct { dest, shown: path.to_path_buf(), bytes })
                    }
                    _ => self.stdout.extend_from_slice(&bytes),
                }
            }
        }
        Ok(())
    }

    /// Put every staged file into place, then write what goes to stdout.
    pub fn commit(self) -> Result<()> {
        for e in self.files {
            match e {
                Entry::Temp { tmp, dest, shown } => {
                    tmp.persist(&dest).map_err(|e| Error::write(&shown, e.error))?;
                }
                Entry::Direct { dest, shown, bytes } => write_direct(&dest, &shown, &bytes)?,
            }
        }
        if !self.stdout.is_empty() {
            let mut out = std::io::stdout().lock();
            out.write_all(&self.stdout).and_then(|_| out.flush()).map_err(Error::stdout)?;
        }
        Ok(())
    }
}

/// A streamed output (`decode`'s CSV, too large to hold): the same targets as [`Staged`];
/// [`OutputFile::finish`] puts a regular file into place, dropping it unfinished leaves nothing.
pub struct OutputFile {
    shown: PathBuf,
    sink: Sink,
}

enum Sink {
    Stdout(std::io::BufWriter<std::io::StdoutLock<'static>>),
    Temp(std::io::BufWriter<tempfile::NamedTempFile>, PathBuf),
    Direct(std::io::BufWriter<std::fs::File>),
}

/// Open `path` for a streamed output.
pub fn create(path: &Path) -> Result<OutputFile> {
    let sink = match resolve(path)? {
        Target::Stdout => Sink::Stdout(std::io::BufWriter::new(std::io::stdout().lock())),
        Target::Regular(dest) => {
            Sink::Temp(std::io::BufWriter::new(temp_beside(&dest, path)?), dest)
        }
        Target::Direct(dest) => Sink::Direct(std::io::BufWriter::new(
            std::fs::OpenOptions::new()
                .write(true)
                .open(&dest)
                .map_err(|e| Error::write(path, e))?,
        )),
    };
    let shown = if path == Path::new("-") { PathBuf::from("<stdout>") } else { path.to_path_buf() };
    Ok(OutputFile { shown, sink })
}

impl OutputFile {
    /// The path errors name (`<stdout>` for `-`).
    pub fn path(&self) -> &Path {
        &self.shown
    }

    /// Flush, and rename a regular file's temporary into place.
    pub fn finish(self) -> Result<()> {
        let shown = self.shown;
        let err = |e: std::io::Error| {
            if shown == Path::new("<stdout>") {
                Error::stdout(e)
            } else {
                Error::write(&shown, e)
            }
        };
        match self.sink {
            Sink::Stdout(mut w) => w.flush().map_err(err),
            Sink::Direct(mut w) => w.flush().map_err(err),
            Sink::Temp(w, dest) => {
                let tmp = w.into_inner().map_err(|e| err(e.into_error()))?;
                tmp.persist(&dest).map(drop).map_err(|e| err(e.error))
            }
        }
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.sink {
            Sink::Stdout(w) => w.write(buf),
            Sink::Temp(w, _) => w.write(buf),
            Sink::Direct(w) => w.write(buf),
        }
    }
    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match &mut self.sink {
            Sink::Stdout(w) => w.write_all(buf),
            Sink::Temp(w, _) => w.write_all(buf),
            Sink::Direct(w) => w.write_all(buf),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.sink {
            Sink::Stdout(w) => w.flush(),
            Sink::Temp(w, _) => w.flush(),
            Sink::Direct(w) => w.flush(),
        }
    }
}

/// Print to stdout; a closed pipe becomes [`Error::BrokenPipe`] (the run ends quietly).
pub fn print(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes()).and_then(|_| out.flush()).map_err(Error::stdout)
}
