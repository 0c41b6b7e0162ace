//! The octofarm gRPC contract, package `octofarm.v1`.
//!
//! Owns: the generated messages and services (from `octofarm/v1/octofarm.proto`, the
//! documented contract), the encoded descriptor set for server reflection, and every
//! wire <-> domain conversion ([`convert`]). Must not touch: scheduling, rendering or
//! transport setup — those belong to `octofarm-master` and `octofarm-worker`.
//!
//! Module map:
//! - [`v1`]: generated code (`job_service_{client,server}`, `worker_service_{client,server}`).
//! - [`convert`]: `TryFrom`/`From` between wire messages and `octofarm_shared` types,
//!   pixel packing, the scene content hash.
//! - [`auth`]: what a client or worker sends to be let in (token, CA), shared by both.
//! - [`log`]: the operator log that `serve` and `octofarm-worker` install (`-v`/`-q`, `RUST_LOG`).
//! - [`FILE_DESCRIPTOR_SET`]: for `tonic-reflection`.

pub mod auth;
pub mod convert;
pub mod log;

/// Generated code for package `octofarm.v1`.
#[allow(clippy::all, clippy::pedantic, missing_docs)]
pub mod v1 {
    tonic::include_proto!("octofarm.v1");
}

/// The encoded `FileDescriptorSet` of `octofarm.v1`, for gRPC server reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/octofarm_descriptor.bin"));

/// Largest chunk sent in a `SceneChunk` or `ImageChunk` stream.
pub const CHUNK_BYTES: usize = 1 << 20;

/// Largest message either side accepts: submits carry whole scenes (tens of MB).
pub const MAX_MESSAGE_BYTES: usize = 256 << 20;

pub use convert::{ConvertError, scene_hash};
