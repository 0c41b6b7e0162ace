//! How a master runs: the configuration `octofarm serve` builds from its flags and
//! [`crate::server::run`] takes.
//!
//! Owns: [`MasterConfig`] and its parts (TLS identity, the dashboard's listener and token),
//! plain data with defaults. Must not touch: what the parts do (the farm, the gRPC server,
//! the dashboard read them).

use crate::scheduler::SchedulerConfig;
use octofarm_proto::{MAX_MESSAGE_BYTES, v1};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

/// How the master runs.
#[derive(Debug, Clone)]
pub struct MasterConfig {
    /// Where finished images are written as `job-<id>.png`; `None` = in memory only.
    pub data_dir: Option<PathBuf>,
    /// Scheduling policy (lease timeout, rows per task, failure limits).
    pub scheduler: SchedulerConfig,
    /// Largest scene accepted at submit, in bytes.
    pub max_scene_bytes: usize,
    /// The web dashboard and `/metrics` (`serve --http ADDR`); `None` = no HTTP server.
    pub http: Option<HttpConfig>,
    /// The token of both roles, workers and clients, unless [`MasterConfig::worker_token`]
    /// or [`MasterConfig::client_token`] gives one its own (`serve --token` /
    /// `OCTOFARM_TOKEN`); every gRPC call but health carries it as `authorization: Bearer
    /// <token>` (see `auth`); `None` = no authentication. (The dashboard may reuse it.)
    pub token: Option<String>,
    /// Certificate and key for TLS (`serve --tls-cert/--tls-key`); `None` = plain TCP.
    pub tls: Option<TlsIdentity>,
    /// How workers are asked to send pixels (`serve --results`): 8-bit LZ4 by default (the
    /// image is an 8-bit PNG either way, byte-identical).
    pub results: v1::PixelEncoding,
    /// Remove finished, cancelled and failed jobs (and their files) this long after they
    /// ended (`serve --keep-finished`); `None` = keep them until `rm`.
    pub keep_finished: Option<std::time::Duration>,
    /// The workers' own token (`serve --worker-token`): `WorkerService` wants it, and no
    /// client call takes it; `None` = [`MasterConfig::token`].
    pub worker_token: Option<String>,
    /// The clients' own token (`serve --client-token`): `JobService` and the dashboard want
    /// it, and no worker call takes it; `None` = [`MasterConfig::token`].
    pub client_token: Option<String>,
}

impl MasterConfig {
    /// The credentials of both roles, as the `auth` door checks them.
    pub fn credentials(&self) -> crate::auth::Credentials {
        crate::auth::Credentials::new(self.worker_credential(), self.client_credential())
    }

    /// What a worker must present (its own token, else the shared one).
    pub fn worker_credential(&self) -> Option<&str> {
        self.worker_token.as_deref().or(self.token.as_deref())
    }

    /// What a client must present (its own token, else the shared one).
    pub fn client_credential(&self) -> Option<&str> {
        self.client_token.as_deref().or(self.token.as_deref())
    }
}

/// The master's TLS certificate chain and private key, PEM.
#[derive(Clone)]
pub struct TlsIdentity {
    /// Certificate chain, PEM.
    pub cert_pem: Vec<u8>,
    /// Private key, PEM.
    pub key_pem: Vec<u8>,
}

impl std::fmt::Debug for TlsIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The key stays out of logs.
        write!(
            f,
            "TlsIdentity({} bytes of certificate)",
            self.cert_pem.len()
        )
    }
}

impl Default for MasterConfig {
    fn default() -> Self {
        MasterConfig {
            data_dir: Some(PathBuf::from("octofarm-data")),
            scheduler: SchedulerConfig::default(),
            max_scene_bytes: MAX_MESSAGE_BYTES - (1 << 20),
            http: None,
            token: None,
            tls: None,
            results: v1::PixelEncoding::Rgb8Lz4,
            keep_finished: None,
            worker_token: None,
            client_token: None,
        }
    }
}

/// Where the HTTP server listens.
#[derive(Debug, Clone)]
pub enum HttpListen {
    /// Bind this address when the master starts.
    Addr(SocketAddr),
    /// Serve on an already bound listener (tests bind 127.0.0.1:0 and read the port).
    Bound(Arc<std::net::TcpListener>),
}

/// The HTTP part of the master's configuration.
#[derive(Debug, Clone)]
pub struct HttpConfig {
    /// Where to listen.
    pub listen: HttpListen,
    /// When set, every HTTP route wants this token (see the `dashboard` module doc); `None` = the
    /// clients' credential (`MasterConfig::client_credential`: `serve --client-token`, else
    /// `--token`), if any.
    pub token: Option<String>,
}

impl HttpConfig {
    /// Listen on `addr`, no token.
    pub fn on(addr: SocketAddr) -> Self {
        HttpConfig {
            listen: HttpListen::Addr(addr),
            token: None,
        }
    }
}
