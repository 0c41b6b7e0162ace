//! The one-command farm: a master on 127.0.0.1:0 and N in-process workers talking real gRPC
//! on loopback, for `octofarm render --workers N`.
//!
//! Owns: starting and stopping that private farm around one job. Must not touch: the
//! renderer (workers render) or flag parsing (`commands::farm`).

use octofarm_master::FarmError;
use octofarm_master::MasterConfig;
use octofarm_master::client;
use octofarm_proto::v1;
use octofarm_shared::RenderSettings;
use octofarm_worker::WorkerConfig;
use std::path::Path;
use tokio::sync::oneshot;

/// A private farm's options.
#[derive(Debug, Clone)]
pub struct LocalFarm {
    /// Workers to start (`render_on_local_farm`: 0 = one per core).
    pub workers: usize,
    /// Render threads per worker.
    pub threads_per_worker: usize,
    /// Scanlines per task (0 = default, 1).
    pub rows_per_task: u32,
    /// Rows each worker leases as one run ([`WorkerConfig::run_rows`]).
    pub run_rows: u32,
    /// Each worker's memory budget ([`WorkerConfig::max_memory`]).
    pub max_memory: u64,
}

/// Render `scene_path` on a private farm; returns the finished job and its PNG bytes.
pub async fn render(
    farm: &LocalFarm,
    scene_path: &Path,
    settings: &RenderSettings,
    on_progress: impl FnMut(&v1::JobProgress),
) -> Result<(v1::Job, Vec<u8>), FarmError> {
    let scene = crate::scene_upload::read(scene_path)?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(|source| FarmError::Io {
            path: "127.0.0.1:0".into(),
            source,
        })?;
    let addr = listener.local_addr().map_err(|source| FarmError::Io {
        path: "127.0.0.1:0".into(),
        source,
    })?;
    let url = format!("http://{addr}");
    let (stop_master, master_stopped) = oneshot::channel::<()>();
    let config = MasterConfig {
        data_dir: None,
        ..MasterConfig::default()
    };
    let master = tokio::spawn(octofarm_master::run(config, listener, async {
        let _ = master_stopped.await;
    }));

    let mut stops = Vec::new();
    let mut workers = Vec::new();
    for i in 0..farm.workers.max(1) {
        let (tx, rx) = oneshot::channel::<()>();
        stops.push(tx);
        let cfg = WorkerConfig {
            name: format!("local-{}", i + 1),
            threads: farm.threads_per_worker.max(1),
            run_rows: farm.run_rows,
            max_memory: farm.max_memory,
            ..WorkerConfig::new(&url)
        };
        workers.push(tokio::spawn(octofarm_worker::run(cfg, async {
            let _ = rx.await;
        })));
    }

    let result = async {
        let mut client = client::connect(&url).await?;
        let name = scene_path.display().to_string();
        let job = client::submit(&mut client, scene, &name, settings, farm.rows_per_task).await?;
        let job = client::wait(&mut client, job.job_id, on_progress).await?;
        if job.state() != v1::JobState::Finished {
            return Err(FarmError::Other(format!(
                "job {} ended {}: {}",
                job.job_id,
                client::state_name(&job),
                job.error
            )));
        }
        let png = client::fetch_image(&mut client, job.job_id).await?;
        Ok((job, png))
    }
    .await;

    for s in stops {
        let _ = s.send(());
    }
    for w in workers {
        let _ = w.await;
    }
    let _ = stop_master.send(());
    let _ = master.await;
    result
}
