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
    Corrupt {
        path: PathBuf,
        offset: u64,
        msg: String,
    },
    /// A text line that does not parse (annotations, split files, config).
    #[error("{}:{line}: {msg}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        msg: String,
    },
    /// A well-formed input this version cannot handle.
    #[error("{}: {msg}", path.display())]
    Unsupported { path: PathBuf, msg: String },
    /// Bad command-line usage or inconsistent options.
    #[error("{0}")]
    Usage(String),
    /// A failure that is not the input's fault (GPU device lost, internal invariant).
    #[error("{0}")]
    Runtime(String),
}

impl Error {
    /// Exit code per the command-line contract: 2 for bad usage or bad input, 1 for runtime failures.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Write { .. } | Error::Runtime(_) => 1,
            _ => 2,
        }
    }

    pub fn read(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Read {
            path: path.into(),
            source,
        }
    }

    pub fn write(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Write {
            path: path.into(),
            source,
        }
    }

    pub fn corrupt(path: impl Into<PathBuf>, offset: u64, msg: impl Into<String>) -> Self {
        Error::Corrupt {
            path: path.into(),
            offset,
            msg: msg.into(),
        }
    }

    pub fn header(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Header {
            path: path.into(),
            msg: msg.into(),
        }
    }

    pub fn parse(path: impl Into<PathBuf>, line: usize, msg: impl Into<String>) -> Self {
        Error::Parse {
            path: path.into(),
            line,
            msg: msg.into(),
        }
    }

    pub fn unsupported(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Unsupported {
            path: path.into(),
            msg: msg.into(),
        }
    }
}
