//! The crate's one error type. Owns how failures are described to a user
//! (file, line, column, what was expected); must not decide exit codes or print.

use std::path::PathBuf;

/// Where in an input file something went wrong (1-based line and column).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// File name as the user gave it (or a label such as `<submitted>`).
    pub file: String,
    /// 1-based line number.
    pub line: u32,
    /// 1-based column number (in characters).
    pub column: u32,
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}:{}", self.file, self.line, self.column)
    }
}

/// Every failure the renderer library can report.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scene file is malformed: where, and what was expected there.
    #[error("{at}: {message}")]
    Parse {
        /// Position of the offending token (or end of file).
        at: Location,
        /// What was found and what was expected.
        message: String,
    },
    /// A scene is well-formed but cannot be rendered (e.g. no `v` view).
    #[error("{file}: {message}")]
    Scene {
        /// File name as the user gave it.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// A render setting is out of range.
    #[error("invalid setting: {0}")]
    Settings(String),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying failure.
        source: std::io::Error,
    },
    /// Encoding an image failed.
    #[error("image encoding failed: {0}")]
    Image(#[from] image::ImageError),
}

/// Result with the crate's error.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Wrap an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
