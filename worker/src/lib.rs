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
//! 3. three stages joined by channels: a leaser keeps up to `PREFETCH` leased tasks queued,
//!    the renderer renders them on the worker's own rayon pool, a completer hands results
//!    in — so no round trip to the master ever waits in front of a render;
//! 4. heartbeat every held lease meanwhile; drop leases the master revokes;
//! 5. on a lost master (or "unknown worker" after its restart) go back to 1, logging each
//!    retry; on UNAUTHENTICATED or PERMISSION_DENIED stop ([`WorkerError::Refused`]: a
//!    retry would be refused again), and the binary exits with its [`exit`] status;
//! 6. on shutdown: finish the task in hand, hand it in, return queued leases, exit.
//!
//! Owns: that loop, the scene/renderer caches. Must not touch: scheduling (the master
//! decides) or rendering internals.

pub mod memory;
pub mod runs;

use octofarm_proto::convert::{counters_to_wire, encode_pixels};
use octofarm_proto::v1::worker_service_client::WorkerServiceClient;
use octofarm_proto::v1::{self, lease_task_response::Outcome};
use octofarm_proto::{MAX_MESSAGE_BYTES, scene_hash};
use octofarm_shared::{RenderSettings, Renderer, nff};
use runs::RunSizer;
use std::collections::{HashSet, VecDeque};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{Notify, mpsc, watch};
use tonic::transport::Channel;

/// Leased tasks queued ahead of the one being rendered (hides the lease round trip).
const PREFETCH: usize = 2;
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
    /// The master refused this worker's credential: UNAUTHENTICATED (no token or a wrong
    /// one) or PERMISSION_DENIED (a client's token). Retrying cannot help, so the worker
    /// stops.
    #[error("the master refused this worker ({code:?}): {message}")]
    Refused {
        /// Unauthenticated or PermissionDenied.
        code: tonic::Code,
        /// The master's explanation.
        message: String,
    },
    /// The task cannot be rendered (bad scene, size mismatch...).
    #[error("{0}")]
    Task(String),
}

/// `octofarm-worker`'s exit status: 0 when stopped by a signal, else one per cause, so a
/// supervisor can tell a worker that must be reconfigured from one that may be restarted.
pub mod exit {
    /// Anything else that stopped the worker (the thread pool or runtime failed).
    pub const FAILURE: u8 = 1;
    /// A bad command line (clap's own code).
    pub const USAGE: u8 = 2;
    /// A configuration that cannot work: a malformed `--master` URL (none of http:// or
    /// https://), an https:// master without `--ca`, an unreadable `--ca` or `--token-file`.
    pub const CONFIG: u8 = 3;
    /// The master answered UNAUTHENTICATED: no token, or not one it knows.
    pub const UNAUTHENTICATED: u8 = 4;
    /// The master answered PERMISSION_DENIED: a token, but not a worker's (a client's).
    pub const PERMISSION_DENIED: u8 = 5;
}

impl WorkerError {
    /// The process exit status for this error ([`exit`]).
    pub fn exit_code(&self) -> u8 {
        match self {
            WorkerError::Config(_) => exit::CONFIG,
            WorkerError::Refused {
                code: tonic::Code::PermissionDenied,
                ..
            } => exit::PERMISSION_DENIED,
            WorkerError::Refused { .. } => exit::UNAUTHENTICATED,
            _ => exit::FAILURE,
        }
    }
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
    /// The master's token and the CA to trust (`--token`, `--ca`); default: none, plain TCP.
    pub access: octofarm_proto::auth::Access,
    /// Lease runs of up to this many rows (consecutive one-row tasks rendered as one band
    /// and handed in together, see `LeaseTaskRequest.max_rows`), cut to what renders in
    /// [`runs::RUN_TARGET`]; 1 = one task at a time.
    pub run_rows: u32,
    /// Refuse a scene whose accelerators may take more bytes than this to build
    /// (`--max-memory`; default [`memory::default_max_memory`]): its task is released as
    /// failed, naming both figures, and the worker takes other work.
    pub max_memory: u64,
}

/// Default [`WorkerConfig::run_rows`]: rows rendered together share caches (balls-4, one
/// thread: 8 single rows +3.2 % time against one 8-row band, 4-row bands +0.5 %), and a
/// run costs one round trip instead of eight. The master shortens runs near a job's end,
/// the worker when rows are expensive ([`runs::run_length`]).
pub const DEFAULT_RUN_ROWS: u32 = 8;

impl WorkerConfig {
    /// Defaults for a master URL: all cores, the host name, 100 ms..2 s backoff.
    pub fn new(master: &str) -> Self {
        WorkerConfig {
            master: master.to_string(),
            threads: 0,
            name: default_name(),
            min_backoff: Duration::from_millis(100),
            max_backoff: Duration::from_secs(2),
            access: octofarm_proto::auth::Access::default(),
            run_rows: DEFAULT_RUN_ROWS,
            max_memory: memory::default_max_memory(),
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
            // A panicking render drops its result channel (reported as a failed task)
            // instead of aborting the process.
            .panic_handler(|_| {})
            .build()?,
    );
    let bearer = config.access.bearer().map_err(WorkerError::Config)?;
    let endpoint = config
        .access
        .endpoint(&config.master)
        .map_err(WorkerError::Config)?
        .connect_timeout(Duration::from_secs(2))
        .tcp_nodelay(true)
        // A master cut off the network is noticed within seconds (HTTP/2 pings),
        // not after the kernel's TCP retransmissions give up.
        .http2_keep_alive_interval(Duration::from_secs(2))
        .keep_alive_timeout(Duration::from_secs(3))
        .keep_alive_while_idle(true);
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
        report: Arc::default(),
        runs: Arc::new(RunSizer::new(config.run_rows)),
        max_memory: config.max_memory,
    };
    let mut backoff = config.min_backoff;
    // Failed attempts in a row (connect, or a session that ended in an error).
    let mut retries = 0u64;
    tracing::info!(
        "worker {:?} ({threads} render thread{}, runs of up to {} rows, --max-memory {} MB) connecting to {}",
        config.name,
        if threads == 1 { "" } else { "s" },
        config.run_rows,
        config.max_memory / 1_000_000,
        config.master
    );
    while !worker.stopping() {
        let channel = tokio::select! {
            c = endpoint.connect() => c,
            _ = worker.stop.wait_for(|s| *s) => break,
        };
        let ended = match channel {
            Ok(channel) => {
                let client = WorkerServiceClient::with_interceptor(channel, bearer.clone())
                    .max_decoding_message_size(MAX_MESSAGE_BYTES)
                    .max_encoding_message_size(MAX_MESSAGE_BYTES);
                worker
                    .report
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .sessions += 1;
                worker.session(client).await
            }
            Err(e) => Err(WorkerError::Connect(e)),
        };
        match ended {
            Ok(()) => {
                backoff = config.min_backoff;
                retries = 0;
            }
            Err(WorkerError::Rpc(s)) if s.code() == tonic::Code::NotFound => {
                // The master forgot us (restarted): register again at once.
                tracing::info!(
                    "the master no longer knows this worker (restarted?): registering again"
                );
                backoff = config.min_backoff;
                retries = 0;
                continue;
            }
            Err(WorkerError::Rpc(s))
                if matches!(
                    s.code(),
                    tonic::Code::Unauthenticated | tonic::Code::PermissionDenied
                ) =>
            {
                let refused = WorkerError::Refused {
                    code: s.code(),
                    message: s.message().to_string(),
                };
                return Err(refused);
            }
            Err(e) => {
                retries += 1;
                if worker.stopping() {
                    break;
                }
                let what = match &e {
                    WorkerError::Connect(c) => format!(
                        "master {} unreachable: {}",
                        config.master,
                        octofarm_proto::log::chain(c)
                    ),
                    other => format!("lost the master {}: {other}", config.master),
                };
                tracing::warn!("{what}; retry {retries} in {:.1} s", backoff.as_secs_f64());
            }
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
    let report = worker
        .report
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone();
    Ok(report)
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
    report: Arc<Mutex<WorkerReport>>,
    /// Run lengths to ask for ([`WorkerConfig::run_rows`], cut by row time).
    runs: Arc<RunSizer>,
    /// [`WorkerConfig::max_memory`].
    max_memory: u64,
}

/// A rendered run waiting to be handed in.
struct Done {
    /// Its leases, in row order.
    leases: Vec<u64>,
    rows: u64,
    request: v1::CompleteTaskRequest,
}

type Client = WorkerServiceClient<
    tonic::service::interceptor::InterceptedService<Channel, octofarm_proto::auth::Bearer>,
>;

/// A leased run (one task, or consecutive tasks of one job in row order) in the worker's
/// queue, with when it arrived (its wait before rendering, fetching and building included,
/// is reported so the master can tell transfer from it).
type Queued = (Vec<v1::Task>, Instant);

/// Renders handed to the pool at once (one running, one queued behind it).
const IN_FLIGHT: usize = 2;

/// What a render returns: its block, render time and time queued before it.
type Rendered = (octofarm_shared::RowBlock, Duration, Duration);

/// A render on the pool: its run and where its result comes.
struct InFlight {
    tasks: Vec<v1::Task>,
    rx: tokio::sync::oneshot::Receiver<Rendered>,
}

/// What the render stage has next: a task to put on the pool, or a render that ended.
enum Ready {
    Task(Queued),
    Rendered(Box<Result<Rendered, tokio::sync::oneshot::error::RecvError>>),
}

impl Worker {
    fn stopping(&self) -> bool {
        *self.stop.borrow()
    }

    /// One registration's worth of work, as three stages joined by channels so that no
    /// round trip to the master ever holds up rendering: the leaser keeps up to
    /// [`PREFETCH`] leased tasks queued, the renderer renders them one after another, the
    /// completer hands results in. `Ok` = stopped cleanly.
    async fn session(&mut self, client: Client) -> Result<(), WorkerError> {
        let mut c = client.clone();
        let reg = c
            .register(v1::RegisterRequest {
                name: self.name.clone(),
                threads: self.threads as u32,
                version: env!("CARGO_PKG_VERSION").to_string(),
                pid: std::process::id(),
            })
            .await?
            .into_inner();
        let id = reg.worker_id;
        tracing::info!(
            "registered as worker {id} (lease timeout {:.1} s)",
            Duration::from_micros(reg.lease_timeout_us).as_secs_f64()
        );
        let held: Held = Arc::default();
        let revoked: Held = Arc::default();
        let _beat = AbortOnDrop(tokio::spawn(heartbeats(
            client.clone(),
            id,
            Duration::from_micros(reg.heartbeat_interval_us.max(10_000)),
            held.clone(),
            revoked.clone(),
        )));
        let (task_tx, task_rx) = mpsc::channel::<Queued>(PREFETCH);
        let (done_tx, done_rx) = mpsc::unbounded_channel::<Done>();
        let starving = Arc::new(Notify::new());
        let leaser = leaser(
            client.clone(),
            id,
            self.runs.clone(),
            self.stop.clone(),
            task_tx.clone(),
            held.clone(),
            starving.clone(),
        );
        let links = Links {
            held,
            revoked,
            starving,
            runs: self.runs.clone(),
        };
        let completer = completer(
            client.clone(),
            id,
            done_rx,
            task_tx,
            self.stop.clone(),
            self.report.clone(),
            links.clone(),
        );
        let renderer = self.render_stage(client, id, task_rx, done_tx, links);
        tokio::try_join!(leaser, renderer, completer).map(|_| ())
    }

    /// Render queued tasks until the leaser closes the queue; on shutdown return the rest.
    ///
    /// Up to [`IN_FLIGHT`] renders are handed to the pool at once, so that when one ends the
    /// next is already queued on a render thread: the thread goes straight on instead of
    /// idling until this loop has been woken, handed the result on and spawned the next
    /// (two thread wake-ups a task; measured +19 % wall on a 1-worker farm render of
    /// balls-4 at 1024x1024 with one render at a time, see docs/scaling.md).
    async fn render_stage(
        &mut self,
        mut client: Client,
        id: u64,
        mut tasks: mpsc::Receiver<Queued>,
        done: mpsc::UnboundedSender<Done>,
        links: Links,
    ) -> Result<(), WorkerError> {
        let mut in_flight: VecDeque<InFlight> = VecDeque::new();
        // The queue was closed (the leaser ended): nothing more will come.
        let mut closed = false;
        loop {
            let ready = if in_flight.is_empty() {
                if closed {
                    break;
                }
                match self.next_task(&mut tasks, &links.starving).await {
                    Some(t) => Ready::Task(t),
                    None => break,
                }
            } else {
                match next_event(&mut tasks, &mut in_flight, closed).await {
                    Some(r) => r,
                    None => {
                        closed = true;
                        continue;
                    }
                }
            };
            match ready {
                Ready::Task((run, queued_at)) => {
                    let started = self
                        .start_render(&mut client, id, run, queued_at, &links.held, &links.revoked)
                        .await?;
                    in_flight.extend(started);
                }
                Ready::Rendered(r) => {
                    let f = in_flight.pop_front().expect("the render that ended");
                    let rendered = r.map_err(|_| WorkerError::Task("render panicked".into()))?;
                    if let Some(d) = self.finish_render(id, f.tasks, rendered, &links) {
                        let _ = done.send(d);
                    }
                }
            }
        }
        // Stopping: give back whatever is still queued.
        while let Ok((run, _)) = tasks.try_recv() {
            return_run(&mut client, id, &run, &links.held).await?;
        }
        Ok(())
    }

    /// With nothing rendering: the next queued run, waiting for one (and asking the leaser
    /// to long-poll) when none is queued; `None` once the queue is closed or on shutdown.
    async fn next_task(
        &self,
        tasks: &mut mpsc::Receiver<Queued>,
        starving: &Notify,
    ) -> Option<Queued> {
        use tokio::sync::mpsc::error::TryRecvError;
        match tasks.try_recv() {
            Ok(t) => Some(t),
            Err(TryRecvError::Disconnected) => None,
            Err(TryRecvError::Empty) => {
                // Nothing queued, nothing rendering: ask the leaser to long-poll.
                starving.notify_one();
                let mut stop = self.stop.clone();
                tokio::select! {
                    t = tasks.recv() => t,
                    _ = stop.wait_for(|s| *s) => None,
                }
            }
        }
    }

    /// A render ended: `None` when every lease of its run was revoked meanwhile (dropped),
    /// else the run's hand-in. The row time feeds the run sizer.
    fn finish_render(
        &self,
        id: u64,
        tasks: Vec<v1::Task>,
        (block, took, waited): Rendered,
        links: &Links,
    ) -> Option<Done> {
        let leases: Vec<u64> = tasks.iter().map(|t| t.lease_id).collect();
        if drop_if_revoked(&leases, links) {
            return None;
        }
        let rows = tasks
            .iter()
            .map(|t| u64::from(t.y1.saturating_sub(t.y0)))
            .sum();
        self.runs.record(took, rows);
        let request = completion_request(id, &tasks, &block, took, waited);
        Some(Done {
            request,
            leases,
            rows,
        })
    }

    /// Check a dequeued run and put its render on the pool (one band of its rows); `None`
    /// when it is not to be rendered (stopping: returned; every lease revoked: dropped; its
    /// scene failed: the first lease released as failed, the rest returned).
    async fn start_render(
        &mut self,
        client: &mut Client,
        id: u64,
        tasks: Vec<v1::Task>,
        queued_at: Instant,
        held: &Held,
        revoked: &Held,
    ) -> Result<Option<InFlight>, WorkerError> {
        if self.stopping() {
            return_run(client, id, &tasks, held).await?;
            return Ok(None);
        }
        let all_revoked = {
            let r = lock(revoked);
            tasks.iter().all(|t| r.contains(&t.lease_id))
        };
        if all_revoked {
            let mut r = lock(revoked);
            for t in &tasks {
                r.remove(&t.lease_id);
                forget(held, t.lease_id);
            }
            return Ok(None);
        }
        let renderer = match self.renderer(client, &tasks[0]).await {
            Ok(r) => r,
            Err(WorkerError::Task(msg)) => {
                tracing::warn!(
                    "job {} ({:?}): task failed: {msg}",
                    tasks[0].job_id,
                    tasks[0].scene_name
                );
                for (i, t) in tasks.iter().enumerate() {
                    forget(held, t.lease_id);
                    let (reason, why) = if i == 0 {
                        (v1::ReleaseReason::Failed, msg.as_str())
                    } else {
                        (
                            v1::ReleaseReason::Returned,
                            "an earlier task of the run failed",
                        )
                    };
                    release(client, id, t.lease_id, reason, why).await?;
                }
                return Ok(None);
            }
            Err(e) => return Err(e),
        };
        let first = &tasks[0];
        let (y0, y1) = (first.y0, tasks.last().map_or(first.y1, |t| t.y1));
        // A row segment (x1 > 0 and not the whole row) renders only its pixels.
        let segment =
            (tasks.len() == 1 && first.x1 > 0 && (first.x0, first.x1) != (0, first.width))
                .then_some(first.x0..first.x1);
        // Straight onto the render pool (one thread hop each way, no blocking thread).
        let (tx, rx) = tokio::sync::oneshot::channel();
        self.pool.spawn(move || {
            let started = Instant::now();
            let block = match segment {
                Some(xs) => renderer.render_segment(y0, xs),
                None => renderer.render_rows(y0..y1),
            };
            let _ = tx.send((block, started.elapsed(), started - queued_at));
        });
        Ok(Some(InFlight { tasks, rx }))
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
        let max_memory = self.max_memory;
        let renderer = tokio::task::spawn_blocking(move || {
            let scene =
                nff::parse_bytes(&bytes, &name).map_err(|e| WorkerError::Task(e.to_string()))?;
            pool.install(|| Renderer::new_within(scene, &settings, max_memory))
                .map_err(|e| match e {
                    octofarm_shared::Error::Memory {
                        objects,
                        needed,
                        budget,
                    } => WorkerError::Task(memory::refusal(objects, needed, budget)),
                    e => WorkerError::Task(e.to_string()),
                })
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

/// What a session's stages share.
#[derive(Clone)]
struct Links {
    /// Leases held, for heartbeats.
    held: Held,
    /// Leases the master revoked: not to be rendered or handed in.
    revoked: Held,
    /// Signalled when the renderer may run dry: the leaser should long-poll.
    starving: Arc<Notify>,
    /// Rows to lease as one run.
    runs: Arc<RunSizer>,
}

/// Leases held (queued, rendering or being handed in), shared with the heartbeat task.
type Held = Arc<Mutex<HashSet<u64>>>;

fn lock(set: &Held) -> std::sync::MutexGuard<'_, HashSet<u64>> {
    set.lock().unwrap_or_else(|p| p.into_inner())
}

fn forget(held: &Held, lease_id: u64) {
    lock(held).remove(&lease_id);
}

/// With renders in flight: the oldest render's end or, with room on the pool, a run to
/// queue behind it; `None` when the queue turned out closed.
async fn next_event(
    tasks: &mut mpsc::Receiver<Queued>,
    in_flight: &mut VecDeque<InFlight>,
    closed: bool,
) -> Option<Ready> {
    let room = in_flight.len() < IN_FLIGHT && !closed;
    let front = in_flight.front_mut().expect("a render in flight");
    tokio::select! {
        biased;
        r = &mut front.rx => Some(Ready::Rendered(Box::new(r))),
        t = tasks.recv(), if room => t.map(Ready::Task),
    }
}

/// Revoked leases of a rendered run are forgotten; a run whose every lease was revoked is
/// dropped (true), otherwise the whole run goes in and the master takes what is still
/// wanted (false).
fn drop_if_revoked(leases: &[u64], links: &Links) -> bool {
    let revoked_now = {
        let mut r = lock(&links.revoked);
        leases.iter().filter(|l| r.remove(l)).count()
    };
    if revoked_now < leases.len() {
        return false;
    }
    leases.iter().for_each(|&l| forget(&links.held, l));
    true
}

/// The CompleteTask request of a rendered run (leasing the next is the completer's call):
/// its leases in row order, its pixels in the encoding the master asked for (an unknown
/// one: floats, which every master takes), counters and timings.
fn completion_request(
    id: u64,
    tasks: &[v1::Task],
    block: &octofarm_shared::RowBlock,
    took: Duration,
    waited: Duration,
) -> v1::CompleteTaskRequest {
    let encoding =
        v1::PixelEncoding::try_from(tasks[0].result_encoding).unwrap_or(v1::PixelEncoding::F32);
    let (pixels, packed) = encode_pixels(&block.pixels, encoding);
    v1::CompleteTaskRequest {
        worker_id: id,
        lease_ids: tasks.iter().map(|t| t.lease_id).collect(),
        pixels,
        counters: counters_to_wire(&block.counters),
        render_us: took.as_micros() as u64,
        worker_wait_us: waited.as_micros() as u64,
        lease_next: false,
        lease_max_rows: 0,
        encoding: encoding as i32,
        packed,
    }
}

/// Lease when the renderer would otherwise starve (nothing queued, nothing coming with a
/// hand-in): long-poll the master. Ends (closing its side of the queue) on shutdown; fails
/// when the master is lost or stops.
async fn leaser(
    mut client: Client,
    id: u64,
    runs: Arc<RunSizer>,
    mut stop: watch::Receiver<bool>,
    tasks: mpsc::Sender<Queued>,
    held: Held,
    starving: Arc<Notify>,
) -> Result<(), WorkerError> {
    loop {
        // Queue not empty (or a hand-in holds a slot for its next task): wait to be needed.
        while tasks.capacity() < tasks.max_capacity() {
            tokio::select! {
                _ = starving.notified() => {}
                _ = stop.wait_for(|s| *s) => return Ok(()),
            }
        }
        let room = tokio::select! {
            r = tasks.reserve() => r,
            _ = stop.wait_for(|s| *s) => return Ok(()),
        };
        let Ok(room) = room else { return Ok(()) };
        let outcome = tokio::select! {
            r = lease(&mut client, id, LEASE_WAIT, runs.rows()) => r?,
            _ = stop.wait_for(|s| *s) => return Ok(()),
        };
        match outcome {
            Some(Outcome::Run(run)) if !run.tasks.is_empty() => {
                lock(&held).extend(run.tasks.iter().map(|t| t.lease_id));
                room.send((run.tasks, Instant::now()));
            }
            Some(Outcome::Run(_)) => {
                return Err(WorkerError::Task("the master leased an empty run".into()));
            }
            Some(Outcome::NoTask(n)) => {
                drop(room);
                let wait = Duration::from_micros(n.retry_after_us);
                tokio::select! {
                    _ = tokio::time::sleep(wait) => {}
                    _ = stop.wait_for(|s| *s) => return Ok(()),
                }
            }
            Some(Outcome::Stop(_)) | None => {
                return Err(WorkerError::Task("the master is stopping".into()));
            }
        }
    }
}

/// Hand results in, in order, each also leasing the next task when the queue has room
/// (one round trip per task in steady state). A result the master refuses (lease revoked
/// or unknown, wrong size) is dropped; only a lost master ends the session.
async fn completer(
    mut client: Client,
    id: u64,
    mut done: mpsc::UnboundedReceiver<Done>,
    tasks: mpsc::Sender<Queued>,
    stop: watch::Receiver<bool>,
    report: Arc<Mutex<WorkerReport>>,
    links: Links,
) -> Result<(), WorkerError> {
    use tonic::Code;
    let Links {
        held,
        starving,
        runs,
        ..
    } = links;
    while let Some(mut d) = done.recv().await {
        let room = if *stop.borrow() {
            None
        } else {
            tasks.try_reserve().ok()
        };
        let asked = room.is_some();
        d.request.lease_next = asked;
        d.request.lease_max_rows = runs.rows();
        let result = client.complete_task(d.request).await;
        d.leases.iter().for_each(|&l| forget(&held, l));
        let got = matches!(&result, Ok(r) if !r.get_ref().next.is_empty());
        if asked && !got {
            // The slot kept for the next task is free again: the renderer may starve.
            starving.notify_one();
        }
        match result {
            Ok(r) => {
                let r = r.into_inner();
                {
                    let mut rep = report.lock().unwrap_or_else(|p| p.into_inner());
                    rep.tasks_accepted += u64::from(r.tasks_accepted);
                    if r.accepted {
                        rep.rows += d.rows;
                    }
                }
                if !r.next.is_empty() {
                    let run = r.next;
                    match room {
                        Some(room) if !*stop.borrow() => {
                            lock(&held).extend(run.iter().map(|t| t.lease_id));
                            room.send((run, Instant::now()));
                        }
                        _ => return_run(&mut client, id, &run, &held).await?,
                    }
                }
            }
            Err(s)
                if matches!(
                    s.code(),
                    Code::NotFound
                        | Code::PermissionDenied
                        | Code::InvalidArgument
                        | Code::FailedPrecondition
                ) => {}
            Err(s) => return Err(s.into()),
        }
    }
    Ok(())
}

/// Give a run's leases back unrendered because the worker is stopping (not held against
/// it), and forget them.
async fn return_run(
    client: &mut Client,
    id: u64,
    run: &[v1::Task],
    held: &Held,
) -> Result<(), WorkerError> {
    for t in run {
        forget(held, t.lease_id);
        release(
            client,
            id,
            t.lease_id,
            v1::ReleaseReason::Returned,
            "worker stopping",
        )
        .await?;
    }
    Ok(())
}

/// One LeaseTask call: its outcome (a run, nothing now, or stop).
async fn lease(
    client: &mut Client,
    id: u64,
    wait: Duration,
    max_rows: u32,
) -> Result<Option<Outcome>, WorkerError> {
    let resp = client
        .lease_task(v1::LeaseTaskRequest {
            worker_id: id,
            wait_us: wait.as_micros() as u64,
            max_rows,
        })
        .await?
        .into_inner();
    Ok(resp.outcome)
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

#[cfg(test)]
mod tests {
    use super::*;
    use octofarm_master::{MasterConfig, client};
    use tokio::sync::oneshot;

    /// A 6 x 5 scene with nothing in it: every pixel is the background.
    const SCENE: &[u8] =
        b"v\nfrom 0 0 1\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution 6 5\nb 0.2 0.3 0.4\n";

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_worker_renders_every_row_of_a_job_in_one_session() {
        // Proves: `run` registers once, leases and hands in every row of a job submitted to
        // an in-process master, and on shutdown reports exactly those rows and tasks.
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let url = format!("http://{}", listener.local_addr().unwrap());
        let (stop_master, master_stopped) = oneshot::channel::<()>();
        let config = MasterConfig {
            data_dir: None,
            ..MasterConfig::default()
        };
        let master = tokio::spawn(octofarm_master::run(config, listener, async {
            let _ = master_stopped.await;
        }));
        let (stop, stopped) = oneshot::channel::<()>();
        let cfg = WorkerConfig {
            name: "unit".into(),
            threads: 1,
            run_rows: 1,
            ..WorkerConfig::new(&url)
        };
        let worker = tokio::spawn(run(cfg, async {
            let _ = stopped.await;
        }));

        let mut jobs = client::connect(&url).await.unwrap();
        let job = client::submit(
            &mut jobs,
            SCENE.to_vec(),
            "t.nff",
            &RenderSettings::default(),
            1,
        )
        .await
        .unwrap();
        let job = client::wait(&mut jobs, job.job_id, |_| {}).await.unwrap();
        assert_eq!(job.state(), v1::JobState::Finished, "{}", job.error);

        stop.send(()).unwrap();
        let report = worker.await.unwrap().unwrap();
        assert_eq!(
            report,
            WorkerReport {
                tasks_accepted: 5,
                rows: 5,
                sessions: 1,
            }
        );
        stop_master.send(()).unwrap();
        master.await.unwrap().unwrap();
    }

    #[tokio::test]
    async fn a_worker_without_a_master_stops_on_shutdown_having_done_nothing() {
        // Proves: while no master answers, the reconnect loop still honours shutdown: `run`
        // returns with no session and no task.
        let gone = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}", gone.local_addr().unwrap());
        drop(gone);
        let (stop, stopped) = oneshot::channel::<()>();
        let worker = tokio::spawn(run(WorkerConfig::new(&url), async {
            let _ = stopped.await;
        }));
        stop.send(()).unwrap();
        let report = tokio::time::timeout(Duration::from_secs(60), worker)
            .await
            .expect("run returns once shut down")
            .unwrap()
            .unwrap();
        assert_eq!(report, WorkerReport::default());
    }
}
