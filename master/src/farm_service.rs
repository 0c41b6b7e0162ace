//! The master's gRPC transport: `JobService` and `WorkerService` over the [`Scheduler`],
//! plus health checking and reflection, served by [`run`] on a bound listener until a
//! shutdown future resolves (mini-redis style).
//!
//! Owns: request conversion, long-polling leases, watch streams, chunked scene/image
//! streams, the lease-expiry ticker, writing finished images to the data dir. Must not
//! touch: scheduling decisions (all in `farm_scheduler`) or rendering (the master never
//! renders; it only parses a submitted scene to check it and learn its size).

use crate::auth::RequireToken;
use crate::farm_convert::task_to_wire;
use crate::farm_error::FarmError;
use crate::farm_scheduler::{
    Clock, Completion, JobId, JobState, ReleaseReason, Scheduler, SchedulerConfig, Submission,
    TaskReport, TokioClock,
};
use crate::limits;
use crate::store::{Piece, Store};
use octofarm_proto::convert::{counters_from_wire, decode_pixels, pixels_to_wire};
use octofarm_proto::v1::job_service_server::{JobService, JobServiceServer};
use octofarm_proto::v1::worker_service_server::{WorkerService, WorkerServiceServer};
use octofarm_proto::{CHUNK_BYTES, MAX_MESSAGE_BYTES, scene_hash, v1};
use octofarm_shared::{RenderSettings, nff};
use std::future::Future;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::{Notify, broadcast, mpsc, watch};
use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::server::TcpIncoming;
use tonic::{Request, Response, Status};

/// Shortest gap between two messages of one WatchJob stream (changes in between are merged).
pub const WATCH_INTERVAL: Duration = Duration::from_millis(50);

/// Longest a LeaseTask call is held waiting for work.
pub const MAX_LEASE_WAIT: Duration = Duration::from_secs(5);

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
    pub http: Option<crate::http::HttpConfig>,
    /// The shared token every gRPC call but health must carry as `authorization: Bearer
    /// <token>` (`serve --token` / `OCTOFARM_TOKEN`); `None` = no authentication.
    /// (The dashboard may reuse it.)
    pub token: Option<String>,
    /// Certificate and key for TLS (`serve --tls-cert/--tls-key`); `None` = plain TCP.
    pub tls: Option<TlsIdentity>,
    /// How workers are asked to send pixels (`serve --results`): 8-bit LZ4 by default (the
    /// image is an 8-bit PNG either way, byte-identical).
    pub results: v1::PixelEncoding,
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
        }
    }
}

/// Something changed in a job; watchers re-read it. `rows` = rows newly finished.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Event {
    pub(crate) job: JobId,
    pub(crate) rows: Option<(u32, u32)>,
}

/// State shared by both services and the background tasks.
/// (`pub(crate)` for the HTTP dashboard, which reads it and follows `events`.)
pub(crate) struct Farm {
    sched: Mutex<Scheduler>,
    pub(crate) config: MasterConfig,
    pub(crate) events: broadcast::Sender<Event>,
    work: Notify,
    pub(crate) shutdown: watch::Receiver<bool>,
    /// gRPC call latencies, for `/metrics`.
    pub(crate) rpc: Arc<crate::http::metrics::RpcLatency>,
    /// The durable store of `data_dir` (`None` = memory only).
    store: Option<Arc<Store>>,
}

impl Farm {
    pub(crate) fn sched(&self) -> MutexGuard<'_, Scheduler> {
        // A panic while holding the lock is a bug; the data is still consistent enough to
        // report on, so keep serving.
        self.sched.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(crate) fn publish(&self, job: JobId, rows: Option<(u32, u32)>) {
        let _ = self.events.send(Event { job, rows });
    }

    /// Cancel a job (gRPC CancelJob and the dashboard's button): in the scheduler, then
    /// durably in the store (a restarted master keeps it cancelled), then tell watchers.
    pub(crate) async fn cancel(
        &self,
        id: JobId,
    ) -> Result<crate::farm_scheduler::JobView, FarmError> {
        let view = self.sched().cancel(id)?;
        if let Some(store) = &self.store
            && view.state == JobState::Cancelled
        {
            let store = store.clone();
            tokio::task::spawn_blocking(move || store.append_end(id, JobState::Cancelled, None))
                .await
                .map_err(|e| FarmError::Other(format!("store task panicked: {e}")))??;
        }
        self.publish(id, None);
        Ok(view)
    }

    /// Lease the worker a run of up to `max_rows` rows ([`Scheduler::lease_run`]) as wire
    /// tasks, in row order; empty = nothing now.
    fn lease_run(&self, worker: u64, max_rows: u32) -> Result<Vec<v1::Task>, FarmError> {
        let mut s = self.sched();
        let timeout = s.config().lease_timeout;
        Ok(s.lease_run(worker, max_rows)?
            .iter()
            .map(|a| task_to_wire(a, timeout, self.config.results))
            .collect())
    }

    fn shutting_down(&self) -> bool {
        *self.shutdown.borrow()
    }

    /// Write a finished job's image (PNG) and mark it Finished (or Failed).
    async fn assemble(self: &Arc<Self>, job: JobId) {
        let input = self.sched().image_input(job);
        let farm = self.clone();
        let result = tokio::task::spawn_blocking(move || -> Result<_, String> {
            let (w, h, px) = input.map_err(|e| e.to_string())?;
            let png =
                octofarm_shared::image_out::encode_png(w, h, &px).map_err(|e| e.to_string())?;
            let path = match &farm.config.data_dir {
                Some(dir) => {
                    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                    let path = dir.join(format!("job-{job}.png"));
                    octofarm_shared::image_out::write_atomic(&path, &png)
                        .map_err(|e| e.to_string())?;
                    Some(path)
                }
                None => None,
            };
            Ok((path, Arc::new(png)))
        })
        .await
        .unwrap_or_else(|e| Err(format!("image task panicked: {e}")));
        let stored = match (&self.store, &result) {
            (Some(store), Ok(_)) => store.append_end(job, JobState::Finished, None),
            (Some(store), Err(e)) => store.append_end(job, JobState::Failed, Some(e)),
            (None, _) => Ok(()),
        };
        if let Err(e) = stored {
            eprintln!("octofarm master: store: {e}");
        }
        let _ = self.sched().image_written(job, result);
        self.publish(job, None);
    }
}

/// The parsed, checked form of a submit.
fn check_submit(req: v1::SubmitJobRequest, max: usize) -> Result<Submission, FarmError> {
    if req.scene.is_empty() {
        return Err(FarmError::InvalidSettings("the scene is empty".into()));
    }
    if req.scene.len() > max {
        return Err(FarmError::SceneTooLarge {
            size: req.scene.len(),
            limit: max,
        });
    }
    limits::check_name("scene name", &req.scene_name)?;
    let name = if req.scene_name.is_empty() {
        "scene.nff".to_string()
    } else {
        req.scene_name
    };
    let scene =
        nff::parse_bytes(&req.scene, &name).map_err(|e| FarmError::InvalidScene(e.to_string()))?;
    let mut settings = RenderSettings::try_from(&req.settings.unwrap_or_default())?;
    settings
        .validate()
        .map_err(|e| FarmError::InvalidSettings(e.to_string()))?;
    let (width, height) = settings.output_size(scene.view.resolution);
    limits::check_image_size(width, height)?;
    settings.width = Some(width);
    settings.height = Some(height);
    Ok(Submission {
        scene_hash: scene_hash(&req.scene),
        scene: Arc::new(req.scene),
        scene_name: name,
        settings,
        width,
        height,
        rows_per_task: (req.rows_per_task > 0).then_some(req.rows_per_task),
    })
}

type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

/// Stream `bytes` as chunks built by `make`.
fn chunked<T: Send + 'static>(bytes: Arc<Vec<u8>>, make: fn(Vec<u8>, u64) -> T) -> BoxStream<T> {
    let total = bytes.len() as u64;
    let chunks: Vec<Result<T, Status>> = if bytes.is_empty() {
        vec![Ok(make(Vec::new(), 0))]
    } else {
        bytes
            .chunks(CHUNK_BYTES)
            .map(|c| Ok(make(c.to_vec(), total)))
            .collect()
    };
    Box::pin(tokio_stream::iter(chunks))
}

/// The client face.
struct Jobs(Arc<Farm>);

#[tonic::async_trait]
impl JobService for Jobs {
    async fn submit_job(
        &self,
        req: Request<v1::SubmitJobRequest>,
    ) -> Result<Response<v1::SubmitJobResponse>, Status> {
        if self.0.shutting_down() {
            return Err(FarmError::ShuttingDown.into());
        }
        let max = self.0.config.max_scene_bytes;
        let req = req.into_inner();
        let sub = tokio::task::spawn_blocking(move || check_submit(req, max))
            .await
            .map_err(|e| Status::internal(e.to_string()))??;
        let (id, view) = {
            let mut s = self.0.sched();
            let copy = self.0.store.as_ref().map(|_| sub.clone());
            let id = s.submit(sub)?;
            let view = s.job(id)?;
            // Durable before acknowledged (under the lock, so no worker can lease from a
            // job that is not on disk yet).
            if let (Some(store), Some(copy)) = (&self.0.store, copy)
                && let Err(e) = store.create(id, &copy, view.policy)
            {
                let _ = s.cancel(id);
                let _ = s.remove(id);
                return Err(Status::internal(format!("storing the job failed: {e}")));
            }
            (id, view)
        };
        self.0.work.notify_waiters();
        self.0.publish(id, None);
        Ok(Response::new(v1::SubmitJobResponse {
            job_id: id,
            job: Some((&view).into()),
        }))
    }

    async fn get_job(&self, req: Request<v1::GetJobRequest>) -> Result<Response<v1::Job>, Status> {
        let view = self.0.sched().job(req.into_inner().job_id)?;
        Ok(Response::new((&view).into()))
    }

    async fn list_jobs(
        &self,
        _req: Request<v1::ListJobsRequest>,
    ) -> Result<Response<v1::ListJobsResponse>, Status> {
        let jobs = self.0.sched().jobs().iter().map(Into::into).collect();
        Ok(Response::new(v1::ListJobsResponse { jobs }))
    }

    type WatchJobStream = BoxStream<v1::JobProgress>;

    async fn watch_job(
        &self,
        req: Request<v1::WatchJobRequest>,
    ) -> Result<Response<Self::WatchJobStream>, Status> {
        let v1::WatchJobRequest {
            job_id,
            include_pixels,
        } = req.into_inner();
        // Subscribe before the snapshot so no change falls between them.
        let mut events = self.0.events.subscribe();
        let first = snapshot(&self.0, job_id, include_pixels)?;
        let (tx, rx) = mpsc::channel(16);
        let farm = self.0.clone();
        tokio::spawn(async move {
            use broadcast::error::{RecvError, TryRecvError};
            let mut shutdown = farm.shutdown.clone();
            let mut done = first.job.as_ref().is_some_and(is_final);
            if tx.send(Ok(first)).await.is_err() {
                return;
            }
            let mut last_sent = tokio::time::Instant::now();
            while !done {
                // Wait for a change to this job.
                let mut rows: Vec<(u32, u32)> = Vec::new();
                let mut resync = false;
                let stopping = tokio::select! {
                    ev = events.recv() => match ev {
                        Ok(Event { job, rows: r }) if job == job_id => {
                            rows.extend(r);
                            false
                        }
                        Ok(_) => continue,
                        Err(RecvError::Lagged(_)) => {
                            resync = true;
                            false
                        }
                        Err(RecvError::Closed) => true,
                    },
                    _ = shutdown.wait_for(|s| *s) => true,
                };
                if stopping {
                    let _ = tx.send(Err(FarmError::ShuttingDown.into())).await;
                    return;
                }
                // Coalesce: at most one message per WATCH_INTERVAL, carrying every change
                // since the last one (a snapshot is complete; rows are accumulated).
                // The final state goes out at once (a waiting client is done with it), even
                // if it comes while this coalescing wait is running.
                let deadline = last_sent + WATCH_INTERVAL;
                while !farm.sched().job_is_final(job_id) {
                    tokio::select! {
                        _ = tokio::time::sleep_until(deadline) => break,
                        _ = shutdown.wait_for(|s| *s) => break,
                        ev = events.recv() => match ev {
                            Ok(Event { job, rows: r }) if job == job_id => rows.extend(r),
                            Ok(_) => {}
                            Err(RecvError::Lagged(_)) => resync = true,
                            Err(RecvError::Closed) => break,
                        },
                    }
                }
                loop {
                    match events.try_recv() {
                        Ok(Event { job, rows: r }) if job == job_id => rows.extend(r),
                        Ok(_) => {}
                        Err(TryRecvError::Lagged(_)) => resync = true,
                        Err(TryRecvError::Empty | TryRecvError::Closed) => break,
                    }
                }
                let msg = if resync {
                    snapshot(&farm, job_id, include_pixels)
                } else {
                    progress(&farm, job_id, if include_pixels { &rows } else { &[] })
                };
                done = match &msg {
                    Ok(p) => p.job.as_ref().is_some_and(is_final),
                    Err(_) => true,
                };
                if tx.send(msg).await.is_err() {
                    return;
                }
                last_sent = tokio::time::Instant::now();
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn cancel_job(
        &self,
        req: Request<v1::CancelJobRequest>,
    ) -> Result<Response<v1::Job>, Status> {
        let id = req.into_inner().job_id;
        let view = self.0.cancel(id).await?;
        Ok(Response::new((&view).into()))
    }

    async fn delete_job(
        &self,
        req: Request<v1::DeleteJobRequest>,
    ) -> Result<Response<v1::DeleteJobResponse>, Status> {
        let id = req.into_inner().job_id;
        self.0.sched().remove(id)?;
        if let Some(store) = &self.0.store {
            let store = store.clone();
            tokio::task::spawn_blocking(move || store.remove(id))
                .await
                .map_err(|e| Status::internal(e.to_string()))??;
        }
        self.0.publish(id, None);
        Ok(Response::new(v1::DeleteJobResponse {}))
    }

    type FetchImageStream = BoxStream<v1::ImageChunk>;

    async fn fetch_image(
        &self,
        req: Request<v1::FetchImageRequest>,
    ) -> Result<Response<Self::FetchImageStream>, Status> {
        let png = self.0.sched().image(req.into_inner().job_id)?;
        Ok(Response::new(chunked(png, |data, total_size| {
            v1::ImageChunk { data, total_size }
        })))
    }
}

fn is_final(j: &v1::Job) -> bool {
    j.state().is_final()
}

/// The job now, with every finished row if pixels are wanted.
fn snapshot(farm: &Farm, job: JobId, pixels: bool) -> Result<v1::JobProgress, Status> {
    let s = farm.sched();
    let view = s.job(job)?;
    let rows = if pixels {
        s.finished_rows(job)
            .into_iter()
            .map(|(y0, y1, px)| v1::RowBlock {
                y0,
                y1,
                pixels: pixels_to_wire(&px),
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(v1::JobProgress {
        job: Some((&view).into()),
        rows,
    })
}

/// The job now, with the given row runs' pixels (merged where contiguous).
fn progress(farm: &Farm, job: JobId, rows: &[(u32, u32)]) -> Result<v1::JobProgress, Status> {
    let mut runs = rows.to_vec();
    runs.sort_unstable();
    let mut merged: Vec<(u32, u32)> = Vec::new();
    for (y0, y1) in runs {
        match merged.last_mut() {
            Some(last) if last.1 >= y0 => last.1 = last.1.max(y1),
            _ => merged.push((y0, y1)),
        }
    }
    let s = farm.sched();
    let view = s.job(job)?;
    let rows = merged
        .into_iter()
        .map(|(y0, y1)| v1::RowBlock {
            y0,
            y1,
            pixels: pixels_to_wire(&s.rows(job, y0, y1)),
        })
        .collect();
    Ok(v1::JobProgress {
        job: Some((&view).into()),
        rows,
    })
}

/// The worker face.
struct Workers(Arc<Farm>);

#[tonic::async_trait]
impl WorkerService for Workers {
    async fn register(
        &self,
        req: Request<v1::RegisterRequest>,
    ) -> Result<Response<v1::RegisterResponse>, Status> {
        if self.0.shutting_down() {
            return Err(FarmError::ShuttingDown.into());
        }
        let req = req.into_inner();
        if req.threads == 0 {
            return Err(FarmError::InvalidSettings("threads must be at least 1".into()).into());
        }
        if req.threads > limits::MAX_WORKER_THREADS {
            return Err(FarmError::InvalidSettings(format!(
                "threads {} is over the limit of {}",
                req.threads,
                limits::MAX_WORKER_THREADS
            ))
            .into());
        }
        limits::check_name("worker name", &req.name)?;
        let mut s = self.0.sched();
        let worker_id = s.register(&req.name);
        s.set_worker_threads(worker_id, req.threads);
        let timeout = s.config().lease_timeout;
        Ok(Response::new(v1::RegisterResponse {
            worker_id,
            lease_timeout_ms: timeout.as_millis() as u64,
            heartbeat_interval_ms: (timeout / 3).as_millis().max(1) as u64,
        }))
    }

    async fn lease_task(
        &self,
        req: Request<v1::LeaseTaskRequest>,
    ) -> Result<Response<v1::LeaseTaskResponse>, Status> {
        use v1::lease_task_response::Outcome;
        let req = req.into_inner();
        let wait = Duration::from_millis(u64::from(req.wait_ms)).min(MAX_LEASE_WAIT);
        let deadline = tokio::time::Instant::now() + wait;
        let mut shutdown = self.0.shutdown.clone();
        let outcome = loop {
            if *shutdown.borrow() {
                break (
                    Outcome::Stop(v1::Stop {
                        reason: "the master is shutting down".into(),
                    }),
                    Vec::new(),
                );
            }
            // Register interest before looking, so a submit in between wakes us.
            let notified = self.0.work.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            let mut leased = self.0.lease_run(req.worker_id, req.max_rows)?;
            if !leased.is_empty() {
                let task = leased.remove(0);
                self.0.publish(task.job_id, None);
                break (Outcome::Task(task), leased);
            }
            tokio::select! {
                _ = &mut notified => continue,
                _ = tokio::time::sleep_until(deadline) => break (Outcome::NoTask(v1::NoTask {
                    retry_after_ms: if wait.is_zero() { 200 } else { 0 },
                }), Vec::new()),
                _ = shutdown.changed() => continue,
            }
        };
        let (outcome, run) = outcome;
        Ok(Response::new(v1::LeaseTaskResponse {
            outcome: Some(outcome),
            run,
        }))
    }

    async fn heartbeat(
        &self,
        req: Request<v1::HeartbeatRequest>,
    ) -> Result<Response<v1::HeartbeatResponse>, Status> {
        let req = req.into_inner();
        limits::check_heartbeat(req.lease_ids.len())?;
        let revoked = self.0.sched().heartbeat(req.worker_id, &req.lease_ids)?;
        Ok(Response::new(v1::HeartbeatResponse { revoked }))
    }

    async fn complete_task(
        &self,
        req: Request<v1::CompleteTaskRequest>,
    ) -> Result<Response<v1::CompleteTaskResponse>, Status> {
        let req = req.into_inner();
        limits::check_run(req.run_lease_ids.len())?;
        // The run's leases, lease_id's first.
        let leases: Vec<u64> = std::iter::once(req.lease_id)
            .chain(req.run_lease_ids.iter().copied())
            .collect();
        // The leases' size bounds the packed decode; an unknown (or another worker's)
        // lease decodes to nothing and `complete_run` names the real problem.
        let expected = self.0.sched().run_pixels(req.worker_id, &leases);
        let pixels = match expected {
            Some(n) => decode_pixels(req.encoding, &req.pixels, &req.packed, n),
            None => Ok(Vec::new()),
        }
        .map_err(FarmError::from)?;
        let counters = counters_from_wire(&req.counters);
        let report = TaskReport {
            render: if req.render_us > 0 {
                Duration::from_micros(req.render_us)
            } else {
                Duration::from_millis(req.render_ms)
            },
            worker_wait: Duration::from_micros(req.worker_wait_us),
        };
        let (completions, pieces, held) = {
            let mut s = self.0.sched();
            let pieces: Vec<_> = leases.iter().map(|&l| s.lease_piece(l)).collect();
            let c = s.complete_run(req.worker_id, &leases, &pixels, &counters, report)?;
            // Rows a durable master accepts are held out of every job view until they
            // are on disk (a watcher must never see a row a crash could still lose).
            let mut held: Vec<(JobId, u32)> = Vec::new();
            if self.0.store.is_some() {
                for c in &c {
                    if let Completion::Accepted { job_id, y0, y1, .. } = *c
                        && y1 > y0
                    {
                        s.hold_unstored(job_id, y1 - y0);
                        held.push((job_id, y1 - y0));
                    }
                }
            }
            (c, pieces, held)
        };
        // Durable before acknowledged: accepted pieces are on disk before the worker hears.
        if let Some(store) = &self.0.store {
            // Cut the pixels into the pieces from the back, so a lone task's pixels move
            // into its piece without a copy.
            let mut pixels = pixels;
            let mut accepted = Vec::new();
            for (c, piece) in completions.iter().zip(&pieces).rev() {
                let Some((job, y0, y1, x0, x1)) = *piece else {
                    continue;
                };
                let n = (y1 - y0) as usize * (x1 - x0) as usize;
                let pixels = pixels.split_off(pixels.len().saturating_sub(n));
                if matches!(c, Completion::Accepted { .. }) {
                    accepted.push((
                        job,
                        Piece {
                            y0,
                            y1,
                            x0,
                            x1,
                            pixels,
                        },
                    ));
                }
            }
            // In row order, as the run's tasks.
            accepted.reverse();
            let stored = if accepted.is_empty() {
                Ok(Ok(()))
            } else {
                let store = store.clone();
                tokio::task::spawn_blocking(move || {
                    accepted
                        .iter()
                        .try_for_each(|(job, piece)| store.append_piece(*job, piece))
                })
                .await
            };
            {
                let mut s = self.0.sched();
                for &(job, rows) in &held {
                    s.release_stored(job, rows);
                }
            }
            stored
                .map_err(|e| Status::internal(e.to_string()))?
                .map_err(|e| Status::internal(format!("storing the result failed: {e}")))?;
        }
        let mut reply = v1::CompleteTaskResponse::default();
        for c in completions {
            match c {
                Completion::Accepted {
                    job_id,
                    y0,
                    y1,
                    job_complete,
                } => {
                    reply.tasks_accepted += 1;
                    // A row segment that does not finish its row adds no row (y0 == y1).
                    self.0.publish(job_id, (y1 > y0).then_some((y0, y1)));
                    if job_complete {
                        self.0.assemble(job_id).await;
                    }
                }
                Completion::Dropped(why) => {
                    if reply.reason.is_empty() {
                        reply.reason = why.to_string();
                    }
                }
            }
        }
        reply.accepted = reply.tasks_accepted as usize == leases.len();
        if req.lease_next && !self.0.shutting_down() {
            let mut run = self.0.lease_run(req.worker_id, req.lease_max_rows)?;
            if !run.is_empty() {
                let next = run.remove(0);
                self.0.publish(next.job_id, None);
                reply.next = Some(next);
                reply.next_run = run;
            }
        }
        Ok(Response::new(reply))
    }

    async fn release_task(
        &self,
        req: Request<v1::ReleaseTaskRequest>,
    ) -> Result<Response<v1::ReleaseTaskResponse>, Status> {
        let req = req.into_inner();
        let reason = match req.reason() {
            v1::ReleaseReason::Returned => ReleaseReason::Returned,
            _ => ReleaseReason::Failed,
        };
        let job = self.0.sched().release(
            req.worker_id,
            req.lease_id,
            reason,
            limits::clip(&req.message),
        )?;
        if let Some(store) = &self.0.store {
            let view = self.0.sched().job(job)?;
            if view.state == JobState::Failed {
                let store = store.clone();
                let error = view.error.clone();
                tokio::task::spawn_blocking(move || {
                    store.append_end(job, JobState::Failed, error.as_deref())
                })
                .await
                .map_err(|e| Status::internal(e.to_string()))??;
            }
        }
        self.0.work.notify_waiters();
        self.0.publish(job, None);
        Ok(Response::new(v1::ReleaseTaskResponse {}))
    }

    type FetchSceneStream = BoxStream<v1::SceneChunk>;

    async fn fetch_scene(
        &self,
        req: Request<v1::FetchSceneRequest>,
    ) -> Result<Response<Self::FetchSceneStream>, Status> {
        let hash = req.into_inner().scene_hash;
        let scene = self
            .0
            .sched()
            .scene(&hash)
            .ok_or(FarmError::UnknownScene(hash))?;
        Ok(Response::new(chunked(scene, |data, total_size| {
            v1::SceneChunk { data, total_size }
        })))
    }
}

/// Open the store in `dir` and put every stored job back into `sched`; returns the store
/// and the jobs whose image must be (re)written. Problems are printed, never hidden.
fn restore(dir: &std::path::Path, sched: &mut Scheduler) -> Result<(Store, Vec<JobId>), FarmError> {
    let store = Store::open(dir)?;
    let (jobs, unreadable) = store.load()?;
    for bad in unreadable {
        eprintln!("octofarm master: store: {bad}: left on disk, not loaded");
    }
    let mut to_assemble = Vec::new();
    for job in jobs {
        let id = job.id;
        if let Some(p) = &job.problem {
            eprintln!("octofarm master: store: job {id}: {p}");
        }
        let finished = matches!(job.end, Some((JobState::Finished, _)));
        if sched.restore(job)? {
            let path = store.image_path(id);
            match std::fs::read(&path) {
                Ok(png) if finished => {
                    sched.image_written(id, Ok((Some(path), Arc::new(png))))?;
                }
                _ => to_assemble.push(id),
            }
        }
    }
    // Ids from this boot never meet a lease or worker id from an earlier one.
    let boot = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.as_millis() as u64);
    sched.start_ids_at(boot << 12);
    Ok((store, to_assemble))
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
    let (stop_tx, stop_rx) = watch::channel(false);
    let lease_timeout = config.scheduler.lease_timeout;
    let mut sched = Scheduler::new(config.scheduler.clone(), clock);
    let (store, to_assemble) = match &config.data_dir {
        Some(dir) => {
            let (store, to_assemble) = restore(dir, &mut sched)?;
            (Some(Arc::new(store)), to_assemble)
        }
        None => (None, Vec::new()),
    };
    let farm = Arc::new(Farm {
        sched: Mutex::new(sched),
        config,
        events: broadcast::channel(1024).0,
        work: Notify::new(),
        shutdown: stop_rx,
        rpc: Arc::default(),
        store,
    });
    for job in to_assemble {
        let farm = farm.clone();
        tokio::spawn(async move { farm.assemble(job).await });
    }
    let http = crate::http::start(farm.clone()).await?;

    // Lease expiry: tick a few times per timeout, requeue, wake waiting workers.
    let ticker = {
        let farm = farm.clone();
        let period = (lease_timeout / 4).clamp(Duration::from_millis(10), Duration::from_secs(1));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            loop {
                tick.tick().await;
                let touched = farm.sched().expire_due();
                if !touched.is_empty() {
                    farm.work.notify_waiters();
                    for job in touched {
                        farm.publish(job, None);
                    }
                }
            }
        })
    };

    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<JobServiceServer<Jobs>>().await;
    health.set_serving::<WorkerServiceServer<Workers>>().await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(octofarm_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| FarmError::Other(format!("reflection: {e}")))?;

    // Every service but health checks the token before anything is decoded.
    let door = RequireToken::new(farm.config.token.as_deref());
    let reflection = InterceptedService::new(reflection, door.clone());
    let jobs = InterceptedService::new(
        JobServiceServer::new(Jobs(farm.clone()))
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES),
        door.clone(),
    );
    let workers = InterceptedService::new(
        WorkerServiceServer::new(Workers(farm.clone()))
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES),
        door,
    );
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = &farm.config.tls {
        let identity = tonic::transport::Identity::from_pem(&tls.cert_pem, &tls.key_pem);
        builder =
            builder.tls_config(tonic::transport::ServerTlsConfig::new().identity(identity))?;
    }
    let rpc_layer = crate::http::metrics::RpcLayer(farm.rpc.clone());
    let signal = async move {
        shutdown.await;
        let _ = stop_tx.send(true);
        farm.work.notify_waiters();
    };
    let served = builder
        .layer(rpc_layer)
        .add_service(health_service)
        .add_service(reflection)
        .add_service(jobs)
        .add_service(workers)
        .serve_with_incoming_shutdown(TcpIncoming::from(listener).with_nodelay(Some(true)), signal)
        .await;
    ticker.abort();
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
    Ok(())
}
