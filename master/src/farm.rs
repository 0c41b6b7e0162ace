//! The farm: the scheduler behind one lock, the durable store, and the change events every
//! watcher follows. Submit, lease, complete, release, cancel, delete, assemble, and the job
//! controls (priority, pause, resume, retry, resubmit), each durable before it is
//! acknowledged.
//!
//! Owns: the order of scheduler call, store write and event for each operation (a job is
//! on disk before its submit is answered; accepted rows are on disk before the worker hears
//! and before any view shows them), waiting for work (long-polled leases), writing finished
//! images to the data dir, restoring the store at start. Must not touch: the wire (the gRPC
//! adapters in `grpc` convert and delegate to this; the dashboard reads it), scheduling
//! decisions (all in [`crate::scheduler`]) or rendering.

use crate::config::MasterConfig;
use crate::error::FarmError;
use crate::job::{JobId, JobState, JobView, LeaseId, Submission, Summary, WorkerId};
use crate::metrics::RpcLatency;
use crate::pixels::Pixels;
use crate::scheduler::{Assignment, Clock, Completion, ReleaseReason, Scheduler, TaskReport};
use crate::store::{Note, Piece, Store};
use octofarm_shared::Counters;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::sync::{Notify, broadcast, watch};

/// Longest a lease request is held waiting for work.
pub const MAX_LEASE_WAIT: Duration = Duration::from_secs(5);

/// Something changed in a job; watchers re-read it. `rows` = rows newly finished.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Event {
    /// The job that changed.
    pub(crate) job: JobId,
    /// Rows `y0..y1` newly finished, if any.
    pub(crate) rows: Option<(u32, u32)>,
}

/// What a lease request came to.
#[derive(Debug)]
pub(crate) enum Leased {
    /// A run of tasks, in row order (at least one).
    Run(Vec<Assignment>),
    /// Nothing within the wait; the worker may ask again after `retry_after`.
    NoTask {
        /// How long the worker should wait before asking again (zero: at once).
        retry_after: Duration,
    },
    /// The master is shutting down: the worker should stop.
    Stop,
}

/// What handing in a run came to.
#[derive(Debug, Default, PartialEq)]
pub(crate) struct Handed {
    /// Tasks of the run accepted into their images.
    pub(crate) accepted: u32,
    /// Why the first dropped task was dropped; empty if none was.
    pub(crate) reason: String,
}

/// State shared by the gRPC adapters, the dashboard and the background tasks.
pub(crate) struct Farm {
    /// The scheduler; every call goes through [`Farm::sched`].
    sched: Mutex<Scheduler>,
    /// How this master runs.
    pub(crate) config: MasterConfig,
    /// Change events: every job change, for watch streams and the dashboard.
    pub(crate) events: broadcast::Sender<Event>,
    /// Woken when work may have appeared (submit, release, expiry, shutdown).
    work: Notify,
    /// True once the master is shutting down.
    pub(crate) shutdown: watch::Receiver<bool>,
    /// gRPC call latencies, for `/metrics`.
    pub(crate) rpc: Arc<RpcLatency>,
    /// The durable store of `data_dir` (`None` = memory only).
    store: Option<Arc<Store>>,
}

impl Farm {
    /// A farm over `clock`, with the store of `config.data_dir` restored into it; returns it
    /// with the jobs whose image must be (re)written ([`Farm::assemble`] them).
    pub(crate) fn open(
        config: MasterConfig,
        clock: Arc<dyn Clock>,
        shutdown: watch::Receiver<bool>,
    ) -> Result<(Arc<Farm>, Vec<JobId>), FarmError> {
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
            shutdown,
            rpc: Arc::default(),
            store,
        });
        Ok((farm, to_assemble))
    }

    pub(crate) fn sched(&self) -> MutexGuard<'_, Scheduler> {
        // A panic while holding the lock is a bug; the data is still consistent enough to
        // report on, so keep serving.
        self.sched.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(crate) fn publish(&self, job: JobId, rows: Option<(u32, u32)>) {
        let _ = self.events.send(Event { job, rows });
    }

    /// True once the master is shutting down.
    pub(crate) fn shutting_down(&self) -> bool {
        *self.shutdown.borrow()
    }

    /// Wake every lease request waiting for work.
    pub(crate) fn wake_workers(&self) {
        self.work.notify_waiters();
    }

    /// Queue a checked submission; durable before acknowledged (stored under the lock, so no
    /// worker can lease from a job that is not on disk yet). Returns its id and view.
    pub(crate) fn submit(&self, sub: Submission) -> Result<(JobId, JobView), FarmError> {
        let (id, view) = {
            let mut s = self.sched();
            let copy = self.store.as_ref().map(|_| sub.clone());
            let id = s.submit(sub)?;
            let view = s.job(id)?;
            if let (Some(store), Some(copy)) = (&self.store, copy)
                && let Err(e) = store.create(id, &copy, view.policy, view.submitted_unix_us)
            {
                let _ = s.cancel(id);
                let _ = s.remove(id);
                return Err(FarmError::Other(format!("storing the job failed: {e}")));
            }
            (id, view)
        };
        tracing::info!(
            "job {id} submitted: {:?} ({}x{}, policy {})",
            view.scene_name,
            view.width,
            view.height,
            match view.rows_per_task {
                0 => view.policy.to_string(),
                n => format!("rows:{n}"),
            }
        );
        self.work.notify_waiters();
        self.publish(id, None);
        Ok((id, view))
    }

    /// Cancel a job (gRPC CancelJob and the dashboard's button): in the scheduler, then
    /// durably in the store (a restarted master keeps it cancelled), then tell watchers.
    pub(crate) async fn cancel(&self, id: JobId) -> Result<JobView, FarmError> {
        let before = self.sched().job(id)?.state;
        let view = self.sched().cancel(id)?;
        if view.state == JobState::Cancelled && !before.is_final() {
            self.store_end(id, JobState::Cancelled, None).await?;
        }
        tracing::info!(
            "job {id} cancelled ({} of {} rows done)",
            view.rows_done,
            view.height
        );
        self.publish(id, None);
        Ok(view)
    }

    /// Store a job's final state with its summary (nothing without a store).
    async fn store_end(
        &self,
        id: JobId,
        state: JobState,
        error: Option<String>,
    ) -> Result<(), FarmError> {
        let Some(store) = &self.store else {
            return Ok(());
        };
        let summary = self.sched().summary(id)?;
        let store = store.clone();
        tokio::task::spawn_blocking(move || {
            store.append_end(id, state, error.as_deref(), Some(summary))
        })
        .await
        .map_err(|e| FarmError::Other(format!("store task panicked: {e}")))?
    }

    /// Store a note on a job (nothing without a store).
    async fn store_note(&self, id: JobId, note: Note) -> Result<(), FarmError> {
        let Some(store) = &self.store else {
            return Ok(());
        };
        let store = store.clone();
        tokio::task::spawn_blocking(move || store.append_note(id, &note))
            .await
            .map_err(|e| FarmError::Other(format!("store task panicked: {e}")))?
    }

    /// Set a job's priority; stored before it is acknowledged. Only new leases follow it.
    pub(crate) async fn set_priority(
        &self,
        id: JobId,
        priority: i32,
    ) -> Result<JobView, FarmError> {
        let view = self.sched().set_priority(id, priority)?;
        self.store_note(id, Note::Priority { priority }).await?;
        self.work.notify_waiters();
        self.publish(id, None);
        Ok(view)
    }

    /// Pause a job (no new leases; leased tasks finish); stored before acknowledged.
    pub(crate) async fn pause(&self, id: JobId) -> Result<JobView, FarmError> {
        let before = self.sched().job(id)?.state;
        let view = self.sched().pause(id)?;
        if before != JobState::Paused && view.state == JobState::Paused {
            self.store_note(id, Note::Paused).await?;
        }
        self.publish(id, None);
        Ok(view)
    }

    /// Resume a paused job; stored before acknowledged.
    pub(crate) async fn resume(&self, id: JobId) -> Result<JobView, FarmError> {
        let before = self.sched().job(id)?.state;
        let view = self.sched().resume(id)?;
        if before == JobState::Paused {
            self.store_note(id, Note::Resumed).await?;
        }
        self.work.notify_waiters();
        self.publish(id, None);
        Ok(view)
    }

    /// Queue again the unfinished rows of a failed or cancelled job (its finished rows
    /// kept); stored before acknowledged. A job whose rows were all in is assembled again.
    pub(crate) async fn retry(self: &Arc<Self>, id: JobId) -> Result<JobView, FarmError> {
        let assemble = self.sched().retry(id)?;
        self.store_note(id, Note::Retried).await?;
        self.work.notify_waiters();
        self.publish(id, None);
        if assemble {
            self.assemble(id).await;
        }
        self.sched().job(id)
    }

    /// Submit a job again: a new job with the scene, settings and meta of `id`.
    pub(crate) fn resubmit(&self, id: JobId) -> Result<(JobId, JobView), FarmError> {
        let sub = self.sched().submission(id)?;
        self.submit(sub)
    }

    /// Remove a final job, from the scheduler and then from the store.
    pub(crate) async fn delete(&self, id: JobId) -> Result<(), FarmError> {
        self.sched().remove(id)?;
        if let Some(store) = &self.store {
            let store = store.clone();
            tokio::task::spawn_blocking(move || store.remove(id))
                .await
                .map_err(|e| FarmError::Other(e.to_string()))??;
        }
        tracing::info!("job {id} deleted");
        self.publish(id, None);
        Ok(())
    }

    /// Remove the final jobs that ended more than `keep` ago, with their files (`serve
    /// --keep-finished`), each logged; returns their ids.
    pub(crate) async fn remove_ended(&self, keep: Duration) -> Vec<JobId> {
        let due = self.sched().ended_before(keep);
        let mut removed = Vec::new();
        for (id, ago) in due {
            match self.delete(id).await {
                Ok(()) => {
                    tracing::info!(
                        "removed job {id}, ended {} s ago (--keep-finished {} s)",
                        ago.as_secs(),
                        keep.as_secs()
                    );
                    removed.push(id);
                }
                Err(e) => tracing::error!("removing job {id}: {e}"),
            }
        }
        removed
    }

    /// Lease the worker a run of up to `max_rows` rows ([`Scheduler::lease_run`]), in row
    /// order; empty = nothing now. Watchers of the run's job are told.
    pub(crate) fn lease_run(
        &self,
        worker: WorkerId,
        max_rows: u32,
    ) -> Result<Vec<Assignment>, FarmError> {
        let run = self.sched().lease_run(worker, max_rows)?;
        if let Some(first) = run.first() {
            self.publish(first.job_id, None);
        }
        self.settle_failures();
        Ok(run)
    }

    /// Extend the worker's leases ([`Scheduler::heartbeat`]); returns the revoked ones.
    pub(crate) fn heartbeat(
        &self,
        worker: WorkerId,
        leases: &[LeaseId],
    ) -> Result<Vec<LeaseId>, FarmError> {
        let revoked = self.sched().heartbeat(worker, leases)?;
        self.settle_failures();
        Ok(revoked)
    }

    /// Jobs the scheduler failed since the last look (a poison task, or no worker able to
    /// render them): each stored as failed with its reason, then announced. Returns at
    /// once; the store writes run on the blocking pool.
    pub(crate) fn settle_failures(&self) {
        let failed: Vec<(JobId, Option<String>, Option<Summary>)> = {
            let mut s = self.sched();
            s.take_failed()
                .into_iter()
                .map(|id| {
                    let error = s.job(id).ok().and_then(|v| v.error);
                    (id, error, s.summary(id).ok())
                })
                .collect()
        };
        for (job, error, summary) in failed {
            tracing::error!(
                "job {job} failed: {:?}",
                error.as_deref().unwrap_or("no reason given")
            );
            self.work.notify_waiters();
            let Some(store) = self.store.clone() else {
                self.publish(job, None);
                continue;
            };
            let events = self.events.clone();
            tokio::task::spawn_blocking(move || {
                if let Err(e) = store.append_end(job, JobState::Failed, error.as_deref(), summary) {
                    tracing::error!("job {job}: store: {e}");
                }
                let _ = events.send(Event { job, rows: None });
            });
        }
    }

    /// Lease a run, waiting up to `wait` (at most [`MAX_LEASE_WAIT`]) for work to appear.
    pub(crate) async fn lease_wait(
        &self,
        worker: WorkerId,
        max_rows: u32,
        wait: Duration,
    ) -> Result<Leased, FarmError> {
        let wait = wait.min(MAX_LEASE_WAIT);
        let deadline = tokio::time::Instant::now() + wait;
        let mut shutdown = self.shutdown.clone();
        loop {
            if *shutdown.borrow() {
                return Ok(Leased::Stop);
            }
            // Register interest before looking, so a submit in between wakes us.
            let notified = self.work.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            let leased = self.lease_run(worker, max_rows)?;
            if !leased.is_empty() {
                return Ok(Leased::Run(leased));
            }
            tokio::select! {
                _ = &mut notified => continue,
                _ = tokio::time::sleep_until(deadline) => return Ok(Leased::NoTask {
                    retry_after: if wait.is_zero() { Duration::from_millis(200) } else { Duration::ZERO },
                }),
                _ = shutdown.changed() => continue,
            }
        }
    }

    /// Hand in a run's pixels (the leases in row order, their pixels concatenated). Durable
    /// before acknowledged: accepted pieces are on disk (in their job's format, as the
    /// scheduler now holds them) before this returns, and held out of every job view until
    /// they are. A job whose last rows came in is assembled.
    pub(crate) async fn complete_run(
        self: &Arc<Self>,
        worker: WorkerId,
        leases: &[LeaseId],
        pixels: &Pixels,
        counters: &Counters,
        report: TaskReport,
    ) -> Result<Handed, FarmError> {
        let (completions, accepted, held, starts) = {
            let mut s = self.sched();
            let pieces: Vec<_> = leases.iter().map(|&l| s.lease_piece(l)).collect();
            let c = s.complete_run(worker, leases, pixels, counters, report)?;
            // A job's start goes to the store with its first stored piece.
            let mut starts: Vec<(JobId, u64)> = Vec::new();
            if self.store.is_some() {
                for c in &c {
                    if let Completion::Accepted { job_id, .. } = *c
                        && let Some(t) = s.take_unstored_start(job_id)
                    {
                        starts.push((job_id, t));
                    }
                }
            }
            // Rows a durable master accepts are held out of every job view until they
            // are on disk (a watcher must never see a row a crash could still lose).
            let mut held: Vec<(JobId, u32)> = Vec::new();
            // The accepted pieces to store, in row order, as the run's tasks.
            let mut accepted: Vec<(JobId, Piece)> = Vec::new();
            if self.store.is_some() {
                for (c, piece) in c.iter().zip(&pieces) {
                    let Completion::Accepted { job_id, y0, y1, .. } = *c else {
                        continue;
                    };
                    if y1 > y0 {
                        s.hold_unstored(job_id, y1 - y0);
                        held.push((job_id, y1 - y0));
                    }
                    if let Some((job, py0, py1, x0, x1)) = *piece
                        && let Some(pixels) = s.piece_pixels(job, (py0, py1, x0, x1))
                    {
                        let piece = Piece {
                            y0: py0,
                            y1: py1,
                            x0,
                            x1,
                            pixels,
                        };
                        accepted.push((job, piece));
                    }
                }
            }
            (c, accepted, held, starts)
        };
        if let Some(store) = &self.store {
            let stored = if accepted.is_empty() {
                Ok(Ok(()))
            } else {
                let store = store.clone();
                tokio::task::spawn_blocking(move || {
                    starts.iter().try_for_each(|&(job, unix_us)| {
                        store.append_note(job, &Note::Started { unix_us })
                    })?;
                    accepted
                        .iter()
                        .try_for_each(|(job, piece)| store.append_piece(*job, piece))
                })
                .await
            };
            {
                let mut s = self.sched();
                for &(job, rows) in &held {
                    s.release_stored(job, rows);
                }
            }
            stored
                .map_err(|e| FarmError::Other(e.to_string()))?
                .map_err(|e| FarmError::Other(format!("storing the result failed: {e}")))?;
        }
        let mut handed = Handed::default();
        for c in completions {
            match c {
                Completion::Accepted {
                    job_id,
                    y0,
                    y1,
                    job_complete,
                } => {
                    handed.accepted += 1;
                    // A row segment that does not finish its row adds no row (y0 == y1).
                    self.publish(job_id, (y1 > y0).then_some((y0, y1)));
                    if job_complete {
                        self.assemble(job_id).await;
                    }
                }
                Completion::Dropped(why) => {
                    if handed.reason.is_empty() {
                        handed.reason = why.to_string();
                    }
                }
            }
        }
        Ok(handed)
    }

    /// A worker gives a lease back (`message` already clipped); a job that fails by it is
    /// stored as failed. Returns the lease's job.
    pub(crate) async fn release(
        &self,
        worker: WorkerId,
        lease: LeaseId,
        reason: ReleaseReason,
        message: &str,
    ) -> Result<JobId, FarmError> {
        let (job, failed) = {
            let mut s = self.sched();
            let job = s.release(worker, lease, reason, message)?;
            let failed = s.take_failed();
            let failed: Vec<(JobId, Option<String>)> = failed
                .into_iter()
                .map(|id| (id, s.job(id).ok().and_then(|v| v.error)))
                .collect();
            (job, failed)
        };
        if reason == ReleaseReason::Failed {
            tracing::warn!("job {job}: worker {worker} failed a task: {message:?}");
        }
        for (id, error) in &failed {
            tracing::error!(
                "job {id} failed: {:?}",
                error.as_deref().unwrap_or("no reason given")
            );
        }
        for (id, error) in failed.iter().cloned() {
            self.store_end(id, JobState::Failed, error).await?;
        }
        for &(id, _) in &failed {
            if id != job {
                self.publish(id, None);
            }
        }
        self.work.notify_waiters();
        self.publish(job, None);
        Ok(job)
    }

    /// Requeue the tasks of expired leases and do the scheduler's upkeep
    /// ([`Scheduler::housekeep`]); store failed jobs, wake waiting workers, tell watchers.
    pub(crate) fn expire_due(&self) {
        let (touched, expired) = {
            let mut s = self.sched();
            let touched = s.expire_due();
            s.housekeep();
            // Also the leases a lease or heartbeat call expired on its way.
            (touched, s.take_expired())
        };
        log_expired(&expired, self.config.scheduler.lease_timeout);
        if !touched.is_empty() {
            self.work.notify_waiters();
            for job in touched {
                self.publish(job, None);
            }
        }
        self.settle_failures();
    }

    /// Write a finished job's image (PNG) and mark it Finished (or Failed).
    pub(crate) async fn assemble(self: &Arc<Self>, job: JobId) {
        let input = self.sched().image_input(job);
        let farm = self.clone();
        let result = tokio::task::spawn_blocking(move || -> Result<_, String> {
            let (w, h, px) = input.map_err(|e| e.to_string())?;
            let png = crate::pixels::encode_png(w, h, &px).map_err(|e| e.to_string())?;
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
        let summary = {
            let mut s = self.sched();
            s.stamp_finished(job);
            s.summary(job).ok()
        };
        let stored = match (&self.store, &result) {
            (Some(store), Ok(_)) => store.append_end(job, JobState::Finished, None, summary),
            (Some(store), Err(e)) => store.append_end(job, JobState::Failed, Some(e), summary),
            (None, _) => Ok(()),
        };
        if let Err(e) = stored {
            tracing::error!("job {job}: store: {e}");
        }
        match &result {
            Ok((Some(path), png)) => tracing::info!(
                "job {job} finished: {} ({} bytes)",
                path.display(),
                png.len()
            ),
            Ok((None, png)) => tracing::info!("job {job} finished ({} bytes of PNG)", png.len()),
            Err(e) => tracing::error!("job {job} failed: its image: {e}"),
        }
        let _ = self.sched().image_written(job, result);
        self.publish(job, None);
    }
}

/// One warning per (worker, job) whose leases expired: who went silent, how many leases.
fn log_expired(expired: &[crate::scheduler::Expired], timeout: Duration) {
    let mut groups: Vec<(&crate::scheduler::Expired, usize)> = Vec::new();
    for e in expired {
        match groups
            .iter_mut()
            .find(|(g, _)| g.worker == e.worker && g.job == e.job)
        {
            Some((_, n)) => *n += 1,
            None => groups.push((e, 1)),
        }
    }
    for (e, n) in groups {
        tracing::warn!(
            "job {}: worker {:?} ({}) sent no heartbeat for {:.1} s: {n} lease{} expired, {} rows go to the others",
            e.job,
            e.worker_name,
            e.worker,
            timeout.as_secs_f64(),
            if n == 1 { "" } else { "s" },
            if n == 1 { "its" } else { "their" },
        );
    }
}

/// Open the store in `dir` and put every stored job back into `sched`; returns the store
/// and the jobs whose image must be (re)written. Problems are printed, never hidden.
fn restore(dir: &std::path::Path, sched: &mut Scheduler) -> Result<(Store, Vec<JobId>), FarmError> {
    let store = Store::open(dir)?;
    let (jobs, unreadable) = store.load()?;
    for bad in unreadable {
        tracing::error!("store: {bad}: left on disk, not loaded");
    }
    let mut to_assemble = Vec::new();
    let (mut restored, mut unfinished, mut rows) = (0u64, 0u64, 0u64);
    for job in jobs {
        let id = job.id;
        if let Some(p) = &job.problem {
            tracing::warn!("store: job {id}: {p}");
        }
        restored += 1;
        unfinished += u64::from(job.end.is_none());
        let finished = matches!(job.end, Some((JobState::Finished, _)));
        let resumes = sched.restore(job)?;
        rows += sched.job(id).map_or(0, |v| u64::from(v.rows_done));
        if resumes {
            let path = store.image_path(id);
            match std::fs::read(&path) {
                Ok(png) if finished => {
                    sched.image_written(id, Ok((Some(path), Arc::new(png))))?;
                }
                _ => to_assemble.push(id),
            }
        }
    }
    tracing::info!(
        "restored {restored} jobs from {} ({unfinished} unfinished, {rows} rows done)",
        dir.display()
    );
    // Job ids are never given twice on this directory.
    sched.start_job_ids_at(store.next_job_id());
    // Ids from this boot never meet a lease or worker id from an earlier one.
    sched.start_ids_at(first_id(std::time::SystemTime::now()));
    Ok((store, to_assemble))
}

/// 2025-01-01T00:00:00Z in milliseconds since the Unix epoch: worker and lease ids count
/// from it.
const ID_EPOCH_MS: u64 = 1_735_689_600_000;

/// The first worker and lease id of a master that boots at `now`: milliseconds since
/// [`ID_EPOCH_MS`] times 4096, so ids from this boot never meet one from an earlier boot
/// (a boot would have to hand out 4096 ids a millisecond to catch up with the next), and
/// stay below 2^53, the largest integer JavaScript (the dashboard, JSON tools) holds
/// exactly, until 2094 (2^41 ms after 2025).
fn first_id(now: std::time::SystemTime) -> u64 {
    let ms = now
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64);
    (ms.saturating_sub(ID_EPOCH_MS).max(1) << 12).min(1 << 53)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scheduler::ManualClock;
    use octofarm_shared::RenderSettings;
    use std::path::PathBuf;

    const W: u32 = 4;
    const H: u32 = 3;

    fn submission() -> Submission {
        let scene =
            format!("v\nfrom 0 0 1\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution {W} {H}\n")
                .into_bytes();
        Submission {
            scene_name: "t.nff".into(),
            scene_hash: octofarm_proto::scene_hash(&scene),
            scene: Arc::new(scene),
            settings: RenderSettings::default(),
            width: W,
            height: H,
            rows_per_task: None,
            output: crate::job::PixelFormat::Rgb8,
            meta: Default::default(),
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("octofarm-farm-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// A farm on `data_dir` (`None` = memory only) and the sender that shuts it down.
    fn open(data_dir: Option<PathBuf>) -> (Arc<Farm>, Vec<JobId>, watch::Sender<bool>) {
        let config = MasterConfig {
            data_dir,
            ..MasterConfig::default()
        };
        let (stop, stopped) = watch::channel(false);
        let (farm, to_assemble) =
            Farm::open(config, Arc::new(ManualClock::default()), stopped).unwrap();
        (farm, to_assemble, stop)
    }

    /// Lease and hand in runs until nothing is left; every pixel of row `y` is `[y / H; 3]`.
    async fn render_all(farm: &Arc<Farm>, worker: WorkerId) -> u32 {
        let mut accepted = 0;
        loop {
            let run = match farm.lease_wait(worker, 2, Duration::ZERO).await.unwrap() {
                Leased::Run(run) => run,
                Leased::NoTask { .. } => return accepted,
                Leased::Stop => panic!("the farm is not shutting down"),
            };
            let leases: Vec<LeaseId> = run.iter().map(|a| a.lease_id).collect();
            let pixels: Vec<[f32; 3]> = run
                .iter()
                .flat_map(|a| (a.y0..a.y1).flat_map(|y| vec![[y as f32 / H as f32; 3]; W as usize]))
                .collect();
            let handed = farm
                .complete_run(
                    worker,
                    &leases,
                    &Pixels::F32(pixels),
                    &Counters::default(),
                    TaskReport::default(),
                )
                .await
                .unwrap();
            assert_eq!(handed.accepted as usize, run.len(), "{}", handed.reason);
            accepted += handed.accepted;
        }
    }

    fn expected_png() -> Vec<u8> {
        let px: Vec<[f32; 3]> = (0..H)
            .flat_map(|y| vec![[y as f32 / H as f32; 3]; W as usize])
            .collect();
        octofarm_shared::image_out::encode_png(W, H, &px).unwrap()
    }

    #[tokio::test]
    async fn submit_lease_complete_assembles_the_image_of_the_rows_handed_in() {
        // Proves: a job submitted to the farm is leased row by row, every run handed in is
        // accepted, and the last one assembles a PNG of exactly the pixels handed in.
        let (farm, to_assemble, _stop) = open(None);
        assert!(to_assemble.is_empty());
        let (id, view) = farm.submit(submission()).unwrap();
        assert_eq!(view.state, JobState::Queued);
        let worker = farm.sched().register("w");
        assert_eq!(render_all(&farm, worker).await, H);
        let view = farm.sched().job(id).unwrap();
        assert_eq!(view.state, JobState::Finished);
        assert_eq!(view.rows_done, H);
        assert_eq!(*farm.sched().image(id).unwrap(), expected_png());
    }

    #[tokio::test]
    async fn a_stored_job_is_on_disk_when_submit_returns_and_its_image_when_complete_returns() {
        // Proves: durable before acknowledged — a farm reopened on the data dir right after
        // submit has the job; reopened after the last result, it has the finished image.
        let dir = tmp("durable");
        let (farm, _, _stop) = open(Some(dir.clone()));
        let (id, _) = farm.submit(submission()).unwrap();
        {
            let (again, _, _stop) = open(Some(dir.clone()));
            let view = again.sched().job(id).unwrap();
            assert_eq!((view.state, view.rows_done), (JobState::Queued, 0));
        }
        let worker = farm.sched().register("w");
        render_all(&farm, worker).await;
        drop(farm);
        let (again, to_assemble, _stop) = open(Some(dir.clone()));
        assert!(to_assemble.is_empty());
        assert_eq!(again.sched().job(id).unwrap().state, JobState::Finished);
        assert_eq!(*again.sched().image(id).unwrap(), expected_png());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[tokio::test]
    async fn cancel_stops_leasing_and_stays_cancelled_after_a_restart() {
        // Proves: a cancelled job hands out no more tasks, its leased rows are refused, and
        // the cancel is stored (a farm reopened on the data dir keeps it cancelled).
        let dir = tmp("cancel");
        let (farm, _, _stop) = open(Some(dir.clone()));
        let (id, _) = farm.submit(submission()).unwrap();
        let worker = farm.sched().register("w");
        let Leased::Run(run) = farm.lease_wait(worker, 1, Duration::ZERO).await.unwrap() else {
            panic!("a queued job has a task");
        };
        assert_eq!(farm.cancel(id).await.unwrap().state, JobState::Cancelled);
        assert!(matches!(
            farm.lease_wait(worker, 1, Duration::ZERO).await.unwrap(),
            Leased::NoTask { .. }
        ));
        let handed = farm
            .complete_run(
                worker,
                &[run[0].lease_id],
                &Pixels::F32(vec![[0.5; 3]; run[0].pixels()]),
                &Counters::default(),
                TaskReport::default(),
            )
            .await
            .unwrap();
        assert_eq!(handed.accepted, 0);
        assert!(!handed.reason.is_empty());
        drop(farm);
        let (again, _, _stop) = open(Some(dir.clone()));
        assert_eq!(again.sched().job(id).unwrap().state, JobState::Cancelled);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[tokio::test]
    async fn ids_controls_and_summaries_survive_a_reopen() {
        // Proves: on a data dir, a deleted newest job's id is not given again after a
        // reopen; a pause and a priority come back as they were; a finished job's summary
        // and instants read the same after the reopen; a retried cancelled job comes back
        // running with its rows.
        let dir = tmp("controls");
        let (farm, _, _stop) = open(Some(dir.clone()));
        let (done_id, _) = farm.submit(submission()).unwrap();
        let worker = farm.sched().register("w");
        render_all(&farm, worker).await;
        let before = farm.sched().job(done_id).unwrap();
        assert!(before.started_unix_us.is_some() && before.finished_unix_us.is_some());
        let (paused, _) = farm.submit(submission()).unwrap();
        farm.pause(paused).await.unwrap();
        farm.set_priority(paused, 7).await.unwrap();
        let (retried, _) = farm.submit(submission()).unwrap();
        let Leased::Run(run) = farm.lease_wait(worker, 1, Duration::ZERO).await.unwrap() else {
            panic!("a task of the retried job");
        };
        assert_eq!(run[0].job_id, retried);
        farm.complete_run(
            worker,
            &[run[0].lease_id],
            &Pixels::Rgb8(vec![0; 3 * run[0].pixels()]),
            &Counters::default(),
            TaskReport::default(),
        )
        .await
        .unwrap();
        farm.cancel(retried).await.unwrap();
        assert_eq!(farm.retry(retried).await.unwrap().state, JobState::Running);
        let (gone, _) = farm.submit(submission()).unwrap();
        farm.cancel(gone).await.unwrap();
        farm.delete(gone).await.unwrap();
        drop(farm);

        let (again, _, _stop) = open(Some(dir.clone()));
        let after = again.sched().job(done_id).unwrap();
        assert_eq!(after.shares, before.shares);
        assert_eq!(after.wall, before.wall);
        assert_eq!(after.counters, before.counters);
        assert_eq!(after.timings, before.timings);
        assert_eq!(after.submitted_unix_us, before.submitted_unix_us);
        assert_eq!(after.started_unix_us, before.started_unix_us);
        assert_eq!(after.finished_unix_us, before.finished_unix_us);
        let p = again.sched().job(paused).unwrap();
        assert_eq!((p.state, p.meta.priority), (JobState::Paused, 7));
        let r = again.sched().job(retried).unwrap();
        assert_eq!((r.state, r.rows_done), (JobState::Running, 1));
        let (next, _) = again.submit(submission()).unwrap();
        assert_eq!(
            next,
            gone + 1,
            "the deleted newest job's id is not given again"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[tokio::test]
    async fn retention_removes_only_jobs_ended_longer_ago_than_kept() {
        // Proves: with a keep of 60 s, a job that ended 61 s ago is removed with its log
        // and image, one that ended 30 s ago and one still queued stay.
        let dir = tmp("retention");
        let clock = ManualClock::default();
        let config = MasterConfig {
            data_dir: Some(dir.clone()),
            ..MasterConfig::default()
        };
        let (_stop, stopped) = watch::channel(false);
        let (farm, _) = Farm::open(config, Arc::new(clock.clone()), stopped).unwrap();
        let worker = farm.sched().register("w");
        let (old, _) = farm.submit(submission()).unwrap();
        render_all(&farm, worker).await;
        clock.advance(Duration::from_secs(31));
        let (recent, _) = farm.submit(submission()).unwrap();
        farm.cancel(recent).await.unwrap();
        let (queued, _) = farm.submit(submission()).unwrap();
        clock.advance(Duration::from_secs(30));
        let log = dir.join("jobs").join(format!("job-{old}.log"));
        assert!(log.exists() && dir.join(format!("job-{old}.png")).exists());
        assert_eq!(farm.remove_ended(Duration::from_secs(60)).await, vec![old]);
        assert!(!log.exists() && !dir.join(format!("job-{old}.png")).exists());
        assert!(farm.sched().job(old).is_err());
        assert!(farm.sched().job(recent).is_ok() && farm.sched().job(queued).is_ok());
        assert!(farm.remove_ended(Duration::from_secs(60)).await.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[tokio::test]
    async fn a_lease_request_answers_stop_once_the_farm_shuts_down() {
        // Proves: a worker waiting for work hears Stop when the master shuts down, not
        // NoTask, and before its wait is up.
        let (farm, _, stop) = open(None);
        let worker = farm.sched().register("w");
        let waiting = {
            let farm = farm.clone();
            tokio::spawn(async move { farm.lease_wait(worker, 1, MAX_LEASE_WAIT).await })
        };
        stop.send(true).unwrap();
        farm.wake_workers();
        assert!(matches!(waiting.await.unwrap().unwrap(), Leased::Stop));
    }

    #[test]
    fn ids_grow_from_boot_to_boot_and_stay_below_javascripts_exact_integers() {
        use std::time::{Duration, UNIX_EPOCH};
        let at = |ms: u64| first_id(UNIX_EPOCH + Duration::from_millis(ms));
        let now = at(1_766_300_000_000); // December 2025
        assert!(now < 1 << 48, "{now} is far below 2^53");
        assert!(
            at(1_766_300_000_001) >= now + 4096,
            "the next millisecond's boot"
        );
        // 2^41 ms after 2025 (the year 2094) is still exact in JavaScript.
        assert!(at(ID_EPOCH_MS + (1 << 41) - 1) < 1 << 53);
        assert!(at(0) >= 1, "a clock before 2025 still gives ids from 1");
    }
}
