//! Helpers for the end-to-end tests: in-process masters and workers on 127.0.0.1 port 0,
//! the local reference render, waiting on watch streams, and the worker binary.
//! Must not sleep where an event can be awaited.
#![allow(dead_code)]

pub mod process;

use octofarm_master::MasterConfig;
pub use octofarm_master::client::{self, JobClient};
use octofarm_master::scheduler::SchedulerConfig;
use octofarm_proto::v1;
use octofarm_shared::{RenderSettings, Renderer, image_out, nff};
use octofarm_worker::WorkerConfig;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tokio_stream::StreamExt;

/// A raw WorkerService client.
pub type WorkerClient = v1::worker_service_client::WorkerServiceClient<tonic::transport::Channel>;

/// Register a hand-played worker called `name` (one thread); its id.
pub async fn register(w: &mut WorkerClient, name: &str) -> u64 {
    w.register(v1::RegisterRequest {
        name: name.into(),
        threads: 1,
        version: "test".into(),
        pid: 0,
    })
    .await
    .unwrap()
    .into_inner()
    .worker_id
}

/// A hand-played worker's result: float `pixels` for `lease_id`, 1 ms of render.
pub fn complete_request(worker: u64, lease_id: u64, pixels: Vec<f32>) -> v1::CompleteTaskRequest {
    v1::CompleteTaskRequest {
        worker_id: worker,
        lease_ids: vec![lease_id],
        pixels,
        render_us: 1000,
        ..Default::default()
    }
}

/// The tasks a LeaseTask answer leased, in row order (empty for NoTask and Stop).
pub fn leased(resp: v1::LeaseTaskResponse) -> Vec<v1::Task> {
    match resp.outcome {
        Some(v1::lease_task_response::Outcome::Run(run)) => run.tasks,
        _ => Vec::new(),
    }
}

/// Longest any single wait in a test may take before it fails.
pub const TIMEOUT: Duration = Duration::from_secs(60);

/// A scene shipped with the repository.
pub fn scene(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(rel)
}

/// Settings with an explicit size.
pub fn sized(w: u32, h: u32) -> RenderSettings {
    RenderSettings {
        width: Some(w),
        height: Some(h),
        ..RenderSettings::default()
    }
}

/// The local reference: PNG bytes of `Renderer::render_rows(0..h)`.
pub fn local_png(path: &Path, settings: &RenderSettings) -> Vec<u8> {
    let scene = nff::load(path).expect("scene loads");
    let r = Renderer::new(scene, settings).expect("renderer builds");
    let block = r.render_rows(0..r.height());
    image_out::encode_png(r.width(), r.height(), &block.pixels).expect("png encodes")
}

/// A master running in this process.
pub struct Master {
    /// Its URL.
    pub url: String,
    /// Its bound address.
    pub addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    handle: Option<JoinHandle<()>>,
}

/// A master config for tests: short leases, images in memory only.
pub fn test_config(lease_timeout: Duration) -> MasterConfig {
    MasterConfig {
        data_dir: None,
        scheduler: SchedulerConfig {
            lease_timeout,
            ..SchedulerConfig::default()
        },
        ..MasterConfig::default()
    }
}

impl Master {
    /// Start a master on 127.0.0.1:0.
    pub async fn start(config: MasterConfig) -> Master {
        Self::start_on("127.0.0.1:0".parse().unwrap(), config).await
    }

    /// Start a master on a given address (to restart one where it was).
    pub async fn start_on(addr: SocketAddr, config: MasterConfig) -> Master {
        let listener = tokio::net::TcpListener::bind(addr).await.expect("bind");
        let addr = listener.local_addr().unwrap();
        let (stop, stopped) = oneshot::channel::<()>();
        let handle = tokio::spawn(async move {
            octofarm_master::run(config, listener, async {
                let _ = stopped.await;
            })
            .await
            .expect("master runs");
        });
        Master {
            url: format!("http://{addr}"),
            addr,
            stop: Some(stop),
            handle: Some(handle),
        }
    }

    /// A client of its JobService.
    pub async fn client(&self) -> JobClient {
        client::connect(&self.url).await.expect("connect")
    }

    /// A raw client of its WorkerService, for tests that play the worker by hand.
    pub async fn worker_client(&self) -> WorkerClient {
        let channel = tonic::transport::Channel::from_shared(self.url.clone())
            .unwrap()
            .connect()
            .await
            .unwrap();
        WorkerClient::new(channel)
    }

    /// Shut it down and wait until it has stopped serving.
    pub async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(h) = self.handle.take() {
            tokio::time::timeout(TIMEOUT, h)
                .await
                .expect("master stops in time")
                .unwrap();
        }
    }
}

/// A worker running in this process.
pub struct Worker {
    stop: Option<oneshot::Sender<()>>,
    handle: JoinHandle<octofarm_worker::WorkerReport>,
}

impl Worker {
    /// Start a worker with `threads` render threads.
    pub fn start(url: &str, name: &str, threads: usize) -> Worker {
        Self::start_with(url, name, threads, Default::default())
    }

    /// Start a worker that sends `access` (token, CA).
    pub fn start_with(
        url: &str,
        name: &str,
        threads: usize,
        access: octofarm_proto::auth::Access,
    ) -> Worker {
        Self::start_config(WorkerConfig {
            access,
            ..Self::config(url, name, threads)
        })
    }

    /// A test worker's configuration (short backoff).
    pub fn config(url: &str, name: &str, threads: usize) -> WorkerConfig {
        WorkerConfig {
            name: name.to_string(),
            threads,
            min_backoff: Duration::from_millis(50),
            max_backoff: Duration::from_millis(500),
            ..WorkerConfig::new(url)
        }
    }

    /// Start a worker with `config`.
    pub fn start_config(config: WorkerConfig) -> Worker {
        let (stop, stopped) = oneshot::channel::<()>();
        let handle = tokio::spawn(async move {
            octofarm_worker::run(config, async {
                let _ = stopped.await;
            })
            .await
            .expect("worker runs")
        });
        Worker {
            stop: Some(stop),
            handle,
        }
    }

    /// Ask it to stop and wait for its report.
    pub async fn stop(mut self) -> octofarm_worker::WorkerReport {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        tokio::time::timeout(TIMEOUT, self.handle)
            .await
            .expect("worker stops in time")
            .unwrap()
    }
}

/// Submit a scene file; returns the job id.
pub async fn submit(client: &mut JobClient, path: &Path, settings: &RenderSettings) -> u64 {
    let bytes = std::fs::read(path).unwrap();
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    client::submit(client, bytes, &name, settings, 0)
        .await
        .expect("submit")
        .job_id
}

/// Follow the job's watch stream until `pred` holds (or the job ends); returns that job.
pub async fn wait_for(
    client: &mut JobClient,
    job_id: u64,
    pred: impl Fn(&v1::Job) -> bool,
) -> v1::Job {
    let watch = async {
        let mut stream = client
            .watch_job(v1::WatchJobRequest {
                job_id,
                include_pixels: false,
            })
            .await
            .expect("watch")
            .into_inner();
        let mut last = None;
        while let Some(msg) = stream.next().await {
            let job = msg.expect("watch message").job.expect("job in message");
            if pred(&job) || job.state().is_final() {
                return job;
            }
            last = Some(job);
        }
        panic!("watch stream ended early; last: {last:?}");
    };
    tokio::time::timeout(TIMEOUT, watch)
        .await
        .expect("the awaited event came in time")
}

/// Wait until the job is in a final state.
pub async fn wait_final(client: &mut JobClient, job_id: u64) -> v1::Job {
    wait_for(client, job_id, |j| j.state().is_final()).await
}

/// Poll `GetJob` until `pred` holds, for state that no watch event announces.
pub async fn poll_until(
    client: &mut JobClient,
    job_id: u64,
    pred: impl Fn(&v1::Job) -> bool,
) -> v1::Job {
    let poll = async {
        loop {
            let job = client
                .get_job(v1::GetJobRequest { job_id })
                .await
                .expect("get job")
                .into_inner();
            if pred(&job) {
                return job;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    };
    tokio::time::timeout(TIMEOUT, poll)
        .await
        .expect("state reached in time")
}

/// The finished job's PNG.
pub async fn fetch(client: &mut JobClient, job_id: u64) -> Vec<u8> {
    client::fetch_image(client, job_id)
        .await
        .expect("fetch image")
}

/// One job on a fresh in-process master with `workers` one-thread workers: the job once
/// final (asserted Finished) and its PNG; everything is stopped before returning.
pub async fn farm_job(
    path: &Path,
    settings: &RenderSettings,
    workers: usize,
) -> (v1::Job, Vec<u8>) {
    farm_job_runs(path, settings, workers, octofarm_worker::DEFAULT_RUN_ROWS).await
}

/// [`farm_job`] with workers leasing runs of up to `run_rows` rows (1 = one task a call).
pub async fn farm_job_runs(
    path: &Path,
    settings: &RenderSettings,
    workers: usize,
    run_rows: u32,
) -> (v1::Job, Vec<u8>) {
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let ws: Vec<Worker> = (0..workers)
        .map(|i| {
            Worker::start_config(WorkerConfig {
                run_rows,
                ..Worker::config(&master.url, &format!("w{i}"), 1)
            })
        })
        .collect();
    let mut client = master.client().await;
    let job = submit(&mut client, path, settings).await;
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished, "{done:?}");
    let png = fetch(&mut client, job).await;
    for w in ws {
        w.stop().await;
    }
    master.stop().await;
    (done, png)
}

/// The `octofarm-worker` binary built by the same `cargo test` run.
pub fn worker_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe.parent().and_then(Path::parent).expect("target dir");
    let bin = dir.join(format!("octofarm-worker{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: build it with `cargo test --workspace` (worker/tests makes cargo build it) or `cargo build -p octofarm-worker`",
        bin.display()
    );
    bin
}

/// Rows each worker contributed, by name.
pub fn rows_by_name(job: &v1::Job) -> Vec<(String, u32)> {
    job.summary
        .as_ref()
        .map(|s| s.workers.iter().map(|w| (w.name.clone(), w.rows)).collect())
        .unwrap_or_default()
}
