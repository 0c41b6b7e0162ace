//! # octofarm-worker: a render worker of the farm
//!
//! Pulls scanline tasks from a master (`octofarm.v1.WorkerService`), renders them with the
//! renderer of `octofarm-shared`, and hands the pixels back. [`run`] is the whole worker, so
//! the `octofarm` CLI can run workers in-process; the binary only parses flags.
//!
//! The loop (one *session* per registration):
//! 1. connect and register, with exponential backoff while the master is away;
//! 2. lease a task (long poll); fetch the scene by hash unless cached; build the renderer
//!    once per (scene, settings) and keep it;
//! 3. render the rows on the worker's own rayon pool while, at the same time, handing in the
//!    previous task's result and leasing the next one (so the wire costs no render time);
//! 4. heartbeat every held lease meanwhile; drop leases the master revokes;
//! 5. on a lost master (or "unknown worker" after its restart) go back to 1;
//! 6. on shutdown: finish the task in hand, hand it in, return prefetched leases, exit.
//!
//! Owns: that loop, the scene/renderer caches. Must not touch: scheduling (the master
//! decides) or rendering internals.

use octofarm_proto::convert::{counters_to_wire, pixels_to_wire};
use octofarm_proto::v1::worker_service_client::WorkerServiceClient;
use octofarm_proto::v1::{self, lease_task_response::Outcome};
use octofarm_proto::{MAX_MESSAGE_BYTES, scene_hash};
use octofarm_shared::{RenderSettings, Renderer, nff};
use std::collections::{HashSet, VecDeque};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::watch;
use tonic::transport::Channel;

/// How long a LeaseTask long poll may be held by the master.
const LEASE_WAIT: Duration = Duration::from_secs(2);
/// Renderers kept (scene + settings); building one is the expensive part.
const RENDERER_CACHE: usize = 2;

/// The worker's one error enum.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// Configuration that cannot work (e.g. a bad URL).
    #[error("{0}")]
    Config(String),
    /// Building the render thread pool failed.
    #[error("thread pool: {0}")]
    Pool(#[from] rayon::ThreadPoolBuildError),
    /// A call to the master failed.
    #[error("master: {}", .0.message())]
    Rpc(#[from] tonic::Status),
    /// Connecting to the master failed.
    #[error("cannot connect to the master: {0}")]
    Connect(#[from] tonic::transport::Error),
    /// The task cannot be rendered (bad scene, size mismatch...).
    #[error("{0}")]
    Task(String),
}

/// How a worker runs.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// The master's URL, e.g. `http://127.0.0.1:50051`.
    pub master: String,
    /// Render threads (0 = every core).
    pub threads: usize,
    /// Name shown in job summaries.
    pub name: String,
    /// First reconnect delay; doubles up to `max_backoff`.
    pub min_backoff: Duration,
    /// Longest reconnect delay.
    pub max_backoff: Duration,
}

impl WorkerConfig {
    /// Defaults for a master URL: all cores, the host name, 100 ms..2 s backoff.
    pub fn new(master: &str) -> Self {
        WorkerConfig {
            master: master.to_string(),
            threads: 0,
            name: default_name(),
            min_backoff: Duration::from_millis(100),
            max_backoff: Duration::from_secs(2),
        }
    }
}

/// The host name, or `worker-<pid>`.
pub fn default_name() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .or_else(|| std::fs::read_to_string("/etc/hostname").ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| format!("worker-{}", std::process::id()))
}

/// What a worker did, returned when it stops.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WorkerReport {
    /// Tasks the master accepted.
    pub tasks_accepted: u64,
    /// Rows in those tasks.
    pub rows: u64,
    /// Sessions (registrations) it went through.
    pub sessions: u64,
}

/// Run a worker until `shutdown` resolves.
pub async fn run(
    config: WorkerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<WorkerReport, WorkerError> {
    let threads = if config.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        config.threads
    };
    let pool = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("octofarm-render-{i}"))
            .build()?,
    );
    let endpoint = Channel::from_shared(config.master.clone())
        .map_err(|e| WorkerError::Config(format!("bad master URL {:?}: {e}", config.master)))?
        .connect_timeout(Duration::from_secs(2))
        .tcp_nodelay(true);
    let (stop_tx, stop) = watch::channel(false);
    tokio::spawn(async move {
        shutdown.await;
        let _ = stop_tx.send(true);
    });

    let mut worker = Worker {
        name: config.name.clone(),
        threads,
        pool,
        stop,
        cache: Cache::default(),
        report: WorkerReport::default(),
    };
    let mut backoff = config.min_backoff;
    while !worker.stopping() {
        let channel = tokio::select! {
            c = endpoint.connect() => c,
            _ = worker.stop.wait_for(|s| *s) => break,
        };
        let ended = match channel {
            Ok(channel) => {
                let client = WorkerServiceClient::new(channel)
                    .max_decoding_message_size(MAX_MESSAGE_BYTES)
                    .max_encoding_message_size(MAX_MESSAGE_BYTES);
                worker.report.sessions += 1;
                worker.session(client).await
            }
            Err(e) => Err(WorkerError::Connect(e)),
        };
        match ended {
            Ok(()) => backoff = config.min_backoff,
            Err(WorkerError::Rpc(s)) if s.code() == tonic::Code::NotFound => {
                // The master forgot us (restarted): register again at once.
                backoff = config.min_backoff;
                continue;
            }
            Err(_) => {}
        }
        if worker.stopping() {
            break;
        }
        tokio::select! {
            _ = tokio::time::sleep(backoff) => {}
            _ = worker.stop.wait_for(|s| *s) => break,
        }
        backoff = (backoff * 2).min(config.max_backoff);
    }
    Ok(worker.report)
}

/// Scenes and renderers kept across tasks and sessions.
#[derive(Default)]
struct Cache {
    /// (scene hash, settings as JSON) -> renderer, most recent last.
    renderers: VecDeque<(String, String, Arc<Renderer>)>,
}

struct Worker {
    name: String,
    threads: usize,
    pool: Arc<rayon::ThreadPool>,
    stop: watch::Receiver<bool>,
    cache: Cache,
    report: WorkerReport,
}

/// A rendered task waiting to be handed in.
struct Done {
    lease_id: u64,
    rows: u64,
    request: v1::CompleteTaskRequest,
}

type Client = WorkerServiceClient<Channel>;

impl Worker {
    fn stopping(&self) -> bool {
        *self.stop.borrow()
    }

    /// One registration's worth of work. `Ok` = stopped cleanly (shutdown or master Stop).
    async fn session(&mut self, mut client: Client) -> Result<(), WorkerError> {
        let reg = client
            .register(v1::RegisterRequest {
                name: self.name.clone(),
                threads: self.threads as u32,
                version: env!("CARGO_PKG_VERSION").to_string(),
            })
            .await?
            .into_inner();
        let id = reg.worker_id;
        let held: Arc<Mutex<HashSet<u64>>> = Arc::default();
        let revoked: Arc<Mutex<HashSet<u64>>> = Arc::default();
        let beat = tokio::spawn(heartbeats(
            client.clone(),
            id,
            Duration::from_millis(reg.heartbeat_interval_ms.max(10)),
            held.clone(),
            revoked.clone(),
        ));
        let _beat = AbortOnDrop(beat);

        let mut next: Option<v1::Task> = None;
        let mut pending: Option<Done> = None;
        loop {
            if self.stopping() {
                if let Some(t) = next.take() {
                    release(
                        &mut client,
                        id,
                        t.lease_id,
                        v1::ReleaseReason::Returned,
                        "worker stopping",
                    )
                    .await?;
                }
                self.hand_in(&mut client, pending.take(), &held).await?;
                return Ok(());
            }
            let task = match next.take() {
                Some(t) => t,
                None => {
                    self.hand_in(&mut client, pending.take(), &held).await?;
                    let leased = tokio::select! {
                        r = lease(&mut client, id, LEASE_WAIT) => r?,
                        _ = self.stop.wait_for(|s| *s) => continue,
                    };
                    match leased {
                        Some(Outcome::Task(t)) => t,
                        Some(Outcome::NoTask(n)) => {
                            let wait = Duration::from_millis(u64::from(n.retry_after_ms));
                            tokio::select! {
                                _ = tokio::time::sleep(wait) => {}
                                _ = self.stop.wait_for(|s| *s) => {}
                            }
                            continue;
                        }
                        Some(Outcome::Stop(_)) | None => {
                            return Err(WorkerError::Task("master stopping".into()));
                        }
                    }
                }
            };
            held.lock()
                .unwrap_or_else(|p| p.into_inner())
                .insert(task.lease_id);

            let renderer = match self.renderer(&mut client, &task).await {
                Ok(r) => r,
                Err(WorkerError::Task(msg)) => {
                    held.lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .remove(&task.lease_id);
                    release(
                        &mut client,
                        id,
                        task.lease_id,
                        v1::ReleaseReason::Failed,
                        &msg,
                    )
                    .await?;
                    continue;
                }
                Err(e) => return Err(e),
            };

            // Render this task while handing in the previous one and leasing the next.
            let pool = self.pool.clone();
            let (y0, y1) = (task.y0, task.y1);
            let render = tokio::task::spawn_blocking(move || {
                let started = Instant::now();
                let block = pool.install(|| renderer.render_rows(y0..y1));
                (block, started.elapsed())
            });
            let previous = pending.take();
            let stopping = self.stopping();
            let mut c2 = client.clone();
            let mut c3 = client.clone();
            let held2 = held.clone();
            let report = &mut self.report;
            let hand_in = async move { hand_in(&mut c2, previous, &held2, report).await };
            let prefetch = async move {
                if stopping {
                    Ok(None)
                } else {
                    lease(&mut c3, id, Duration::ZERO).await
                }
            };
            let (rendered, handed, prefetched) = tokio::join!(render, hand_in, prefetch);
            let (block, took) =
                rendered.map_err(|e| WorkerError::Task(format!("render panicked: {e}")))?;
            handed?;
            match prefetched? {
                Some(Outcome::Task(t)) => next = Some(t),
                Some(Outcome::Stop(_)) => {
                    // Finish what we hold, then re-register later.
                }
                _ => {}
            }
            let was_revoked = revoked
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .remove(&task.lease_id);
            if was_revoked {
                held.lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .remove(&task.lease_id);
                continue;
            }
            pending = Some(Done {
                lease_id: task.lease_id,
                rows: u64::from(y1.saturating_sub(y0)),
                request: v1::CompleteTaskRequest {
                    worker_id: id,
                    lease_id: task.lease_id,
                    pixels: pixels_to_wire(&block.pixels),
                    counters: counters_to_wire(&block.counters),
                    render_ms: took.as_millis() as u64,
                },
            });
        }
    }

    async fn hand_in(
        &mut self,
        client: &mut Client,
        done: Option<Done>,
        held: &Arc<Mutex<HashSet<u64>>>,
    ) -> Result<(), WorkerError> {
        hand_in(client, done, held, &mut self.report).await
    }

    /// The renderer for a task's scene and settings: cached, else fetched and built.
    async fn renderer(
        &mut self,
        client: &mut Client,
        task: &v1::Task,
    ) -> Result<Arc<Renderer>, WorkerError> {
        let wire = task.settings.clone().unwrap_or_default();
        let settings =
            RenderSettings::try_from(&wire).map_err(|e| WorkerError::Task(e.to_string()))?;
        let key = serde_json::to_string(&settings).map_err(|e| WorkerError::Task(e.to_string()))?;
        let found = self
            .cache
            .renderers
            .iter()
            .position(|(h, k, _)| *h == task.scene_hash && *k == key);
        if let Some(i) = found {
            let entry = self.cache.renderers.remove(i).expect("index from position");
            let r = entry.2.clone();
            self.cache.renderers.push_back(entry);
            return Ok(r);
        }
        let bytes = fetch_scene(client, &task.scene_hash).await?;
        if scene_hash(&bytes) != task.scene_hash {
            return Err(WorkerError::Task(format!(
                "scene {} arrived corrupted",
                task.scene_hash
            )));
        }
        let name = task.scene_name.clone();
        let pool = self.pool.clone();
        let renderer = tokio::task::spawn_blocking(move || {
            let scene =
                nff::parse_bytes(&bytes, &name).map_err(|e| WorkerError::Task(e.to_string()))?;
            pool.install(|| Renderer::new(scene, &settings))
                .map_err(|e| WorkerError::Task(e.to_string()))
        })
        .await
        .map_err(|e| WorkerError::Task(format!("build panicked: {e}")))??;
        if (renderer.width(), renderer.height()) != (task.width, task.height) {
            return Err(WorkerError::Task(format!(
                "renderer size {}x{} differs from the job's {}x{}",
                renderer.width(),
                renderer.height(),
                task.width,
                task.height
            )));
        }
        let renderer = Arc::new(renderer);
        self.cache
            .renderers
            .push_back((task.scene_hash.clone(), key, renderer.clone()));
        while self.cache.renderers.len() > RENDERER_CACHE {
            self.cache.renderers.pop_front();
        }
        Ok(renderer)
    }
}

/// Hand in a finished task (if any) and forget its lease.
async fn hand_in(
    client: &mut Client,
    done: Option<Done>,
    held: &Arc<Mutex<HashSet<u64>>>,
    report: &mut WorkerReport,
) -> Result<(), WorkerError> {
    let Some(done) = done else { return Ok(()) };
    let result = client.complete_task(done.request).await;
    held.lock()
        .unwrap_or_else(|p| p.into_inner())
        .remove(&done.lease_id);
    if result?.into_inner().accepted {
        report.tasks_accepted += 1;
        report.rows += done.rows;
    }
    Ok(())
}

async fn lease(
    client: &mut Client,
    id: u64,
    wait: Duration,
) -> Result<Option<Outcome>, WorkerError> {
    let resp = client
        .lease_task(v1::LeaseTaskRequest {
            worker_id: id,
            wait_ms: wait.as_millis() as u32,
        })
        .await?;
    Ok(resp.into_inner().outcome)
}

async fn release(
    client: &mut Client,
    id: u64,
    lease_id: u64,
    reason: v1::ReleaseReason,
    message: &str,
) -> Result<(), WorkerError> {
    client
        .release_task(v1::ReleaseTaskRequest {
            worker_id: id,
            lease_id,
            reason: reason.into(),
            message: message.to_string(),
        })
        .await?;
    Ok(())
}

async fn fetch_scene(client: &mut Client, hash: &str) -> Result<Vec<u8>, WorkerError> {
    let mut stream = client
        .fetch_scene(v1::FetchSceneRequest {
            scene_hash: hash.to_string(),
        })
        .await?
        .into_inner();
    let mut bytes = Vec::new();
    while let Some(chunk) = stream.message().await? {
        bytes.reserve(chunk.total_size as usize);
        bytes.extend_from_slice(&chunk.data);
    }
    Ok(bytes)
}

/// Extend held leases every `every`; note the revoked ones. Ends when the master is gone
/// (the main loop notices on its own next call).
async fn heartbeats(
    mut client: Client,
    id: u64,
    every: Duration,
    held: Arc<Mutex<HashSet<u64>>>,
    revoked: Arc<Mutex<HashSet<u64>>>,
) {
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let lease_ids: Vec<u64> = held
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
            .copied()
            .collect();
        if lease_ids.is_empty() {
            continue;
        }
        match client
            .heartbeat(v1::HeartbeatRequest {
                worker_id: id,
                lease_ids,
            })
            .await
        {
            Ok(resp) => revoked
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .extend(resp.into_inner().revoked),
            Err(_) => return,
        }
    }
}

/// Aborts a background task when the session ends, however it ends.
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}
