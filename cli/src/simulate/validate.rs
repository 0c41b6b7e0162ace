//! Real farm runs to check the simulator against: a master on 127.0.0.1:0 and N in-process
//! workers (one render thread each) over real gRPC, under a chosen policy.
//!
//! Owns: that run and turning its task records into row costs. Must not touch: the
//! service or worker code (it starts them as `local_farm` does, with its own policy).

use super::RowCosts;
use octofarm_master::FarmError;
use octofarm_master::MasterConfig;
use octofarm_master::client;
use octofarm_master::job::TaskPolicy;
use octofarm_master::scheduler::SchedulerConfig;
use octofarm_proto::v1;
use octofarm_shared::RenderSettings;
use octofarm_worker::WorkerConfig;
use std::path::Path;
use tokio::sync::oneshot;

/// Render `scene` on a private farm of `workers` one-thread workers under `policy`;
/// returns the finished job (its summary holds every task's timing).
pub async fn farm_run(
    scene: &Path,
    settings: &RenderSettings,
    workers: usize,
    policy: TaskPolicy,
) -> Result<v1::Job, FarmError> {
    let bytes = std::fs::read(scene).map_err(|source| FarmError::Io {
        path: scene.to_path_buf(),
        source,
    })?;
    let io = |source| FarmError::Io {
        path: "127.0.0.1:0".into(),
        source,
    };
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(io)?;
    let url = format!("http://{}", listener.local_addr().map_err(io)?);
    let (stop_master, master_stopped) = oneshot::channel::<()>();
    let config = MasterConfig {
        data_dir: None,
        scheduler: SchedulerConfig {
            policy,
            ..SchedulerConfig::default()
        },
        ..MasterConfig::default()
    };
    let master = tokio::spawn(octofarm_master::run(config, listener, async {
        let _ = master_stopped.await;
    }));
    let mut stops = Vec::new();
    let mut handles = Vec::new();
    for i in 0..workers.max(1) {
        let (tx, rx) = oneshot::channel::<()>();
        stops.push(tx);
        let cfg = WorkerConfig {
            name: format!("sim-check-{}", i + 1),
            threads: 1,
            ..WorkerConfig::new(&url)
        };
        handles.push(tokio::spawn(octofarm_worker::run(cfg, async {
            let _ = rx.await;
        })));
    }
    let result = async {
        let mut client = client::connect(&url).await?;
        let name = scene.display().to_string();
        let job = client::submit(&mut client, bytes, &name, settings, 0).await?;
        client::wait(&mut client, job.job_id, |_| {}).await
    }
    .await;
    for s in stops {
        let _ = s.send(());
    }
    for h in handles {
        let _ = h.await;
    }
    let _ = stop_master.send(());
    let _ = master.await;
    result
}

/// Row costs from a finished job's task records (each task's render time spread over its
/// pixels). Fails if the job has no records.
pub fn costs_from_job(job: &v1::Job) -> Result<RowCosts, String> {
    let s = job.summary.as_ref().ok_or("the job has no summary")?;
    if s.tasks.is_empty() {
        return Err("the job has no task records".into());
    }
    let (w, h) = (job.width, job.height);
    let mut rows = vec![0.0; h as usize];
    for t in &s.tasks {
        let x1 = if t.x1 == 0 { w } else { t.x1 };
        let px = f64::from(t.y1 - t.y0) * f64::from(x1 - t.x0);
        let per_px = t.render_us as f64 * 1e-6 / px.max(1.0);
        for y in t.y0..t.y1 {
            rows[y as usize] += per_px * f64::from(x1 - t.x0);
        }
    }
    Ok(RowCosts {
        scene: job.scene_name.clone(),
        width: w,
        height: h,
        rows,
        lz4_bytes: None,
    })
}

/// Mean of the task records' transfer times, in seconds.
pub fn mean_transfer(job: &v1::Job) -> f64 {
    let tasks = job.summary.as_ref().map(|s| &s.tasks[..]).unwrap_or(&[]);
    let sum: u64 = tasks.iter().map(|t| t.transfer_us).sum();
    sum as f64 * 1e-6 / tasks.len().max(1) as f64
}
