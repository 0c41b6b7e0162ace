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
    /// f64 cannot resolve what the camera sees: an object's surface is
    /// much larger than the eye's distance to it (see `precision`).
    #[error(
        "object {object} ({kind}) is {distance:.3e} from the eye but has magnitude \
         {magnitude:.3e}: magnitude / distance = {ratio:.3e}, above the {limit:.3e} \
         (2^32) that f64 and the secondary-ray offset resolve; the image would be \
         rounding noise. Move the eye further from it, or make it smaller",
        limit = crate::precision::MAX_MAGNITUDE_OVER_DISTANCE
    )]
    Precision {
        /// The object, counted from 1 in file order (degenerate ones skipped).
        object: usize,
        /// Its shape (`sphere`, `triangle`, `polygon`, `cone`).
        kind: String,
        /// Its [`Shape::magnitude`](crate::geometry::Shape::magnitude), camera-relative.
        magnitude: f64,
        /// The lower bound on its surface's distance from the eye.
        distance: f64,
        /// `magnitude / distance`.
        ratio: f64,
    },
    /// Building the scene's accelerator could take more memory than the
    /// budget allows (see `accel::memory`): nothing was built.
    #[error(
        "the accelerator over {objects} objects may take up to {needed} bytes to build, \
         over the memory budget of {budget} bytes"
    )]
    Memory {
        /// Objects in the scene.
        objects: usize,
        /// The bound on the build's bytes.
        needed: u64,
        /// The budget given.
        budget: u64,
    },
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
