//! `octofarm health`: ask a master's `grpc.health.v1.Health` service whether it serves;
//! exit 0 if SERVING, 1 otherwise. Made for container health checks (a `FROM scratch` image
//! has no shell or curl to run), usable by anyone.
//!
//! Owns: that one call, bounded by `--timeout`. Must not touch: the farm commands
//! (`commands::farm`) or the service.

use octofarm_master::FarmError;
use octofarm_master::client::DEFAULT_MASTER;
use std::time::Duration;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;

/// Arguments of `octofarm health`.
#[derive(clap::Args, Debug)]
pub struct HealthArgs {
    /// The master's URL.
    #[arg(long, env = "OCTOFARM_MASTER", default_value = DEFAULT_MASTER, value_name = "URL")]
    pub master: String,
    /// The gRPC service to ask about ("" = the whole server; e.g. octofarm.v1.JobService).
    #[arg(long, default_value = "", value_name = "NAME")]
    pub service: String,
    /// Give up (exit 1) after this many seconds, connecting included.
    #[arg(long, default_value_t = 3.0, value_name = "SECS")]
    pub timeout: f64,
    /// PEM of the CA that signed the master's TLS certificate (for an https:// master).
    /// Health needs no token.
    #[arg(long, env = "OCTOFARM_CA", value_name = "FILE")]
    pub ca: Option<std::path::PathBuf>,
}

/// Check once; Ok if the master answers SERVING within the timeout.
pub fn run(a: &HealthArgs) -> Result<(), FarmError> {
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        return Err(FarmError::InvalidSettings(
            "--timeout must be a positive number of seconds".into(),
        ));
    }
    let limit = Duration::from_secs_f64(a.timeout);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| FarmError::Other(format!("tokio runtime: {e}")))?;
    let status = rt.block_on(async {
        tokio::time::timeout(limit, check(&a.master, &a.service, a.ca.clone()))
            .await
            .map_err(|_| {
                FarmError::Other(format!("no health answer from {} in {limit:?}", a.master))
            })?
    })?;
    if status != ServingStatus::Serving {
        return Err(FarmError::Other(format!(
            "{} reports {}",
            a.master,
            status.as_str_name()
        )));
    }
    println!("{}: SERVING", a.master);
    Ok(())
}

async fn check(
    url: &str,
    service: &str,
    ca: Option<std::path::PathBuf>,
) -> Result<ServingStatus, FarmError> {
    let access = octofarm_proto::auth::Access { token: None, ca };
    let channel = access
        .endpoint(url)
        .map_err(FarmError::Other)?
        .connect()
        .await
        .map_err(|e| FarmError::Other(format!("cannot reach the master at {url}: {e}")))?;
    let resp = HealthClient::new(channel)
        .check(HealthCheckRequest {
            service: service.to_string(),
        })
        .await?
        .into_inner();
    Ok(resp.status())
}
