//! The `octofarm` command's one error enum: what a command reports before the binary
//! prints `error: ...` and exits 1.
//!
//! Owns: gathering the libraries' errors under one type, their messages unchanged. Must not
//! touch: printing or exit codes (`main.rs`).

/// Everything a command of `octofarm` can fail with.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The master library failed (serving, client calls, the local farm).
    #[error(transparent)]
    Farm(#[from] octofarm_master::FarmError),
    /// The renderer library failed (reading or parsing a scene, settings, image output).
    #[error(transparent)]
    Render(#[from] octofarm_shared::Error),
    /// A command's own check failed (flags that do not go together, bad values), explained.
    #[error("{0}")]
    Usage(String),
}

impl From<String> for CliError {
    fn from(s: String) -> Self {
        CliError::Usage(s)
    }
}
