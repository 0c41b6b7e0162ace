//! Running a master: the farm, its gRPC server (with health checking and reflection), the
//! dashboard and the lease-expiry ticker, on a bound listener until a shutdown future
//! resolves (mini-redis style), and the tokio clock the scheduler runs on.
//!
//! Owns: starting and draining those parts, the credential check in front of every service
//! but health (`auth`), the codes of unreadable requests (`request_faults`), TLS, the start
//! line of the log. Must not touch: what the services do (`grpc`, `dashboard`) or the farm's
//! operations (`farm`).

use crate::auth::{Credentials, Role};
use crate::config::MasterConfig;
use crate::error::FarmError;
use crate::farm::Farm;
use crate::grpc::jobs::Jobs;
use crate::grpc::workers::Workers;
use crate::request_faults::FaultLayer;
use crate::scheduler::Clock;
use octofarm_proto::MAX_MESSAGE_BYTES;
use octofarm_proto::v1::job_service_server::JobServiceServer;
use octofarm_proto::v1::worker_service_server::WorkerServiceServer;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::server::TcpIncoming;

/// Tokio's clock (honours paused time in tests).
#[derive(Debug, Clone)]
pub struct TokioClock {
    /// The instant `now()` counts from.
    start: tokio::time::Instant,
}

impl Default for TokioClock {
    fn default() -> Self {
        TokioClock {
            start: tokio::time::Instant::now(),
        }
    }
}

impl Clock for TokioClock {
    fn now(&self) -> Duration {
        self.start.elapsed()
    }
}

/// Serve the farm on `listener` until `shutdown` resolves, then drain: long polls answer
/// Stop, watch streams end, in-flight calls finish.
pub async fn run(
    config: MasterConfig,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), FarmError> {
    run_with_clock(config, listener, shutdown, Arc::new(TokioClock::default())).await
}

/// [`run`] with a chosen clock.
pub async fn run_with_clock(
    config: MasterConfig,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
    clock: Arc<dyn Clock>,
) -> Result<(), FarmError> {
    // First, so an operator (and a script reading the first line) learns the address.
    log_start(&config, &listener, &config.credentials());
    let (stop_tx, stop_rx) = watch::channel(false);
    let lease_timeout = config.scheduler.lease_timeout;
    let (farm, to_assemble) = Farm::open(config, clock, stop_rx)?;
    for job in to_assemble {
        let farm = farm.clone();
        tokio::spawn(async move { farm.assemble(job).await });
    }
    let http = crate::dashboard::start(farm.clone()).await?;

    // Lease expiry: tick a few times per timeout, requeue, wake waiting workers.
    let ticker = {
        let farm = farm.clone();
        let period = (lease_timeout / 4).clamp(Duration::from_millis(10), Duration::from_secs(1));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            loop {
                tick.tick().await;
                farm.expire_due();
            }
        })
    };

    // Retention: remove jobs that ended longer ago than kept, checked every minute (or
    // every tenth of the keep, if shorter).
    let retention = farm.config.keep_finished.map(|keep| {
        let farm = farm.clone();
        let period = (keep / 10).clamp(Duration::from_secs(1), Duration::from_secs(60));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            loop {
                tick.tick().await;
                farm.remove_ended(keep).await;
            }
        })
    });

    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<JobServiceServer<Jobs>>().await;
    health.set_serving::<WorkerServiceServer<Workers>>().await;
    // Reflection in both versions: v1, and v1alpha for the clients that speak only it
    // (Python's grpcio-reflection, older grpcurl).
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(octofarm_proto::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection_error = |e| FarmError::Other(format!("reflection: {e}"));
    let reflection_v1 = reflection().build_v1().map_err(reflection_error)?;
    let reflection_v1alpha = reflection().build_v1alpha().map_err(reflection_error)?;

    // Every service but health checks its role's credential before anything is decoded.
    let credentials = farm.config.credentials();
    let reflection_v1 = InterceptedService::new(reflection_v1, credentials.door_for_either());
    let reflection_v1alpha =
        InterceptedService::new(reflection_v1alpha, credentials.door_for_either());
    let jobs = InterceptedService::new(
        JobServiceServer::new(Jobs(farm.clone()))
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES),
        credentials.door(Role::Client),
    );
    let workers = InterceptedService::new(
        WorkerServiceServer::new(Workers(farm.clone()))
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES),
        credentials.door(Role::Worker),
    );
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = &farm.config.tls {
        let identity = tonic::transport::Identity::from_pem(&tls.cert_pem, &tls.key_pem);
        builder =
            builder.tls_config(tonic::transport::ServerTlsConfig::new().identity(identity))?;
    }
    let rpc_layer = crate::metrics::RpcLayer(farm.rpc.clone());
    let signal = async move {
        shutdown.await;
        let _ = stop_tx.send(true);
        farm.wake_workers();
    };
    let served = builder
        .layer(rpc_layer)
        .layer(FaultLayer)
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(jobs)
        .add_service(workers)
        .serve_with_incoming_shutdown(TcpIncoming::from(listener).with_nodelay(Some(true)), signal)
        .await;
    ticker.abort();
    if let Some(r) = retention {
        r.abort();
    }
    if let Some(http) = http {
        // Its event streams end on the same shutdown signal; do not wait on a stuck client.
        if tokio::time::timeout(Duration::from_secs(5), http)
            .await
            .is_err()
        {
            // The server task is dropped with the runtime; nothing more to do here.
        }
    }
    served?;
    tracing::info!("stopped serving");
    Ok(())
}

/// The start line an operator reads first: where, how, with what limits and credentials.
fn log_start(config: &MasterConfig, listener: &TcpListener, credentials: &Credentials) {
    let at = listener
        .local_addr()
        .map_or_else(|e| format!("? ({e})"), |a| a.to_string());
    let data = config
        .data_dir
        .as_ref()
        .map_or_else(|| "memory only".to_string(), |d| d.display().to_string());
    let role = |r: Role| {
        if credentials.required(r) {
            "token required"
        } else {
            "OPEN: trusted networks only"
        }
    };
    let policy = match config.scheduler.rows_per_task {
        0 => config.scheduler.policy.to_string(),
        n => format!("rows:{n}"),
    };
    tracing::info!(
        "listening on {at} ({}), data in {data}; lease timeout {:.1} s, policy {policy}, scenes up to {} MiB, messages up to {} MiB; workers: {}, clients: {}",
        if config.tls.is_some() {
            "TLS"
        } else {
            "plain TCP"
        },
        config.scheduler.lease_timeout.as_secs_f64(),
        config.max_scene_bytes >> 20,
        MAX_MESSAGE_BYTES >> 20,
        role(Role::Worker),
        role(Role::Client),
    );
}
