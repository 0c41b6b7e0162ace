//! # octofarm-master: the farm's master service
//!
//! A processor farm after the thesis (ch. IV): the master cuts each job into scanline
//! tasks, workers pull them over gRPC (`octofarm.v1`), the master assembles the image.
//! The master never renders. The `octofarm` binary (crate `octofarm-cli`) serves, submits
//! and watches through this library.
//!
//! Module map (each module uses only those above it, except `server`, which starts them all):
//!
//! | module | owns |
//! |---|---|
//! | [`error`] | the crate's one error enum |
//! | [`job`] | job, worker and lease ids, job states, submissions, task policies, job and worker views |
//! | [`limits`] | what the master accepts from a peer: sizes, names, finite pixels |
//! | [`pixels`] | pixels as the master keeps them: 8-bit for the PNG, floats only for a float output; the PNG bytes |
//! | [`store`] | the durable store of `--data-dir`: per-job append-only logs with CRC32 records |
//! | [`scheduler`] | tasks, leases, runs, cutting, expiry, summaries: synchronous, injected clock |
//! | [`metrics`] | gRPC call latencies and the Prometheus text of `/metrics` |
//! | [`config`] | [`MasterConfig`]: how a master runs |
//! | `farm` | the scheduler behind one lock, the store, change events: submit, lease, complete, cancel, assemble, durable before acknowledged |
//! | [`grpc`] | `JobService` and `WorkerService` adapters, wire conversions, the `FarmError` <-> `Status` mapping |
//! | [`auth`] | who may call what: the worker and client credentials every RPC but health must carry |
//! | [`request_faults`] | the codes of requests that cannot be read (too large, undecodable) |
//! | [`dashboard`] | the web dashboard (live job pages, farm, job list) and `/metrics`, on `serve --http` |
//! | [`server`] | [`run`]: the farm, gRPC, dashboard and lease-expiry ticker on a bound listener |
//! | [`client`] | client calls and the job summary text |
//!
//! Must not touch: the renderer's internals (`octofarm-shared`), the worker's loop
//! (`octofarm-worker`).

pub mod auth;
pub mod client;
pub mod config;
pub mod dashboard;
pub mod error;
mod farm;
pub mod grpc;
pub mod job;
pub mod limits;
pub mod metrics;
pub mod pixels;
pub mod request_faults;
pub mod scheduler;
pub mod server;
pub mod store;

pub use config::{HttpConfig, HttpListen, MasterConfig, TlsIdentity};
pub use error::FarmError;
pub use server::{run, run_with_clock};
