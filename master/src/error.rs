//! The master library's one error enum.
//!
//! Owns: every failure the scheduler, the store, the farm and the client helpers report.
//! Must not touch: retry policy or printing — callers decide; the mapping to gRPC `Status`
//! (both ways) is in `grpc`, the only place.

use crate::job::{JobId, LeaseId, WorkerId};

/// Everything that can go wrong on the master side (and in the client helpers).
#[derive(Debug, thiserror::Error)]
pub enum FarmError {
    /// No job with this id.
    #[error("no job {0} on this master")]
    UnknownJob(JobId),
    /// A worker id this master never issued (it may have restarted).
    #[error("unknown worker {0}: register again")]
    UnknownWorker(WorkerId),
    /// A lease id this master never issued.
    #[error("unknown lease {0}")]
    UnknownLease(LeaseId),
    /// The lease was issued to another worker.
    #[error("lease {lease} belongs to another worker")]
    NotYourLease {
        /// The lease concerned.
        lease: LeaseId,
    },
    /// A result with the wrong number of pixels.
    #[error("result has {got} pixels, the task needs {expected}")]
    WrongLength {
        /// Pixels the task covers.
        expected: usize,
        /// Pixels sent.
        got: usize,
    },
    /// A run handed in whose leases do not make one band of rows (gap, repeat, another job).
    #[error("bad run: {0}")]
    BadRun(String),
    /// A result with a value the renderer never makes (NaN, infinite, negative).
    #[error("pixel {index} has the value {value}: results must be finite and >= 0")]
    BadPixels {
        /// Index of the first bad pixel in the result.
        index: usize,
        /// Its bad channel value.
        value: f32,
    },
    /// The scene does not parse (the parser's "file:line:col: message").
    #[error("{0}")]
    InvalidScene(String),
    /// Bad render settings or request fields.
    #[error("{0}")]
    InvalidSettings(String),
    /// The scene is larger than the master accepts.
    #[error("scene of {size} bytes is over the {limit}-byte limit")]
    SceneTooLarge {
        /// Bytes sent.
        size: usize,
        /// Bytes accepted.
        limit: usize,
    },
    /// The job has no image (yet).
    #[error("job {job} is {state}, not finished: no image to fetch")]
    NotFinished {
        /// The job.
        job: JobId,
        /// Its state's name.
        state: &'static str,
    },
    /// The job is still running (cancel it first).
    #[error("job {job} is {state}: only a finished, cancelled or failed job can be removed")]
    NotFinal {
        /// The job.
        job: JobId,
        /// Its state's name.
        state: &'static str,
    },
    /// The job is in a state that does not allow this (pause a finished job, retry a
    /// running one...).
    #[error("job {job} is {state}: cannot {action} it")]
    WrongState {
        /// The job.
        job: JobId,
        /// Its state's name.
        state: &'static str,
        /// What was asked, as a verb ("pause", "retry").
        action: &'static str,
    },
    /// No job has a scene with this hash.
    #[error("no scene with hash {0}")]
    UnknownScene(String),
    /// The master is shutting down.
    #[error("the master is shutting down")]
    ShuttingDown,
    /// A gRPC call failed (client helpers): the status' code and message.
    #[error("{message}")]
    Rpc {
        /// The status code the peer answered.
        code: tonic::Code,
        /// Its message.
        message: String,
        /// The call failed in this side's transport (the status carried the h2, hyper or
        /// connect error as its source), not in an answer from the peer.
        transport: bool,
    },
    /// Connecting or serving failed.
    #[error("transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// A wire message did not convert.
    #[error("{0}")]
    Convert(#[from] octofarm_proto::ConvertError),
    /// Reading or writing a file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// What happened.
        source: std::io::Error,
    },
    /// The renderer library failed (image encoding, reading a scene).
    #[error("{0}")]
    Render(#[from] octofarm_shared::Error),
    /// Anything else, with its explanation.
    #[error("{0}")]
    Other(String),
}
