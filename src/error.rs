//! Library errors. Every variant that concerns input names the file, and for corrupt data the
//! byte offset or line number, so a user can find what is wrong without a debugger.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading an input failed (missing file or folder, permission, short read).
    #[error("{}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Writing an output failed (disk full, unwritable folder). Not the user's input's fault.
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file's header is missing, garbled or does not say what is needed.
    #[error("{}: bad header: {msg}", path.display())]
    Header { path: PathBuf, msg: String },
    /// Binary payload that cannot be decoded.
    #[error("{}: corrupt data at byte offset {offset}: {msg}", path.display())]
    Corrupt { path: PathBuf, offset: u64, msg: String },
    /// The file ends inside a word, record or chunk (a truncated file). Readers hand out every
    /// event before it first; files opened through `formats` report it as damage
    /// (`formats::validate`), an error only with `--strict`.
    #[error("{}: corrupt data at byte offset {offset}: file ends {} {unit} ({}truncated file?)", path.display(), if *stray == 0 { "before" } else { "inside" }, match stray { 0 => String::new(), 1 => "1 stray byte; ".into(), n => format!("{n} stray bytes; ") })]
    Truncated {
        path: PathBuf,
        /// Offset of the first byte of the incomplete word, record or chunk.
        offset: u64,
        /// What is incomplete: `a 2-byte word`, `an 8-byte record`, `an ECF chunk`.
        unit: &'static str,
        /// Bytes of it present.
        stray: u64,
    },
    /// A text line that does not parse (annotations, split files, config).
    #[error("{}:{line}: {msg}", path.display())]
    Parse { path: PathBuf, line: usize, msg: String },
    /// An event file whose times do not meet its annotations' (another clock).
    #[error("{}: {msg}", path.display())]
    Misaligned { path: PathBuf, msg: String },
    /// A well-formed input this version cannot handle.
    #[error("{}: {msg}", path.display())]
    Unsupported { path: PathBuf, msg: String },
    /// Bad command-line usage or inconsistent options.
    #[error("{0}")]
    Usage(String),
    /// A failure that is not the input's fault (GPU device lost, internal invariant).
    #[error("{0}")]
    Runtime(String),
    /// A run over many sequences finished, but some of them failed (each was reported and is
    /// listed in the outputs); the rest were scored.
    #[error("{failed} of {total} sequences failed (listed above and in the outputs); the others were scored")]
    SomeFailed { failed: usize, total: usize },
    /// A run over many sequences scored none of them (each failure is in the message).
    #[error("no sequence could be scored: {0}")]
    NothingScored(String),
    /// Standard output was closed by its reader (`| head`): not an error, the run ends quietly.
    #[error("broken pipe")]
    BrokenPipe,
    /// The embedding host asked the run to stop ([`crate::cancel`]; Ctrl-C in Python).
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    /// Exit code per the command-line contract: 2 for bad usage or bad input, 1 for runtime
    /// failures, 3 when some sequences of a run failed and the others were scored, 0 for a
    /// closed standard output.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Write { .. } | Error::Runtime(_) => 1,
            Error::SomeFailed { .. } => 3,
            Error::BrokenPipe => 0,
            // 128 + SIGINT, as a shell reports an interrupted command.
            Error::Cancelled => 130,
            _ => 2,
        }
    }

    /// A write to standard output: a closed pipe ends the run quietly, anything else is a
    /// write error.
    pub fn stdout(e: std::io::Error) -> Self {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            Error::BrokenPipe
        } else {
            Error::write("<stdout>", e)
        }
    }

    /// The byte offset or line an input error points at, for listing failed sequences.
    pub fn location(&self) -> Option<(PathBuf, String)> {
        match self {
            Error::Corrupt { path, offset, .. } | Error::Truncated { path, offset, .. } => {
                Some((path.clone(), format!("byte {offset}")))
            }
            Error::Parse { path, line, .. } => Some((path.clone(), format!("line {line}"))),
            Error::Header { path, .. } => Some((path.clone(), "header".into())),
            Error::Read { path, .. }
            | Error::Unsupported { path, .. }
            | Error::Misaligned { path, .. } => Some((path.clone(), String::new())),
            _ => None,
        }
    }

    pub fn read(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Read { path: path.into(), source }
    }

    pub fn write(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Write { path: path.into(), source }
    }

    pub fn corrupt(path: impl Into<PathBuf>, offset: u64, msg: impl Into<String>) -> Self {
        Error::Corrupt { path: path.into(), offset, msg: msg.into() }
    }

    pub fn header(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Header { path: path.into(), msg: msg.into() }
    }

    pub fn parse(path: impl Into<PathBuf>, line: usize, msg: impl Into<String>) -> Self {
        Error::Parse { path: path.into(), line, msg: msg.into() }
    }

    pub fn unsupported(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Unsupported { path: path.into(), msg: msg.into() }
    }
}
