//! Errors are values: every bad input becomes an [`Error`] that names the file
//! (and the line, where there is one) and says what is wrong.

use std::path::{Path, PathBuf};

/// The crate's error type.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The operating system refused a read or write.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A text file has a bad line.
    #[error("{path}:{line}: {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The bad line, counted from 1.
        line: usize,
        /// What is wrong with it.
        msg: String,
    },
    /// A binary or structured file is malformed (no line to name).
    #[error("{path}: {msg}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        msg: String,
    },
    /// An option or a combination of inputs that cannot work.
    #[error("{0}")]
    Invalid(String),
}

/// Shorthand used across the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Io`]: `source` while reading or writing `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    /// An [`Error::Parse`]: `msg` about line `line` (from 1) of `path`.
    pub fn parse(path: &Path, line: usize, msg: impl Into<String>) -> Self {
        Error::Parse {
            path: path.to_path_buf(),
            line,
            msg: msg.into(),
        }
    }
    /// An [`Error::Format`]: `msg` about the file `path`.
    pub fn format(path: &Path, msg: impl Into<String>) -> Self {
        Error::Format {
            path: path.to_path_buf(),
            msg: msg.into(),
        }
    }
    /// An [`Error::Invalid`]: `msg` about an option or input.
    pub fn invalid(msg: impl Into<String>) -> Self {
        Error::Invalid(msg.into())
    }
}
