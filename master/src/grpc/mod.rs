//! The master's gRPC adapters: `JobService` ([`jobs`]) and `WorkerService` ([`workers`]) over
//! the [`Farm`](crate::farm::Farm), and the wire <-> domain conversions ([`convert`]).
//!
//! Owns: converting requests and replies and delegating to the farm; streaming chunked
//! scenes and images; the mapping of [`FarmError`] to gRPC `Status` and back (the only
//! place). Must not touch: scheduling, storage or durability (all in `farm`), rendering.

pub mod convert;
pub(crate) mod jobs;
pub(crate) mod workers;

use crate::error::FarmError;
use octofarm_proto::CHUNK_BYTES;
use std::pin::Pin;
use std::sync::Arc;
use tokio_stream::Stream;
use tonic::Status;

impl From<FarmError> for tonic::Status {
    fn from(e: FarmError) -> Self {
        let msg = e.to_string();
        match e {
            FarmError::UnknownJob(_)
            | FarmError::UnknownWorker(_)
            | FarmError::UnknownLease(_)
            | FarmError::UnknownScene(_) => Status::not_found(msg),
            FarmError::NotYourLease { .. } => Status::permission_denied(msg),
            FarmError::WrongLength { .. }
            | FarmError::BadRun(_)
            | FarmError::BadPixels { .. }
            | FarmError::InvalidScene(_)
            | FarmError::InvalidSettings(_)
            | FarmError::Convert(_) => Status::invalid_argument(msg),
            FarmError::SceneTooLarge { .. } => Status::resource_exhausted(msg),
            FarmError::NotFinished { .. }
            | FarmError::NotFinal { .. }
            | FarmError::WrongState { .. } => Status::failed_precondition(msg),
            FarmError::ShuttingDown => Status::unavailable(msg),
            FarmError::Rpc { code, message, .. } => Status::new(code, message),
            FarmError::Transport(_)
            | FarmError::Io { .. }
            | FarmError::Render(_)
            | FarmError::Other(_) => Status::internal(msg),
        }
    }
}

/// A client helper's failed call: the peer's status code and message.
impl From<Status> for FarmError {
    fn from(s: Status) -> Self {
        FarmError::Rpc {
            code: s.code(),
            message: s.message().to_string(),
            transport: std::error::Error::source(&s).is_some(),
        }
    }
}

pub(crate) type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

/// Stream `bytes` as chunks built by `make`.
pub(crate) fn chunked<T: Send + 'static>(
    bytes: Arc<Vec<u8>>,
    make: fn(Vec<u8>, u64) -> T,
) -> BoxStream<T> {
    let total = bytes.len() as u64;
    let chunks: Vec<Result<T, Status>> = if bytes.is_empty() {
        vec![Ok(make(Vec::new(), 0))]
    } else {
        bytes
            .chunks(CHUNK_BYTES)
            .map(|c| Ok(make(c.to_vec(), total)))
            .collect()
    };
    Box::pin(tokio_stream::iter(chunks))
}
