//! # octofarm-master: the farm's master service
//!
//! A processor farm after the thesis (ch. IV): the master cuts each job into scanline
//! tasks, workers pull them over gRPC (`octofarm.v1`), the master assembles the image.
//! The master never renders. The `octofarm` binary (crate `octofarm-cli`) serves, submits
//! and watches through this library.
//!
//! Module map:
//!
//! | module | owns |
//! |---|---|
//! | [`farm_scheduler`] | jobs, tasks, leases, expiry, summaries: synchronous, injected clock |
//! | [`farm_service`] | gRPC services, health, reflection, [`farm_service::run`] on a bound listener |
//! | [`farm_convert`] | scheduler snapshots -> wire messages |
//! | [`farm_client`] | client calls and the job summary text |
//! | [`auth`] | the token every RPC but health must carry (`serve --token`) |
//! | [`limits`] | what the master accepts from a peer: sizes, names, finite pixels |
//! | [`store`] | the durable store of `--data-dir`: per-job append-only logs with CRC32 records |
//! | [`farm_error`] | the crate's one error enum and its gRPC `Status` mapping |
//! | [`http`] | the web dashboard (live job pages, farm, job list), `/metrics`, on `serve --http` |
//!
//! Must not touch: the renderer's internals (`octofarm-shared`), the worker's loop
//! (`octofarm-worker`).

pub mod auth;
pub mod farm_client;
pub mod farm_convert;
pub mod farm_error;
pub mod farm_scheduler;
pub mod farm_service;
pub mod http;
pub mod limits;
pub mod store;

pub use farm_error::FarmError;
pub use farm_service::{MasterConfig, TlsIdentity, run};
