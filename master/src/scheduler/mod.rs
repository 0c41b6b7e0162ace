//! The farm's scheduler: tasks, leases, runs, workers — plain synchronous code.
//!
//! Owns: the job queue (highest priority first, then oldest; pause, resume, retry), cutting a job into scanline tasks ([`cut`]), leasing them to
//! workers singly or as runs, lease expiry (with an injected [`Clock`], [`clock`]), dropping
//! late duplicates, keeping a failing worker off a job, assembling pixels, and each job's
//! summary (thesis ch. IV: per-worker rows and busy time, effective utilisation). Must not
//! touch: sockets, tokio, protobuf, parsing, storage or rendering — [`crate::farm`] drives it
//! under one lock, and the gRPC adapters (`grpc`) convert and delegate to that.
//!
//! Job states are in [`crate::job`]. Task states: Pending (in the job's queue) -> Leased (one
//! live lease) -> Done; a lease that expires, is released or fails puts the task back at the
//! front of the queue. A task that keeps taking its workers down, or that no worker can
//! render, fails its job ([`poison`] has the rules and their reasons).
//!
//! Registrations: a worker registers under a name (its host's, by default) and process id;
//! one silent past half the lease timeout when a lease of it expires is *lost*. At most
//! [`KEEP_LOST_PER_NAME`] lost registrations of one name, and none silent for longer than
//! [`FORGET_SILENT_AFTER`], are kept; over [`crate::limits::MAX_REGISTRATIONS`] the longest
//! silent one without a live lease is forgotten at the next register (a forgotten worker
//! hears UnknownWorker and registers again).

pub mod clock;
mod cut;
pub mod poison;

use crate::error::FarmError;
use crate::job::{
    DEFAULT_POLICY, JobId, JobQuery, JobState, JobView, LeaseId, Share, Submission, Summary,
    TaskPolicy, TaskTiming, WorkerId, WorkerView,
};
use crate::pixels::{PixelFormat, PixelSlice, Pixels};
pub use clock::{Clock, ManualClock};
use cut::{cut, requeue};
use octofarm_shared::{Counters, RenderSettings};
use poison::{Blame, LossLog, WorkerFailures};
use std::cmp::Reverse;
use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// Scheduling policy.
#[derive(Debug, Clone)]
pub struct SchedulerConfig {
    /// A lease not extended for this long expires and its task is requeued.
    pub lease_timeout: Duration,
    /// Scanlines per task when a submit does not say; 0 = cut by `policy` instead.
    pub rows_per_task: u32,
    /// How jobs are cut when neither the submit nor `rows_per_task` says.
    pub policy: TaskPolicy,
    /// Failed tasks after which a worker is kept off a job.
    pub max_worker_failures: u32,
    /// Failures of one task after which its job fails.
    pub max_task_failures: u32,
    /// Distinct registrations lost while holding one task (or that failed it) after which
    /// its job fails (`serve --max-task-losses`).
    pub max_task_losses: u32,
}

/// Default [`SchedulerConfig::max_task_losses`]: one lost worker is bad luck, two may be,
/// three on the same task is the task.
pub const DEFAULT_MAX_TASK_LOSSES: u32 = 3;

/// Lost registrations of one name kept for the farm page; older ones are forgotten (their
/// losses stay counted in the jobs and the crash-loop log).
pub const KEEP_LOST_PER_NAME: usize = 3;

/// A registration silent this long, with no live lease, is forgotten.
pub const FORGET_SILENT_AFTER: Duration = poison::CRASH_LOOP_WINDOW;

/// Shortest time since its last call within which a worker counts as live when deciding that
/// no live worker can take a job: an idle worker long-polls for work (up to 5 s a call), so
/// a short lease timeout alone would miss it.
const LIVE_WINDOW_MIN: Duration = Duration::from_secs(10);

impl Default for SchedulerConfig {
    fn default() -> Self {
        SchedulerConfig {
            lease_timeout: Duration::from_secs(10),
            rows_per_task: 0,
            policy: DEFAULT_POLICY,
            max_worker_failures: 3,
            max_task_failures: 5,
            max_task_losses: DEFAULT_MAX_TASK_LOSSES,
        }
    }
}

/// A leased task as handed to a worker.
#[derive(Debug, Clone)]
pub struct Assignment {
    /// The new lease.
    pub lease_id: LeaseId,
    /// Its job.
    pub job_id: JobId,
    /// Scene content hash.
    pub scene_hash: String,
    /// Scene name.
    pub scene_name: String,
    /// The job's settings.
    pub settings: RenderSettings,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// First scanline.
    pub y0: u32,
    /// One past the last scanline.
    pub y1: u32,
    /// First pixel of the row when the task is a row segment (`y1 = y0 + 1`); 0 otherwise.
    pub x0: u32,
    /// One past the segment's last pixel; `width` for whole rows.
    pub x1: u32,
    /// What the job keeps of each pixel (a float output wants float results).
    pub output: PixelFormat,
}

impl Assignment {
    /// Pixels the result must carry.
    pub fn pixels(&self) -> usize {
        (self.y1 - self.y0) as usize * (self.x1 - self.x0) as usize
    }
}

/// Timing a worker reports with a result.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TaskReport {
    /// Time spent rendering the task.
    pub render: Duration,
    /// Time the task sat in the worker's own queue (prefetched) before its render began.
    pub worker_wait: Duration,
}

/// Result of a lease request.
#[derive(Debug, Clone)]
pub enum LeaseOutcome {
    /// Render this.
    Task(Assignment),
    /// Nothing for this worker now.
    NoTask,
}

/// Result of handing in pixels.
#[derive(Debug, Clone, PartialEq)]
pub enum Completion {
    /// The rows went into the image; `job_complete` when they were its last.
    Accepted {
        /// The job the rows belong to.
        job_id: JobId,
        /// First row.
        y0: u32,
        /// One past the last row.
        y1: u32,
        /// All rows are in: the caller must write the image.
        job_complete: bool,
    },
    /// Not used (late duplicate or job no longer running), with why.
    Dropped(&'static str),
}

/// Why a worker gives a lease back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReleaseReason {
    /// The worker is stopping; not held against it.
    Returned,
    /// Rendering failed; counted against the worker.
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum TaskState {
    Pending,
    Leased(LeaseId),
    Done,
}

#[derive(Debug)]
struct Task {
    y0: u32,
    y1: u32,
    /// Row segment `x0..x1` of row `y0` (whole rows: `0..width`).
    x0: u32,
    x1: u32,
    state: TaskState,
    failures: u32,
    /// When it last became ready to lease (cut from a job counts from the submit).
    ready_at: Duration,
    /// Registrations lost while holding it, or that failed it.
    blame: Blame,
}

#[derive(Debug)]
struct Job {
    id: JobId,
    sub: Submission,
    policy: TaskPolicy,
    state: JobState,
    error: Option<String>,
    /// Tasks cut so far, in cutting order (top to bottom, left to right).
    tasks: Vec<Task>,
    /// Requeued task indices waiting for a worker (leased before anything new is cut).
    pending: VecDeque<usize>,
    /// The first pixel not yet cut into a task: row `cut_y`, column `cut_x`.
    cut_y: u32,
    cut_x: u32,
    /// Pixels done per row; a row is finished when it reaches `width`.
    row_px_done: Vec<u32>,
    /// Accepted tasks' timings.
    timings: Vec<TaskTiming>,
    /// The image so far, in the job's output format (row-major).
    pixels: Pixels,
    rows_done: u32,
    /// Rows of `rows_done` accepted but not yet on disk (a durable master
    /// stores them after `complete_run`): views leave them out, so no client
    /// ever sees a row that a crash could still lose.
    rows_unstored: u32,
    counters: Counters,
    shares: BTreeMap<WorkerId, Share>,
    /// Each worker's failed tasks of this job.
    failures: HashMap<WorkerId, WorkerFailures>,
    banned: HashSet<WorkerId>,
    /// Registrations lost while holding a task of it, by name (bounded, [`poison::tally`]).
    lost: BTreeMap<String, u32>,
    submitted_at: Duration,
    first_lease_at: Option<Duration>,
    last_row_at: Option<Duration>,
    /// T(N) carried over from a stored summary (a restored job), added to this run's.
    wall_before: Duration,
    /// Submit time, microseconds since the Unix epoch.
    submitted_unix_us: u64,
    /// First lease, microseconds since the Unix epoch.
    started_unix_us: Option<u64>,
    /// Whether the store has the start time (the farm stores it with the first piece).
    start_stored: bool,
    /// Final state reached, microseconds since the Unix epoch.
    finished_unix_us: Option<u64>,
    /// Its stored log is corrupt: it stays failed (no retry).
    corrupt: bool,
    late_results: u32,
    expired_leases: u32,
    failed_tasks: u32,
    image_path: Option<PathBuf>,
    png: Option<Arc<Vec<u8>>>,
}

#[derive(Debug)]
struct Lease {
    job: JobId,
    task: usize,
    worker: WorkerId,
    expires: Duration,
    /// When it was issued.
    leased_at: Duration,
    /// The first lease of the run it was issued in (its own id when alone): a worker renders
    /// its runs in the order it leased them.
    run: LeaseId,
    /// False once expired, released, revoked or completed: kept to recognise late results.
    live: bool,
}

#[derive(Debug)]
struct Worker {
    name: String,
    /// Last lease, heartbeat or result (guided policies count live workers).
    last_seen: Duration,
    /// Render threads it registered with (0 = not told); for the dashboard.
    threads: u32,
    /// When it registered; the dashboard's busy share counts from here.
    registered_at: Duration,
    /// Its process id (0 = not told).
    pid: u32,
    /// Once lost: the run it is blamed for (the first it had not handed in); cleared when it
    /// calls again.
    lost: Option<LeaseId>,
}

/// A run is at most 1/`RUN_SHARE` of the rows left per other live worker
/// ([`Scheduler::lease_run`]). Simulated (`octofarm simulate sweep`, LAN, rows:1, runs of up to
/// 8 rows): with 2 (runs as long as half a share), table6-500sph at 2048 x 2048 fell from
/// 91.7 % EU at 64 workers (one task a message) to 33.2 %: 32 workers entering its band of
/// 49 ms rows with 8-row runs; with 16, no point of the balls-4 and table6 sweeps (512 and
/// 2048, 1-1024 workers) is below one task a message, and the small farms gain (table6 512,
/// one worker, 89.1 -> 97.8 %: fewer messages on a one-core master).
const RUN_SHARE: u32 = 16;

/// The scheduler. Every method takes the time from its clock; none blocks.
pub struct Scheduler {
    config: SchedulerConfig,
    clock: Arc<dyn Clock>,
    jobs: BTreeMap<JobId, Job>,
    /// Every lease issued (dead ones kept to recognise late results).
    leases: HashMap<LeaseId, Lease>,
    /// Ids of the live leases only, so expiry and listings cost O(live), not O(history).
    live: HashSet<LeaseId>,
    workers: HashMap<WorkerId, Worker>,
    /// Lost registrations by name, for the crash-loop warning.
    loss_log: LossLog,
    /// Jobs failed since the last [`Scheduler::take_failed`] (the farm stores them).
    failed: Vec<JobId>,
    next_job: JobId,
    next_worker: WorkerId,
    next_lease: LeaseId,
    /// Leases expired since [`Scheduler::take_expired`] last ran, for the master's log (at
    /// most [`MAX_EXPIRED_KEPT`]; the count goes on in each job's `expired_leases`).
    expired: Vec<Expired>,
}

/// Expired leases kept for the log between two [`Scheduler::take_expired`] calls.
pub const MAX_EXPIRED_KEPT: usize = 1024;

/// A lease that expired without a heartbeat, as the master logs it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Expired {
    /// Its job.
    pub job: JobId,
    /// The worker that held it.
    pub worker: WorkerId,
    /// That worker's name.
    pub worker_name: String,
}

impl Scheduler {
    /// An empty farm.
    pub fn new(config: SchedulerConfig, clock: Arc<dyn Clock>) -> Self {
        Scheduler {
            config,
            clock,
            jobs: BTreeMap::new(),
            leases: HashMap::new(),
            live: HashSet::new(),
            workers: HashMap::new(),
            loss_log: LossLog::default(),
            failed: Vec::new(),
            next_job: 1,
            next_worker: 1,
            next_lease: 1,
            expired: Vec::new(),
        }
    }

    /// The leases expired since the last call (at most [`MAX_EXPIRED_KEPT`]), oldest first.
    pub fn take_expired(&mut self) -> Vec<Expired> {
        std::mem::take(&mut self.expired)
    }

    /// The policy in force.
    pub fn config(&self) -> &SchedulerConfig {
        &self.config
    }

    /// Queue a job (behind the others of its priority); it is cut into tasks as it is leased.
    pub fn submit(&mut self, sub: Submission) -> Result<JobId, FarmError> {
        if sub.width == 0 || sub.height == 0 {
            return Err(FarmError::InvalidSettings(format!(
                "image size {}x{} is empty",
                sub.width, sub.height
            )));
        }
        let policy = match sub.rows_per_task.filter(|&r| r > 0) {
            Some(n) => TaskPolicy::Rows(n),
            None if self.config.rows_per_task > 0 => TaskPolicy::Rows(self.config.rows_per_task),
            None => self.config.policy,
        };
        let id = self.next_job;
        self.next_job += 1;
        let pixels = Pixels::black(sub.output, sub.width as usize * sub.height as usize);
        self.jobs.insert(
            id,
            Job {
                id,
                pending: VecDeque::new(),
                tasks: Vec::new(),
                cut_y: 0,
                cut_x: 0,
                row_px_done: vec![0; sub.height as usize],
                timings: Vec::new(),
                policy,
                state: JobState::Queued,
                error: None,
                pixels,
                rows_done: 0,
                rows_unstored: 0,
                counters: Counters::default(),
                shares: BTreeMap::new(),
                failures: HashMap::new(),
                banned: HashSet::new(),
                lost: BTreeMap::new(),
                submitted_at: self.clock.now(),
                first_lease_at: None,
                last_row_at: None,
                wall_before: Duration::ZERO,
                submitted_unix_us: self.clock.unix_now_us(),
                started_unix_us: None,
                start_stored: false,
                finished_unix_us: None,
                corrupt: false,
                late_results: 0,
                expired_leases: 0,
                failed_tasks: 0,
                image_path: None,
                png: None,
                sub,
            },
        );
        Ok(id)
    }

    /// A worker joins; returns its id.
    pub fn register(&mut self, name: &str) -> WorkerId {
        self.register_with(name, 0)
    }

    /// A worker joins with its process id (0 = unknown); returns its id. At
    /// [`crate::limits::MAX_REGISTRATIONS`] the longest silent registration without a live
    /// lease is forgotten first.
    pub fn register_with(&mut self, name: &str, pid: u32) -> WorkerId {
        if self.workers.len() >= crate::limits::MAX_REGISTRATIONS {
            let holding: HashSet<WorkerId> = self
                .live
                .iter()
                .filter_map(|l| self.leases.get(l))
                .map(|l| l.worker)
                .collect();
            if let Some(&oldest) = self
                .workers
                .iter()
                .filter(|(id, _)| !holding.contains(id))
                .min_by_key(|(id, w)| (w.last_seen, **id))
                .map(|(id, _)| id)
            {
                self.workers.remove(&oldest);
            }
        }
        let id = self.next_worker;
        self.next_worker += 1;
        self.workers.insert(
            id,
            Worker {
                name: name.to_string(),
                last_seen: self.clock.now(),
                threads: 0,
                registered_at: self.clock.now(),
                pid,
                lost: None,
            },
        );
        id
    }

    /// A registration as reasons name it ([`poison::label`]).
    fn label(&self, worker: WorkerId) -> String {
        match self.workers.get(&worker) {
            Some(w) => poison::label(&w.name, w.pid),
            None => format!("worker {worker}"),
        }
    }

    fn known_worker(&self, worker: WorkerId) -> Result<&Worker, FarmError> {
        self.workers
            .get(&worker)
            .ok_or(FarmError::UnknownWorker(worker))
    }

    /// Note that a worker called (it counts as live for the lease timeout; a lost one is
    /// back).
    fn seen(&mut self, worker: WorkerId) {
        let now = self.clock.now();
        if let Some(w) = self.workers.get_mut(&worker) {
            w.last_seen = now;
            w.lost = None;
        }
    }

    /// Workers that called within the lease timeout (at least 1): the `W` of the policies.
    pub fn live_workers(&self) -> u32 {
        let now = self.clock.now();
        let n = self
            .workers
            .values()
            .filter(|w| now.saturating_sub(w.last_seen) <= self.config.lease_timeout)
            .count();
        (n as u32).max(1)
    }

    /// Record the render threads a worker registered with (shown on the dashboard).
    pub fn set_worker_threads(&mut self, worker: WorkerId, threads: u32) {
        if let Some(w) = self.workers.get_mut(&worker) {
            w.threads = threads;
        }
    }

    /// Read-only snapshots of every registered worker, by id (the dashboard's farm page).
    pub fn workers(&self) -> Vec<WorkerView> {
        let now = self.clock.now();
        let mut views: Vec<WorkerView> = self
            .workers
            .iter()
            .map(|(&id, w)| {
                let mut leases: Vec<(JobId, u32, u32)> = self
                    .live
                    .iter()
                    .filter_map(|l| self.leases.get(l))
                    .filter(|l| l.worker == id)
                    .filter_map(|l| {
                        let t = self.jobs.get(&l.job)?.tasks.get(l.task)?;
                        Some((l.job, t.y0, t.y1))
                    })
                    .collect();
                leases.sort_unstable();
                let (mut rows, mut busy) = (0u64, Duration::ZERO);
                for share in self.jobs.values().filter_map(|j| j.shares.get(&id)) {
                    rows += u64::from(share.rows);
                    busy += share.busy;
                }
                WorkerView {
                    id,
                    name: w.name.clone(),
                    pid: w.pid,
                    threads: w.threads,
                    live: now.saturating_sub(w.last_seen) <= self.config.lease_timeout,
                    leases,
                    rows,
                    busy,
                    registered_for: now.saturating_sub(w.registered_at),
                    last_seen_ago: now.saturating_sub(w.last_seen),
                }
            })
            .collect();
        views.sort_unstable_by_key(|v| v.id);
        views
    }

    /// Lease the next task this worker may take from the job of highest priority (the
    /// oldest among equals), or nothing. Paused jobs give none.
    pub fn lease(&mut self, worker: WorkerId) -> Result<LeaseOutcome, FarmError> {
        self.known_worker(worker)?;
        self.seen(worker);
        self.expire_due();
        let now = self.clock.now();
        let unix_now = self.clock.unix_now_us();
        let live = self.live_workers();
        let Some(job) = self
            .jobs
            .values_mut()
            .filter(|j| {
                matches!(j.state, JobState::Queued | JobState::Running)
                    && (!j.pending.is_empty() || j.cut_y < j.sub.height)
                    && !j.banned.contains(&worker)
            })
            .max_by_key(|j| (j.sub.meta.priority, Reverse(j.id)))
        else {
            return Ok(LeaseOutcome::NoTask);
        };
        let Some(task_ix) = job.pending.pop_front().or_else(|| cut(job, live)) else {
            return Ok(LeaseOutcome::NoTask);
        };
        let lease_id = self.next_lease;
        self.next_lease += 1;
        job.state = JobState::Running;
        job.first_lease_at.get_or_insert(now);
        job.started_unix_us.get_or_insert(unix_now);
        let task = &mut job.tasks[task_ix];
        task.state = TaskState::Leased(lease_id);
        self.leases.insert(
            lease_id,
            Lease {
                job: job.id,
                task: task_ix,
                worker,
                expires: now + self.config.lease_timeout,
                leased_at: now,
                run: lease_id,
                live: true,
            },
        );
        self.live.insert(lease_id);
        Ok(LeaseOutcome::Task(Assignment {
            lease_id,
            job_id: job.id,
            scene_hash: job.sub.scene_hash.clone(),
            scene_name: job.sub.scene_name.clone(),
            settings: job.sub.settings.clone(),
            width: job.sub.width,
            height: job.sub.height,
            y0: task.y0,
            y1: task.y1,
            x0: task.x0,
            x1: task.x1,
            output: job.sub.output,
        }))
    }

    /// Lease a run: the next task as [`Scheduler::lease`], then, while the run stays within
    /// `max_rows` rows, further tasks of the same job whose rows follow it directly (each
    /// with its own lease). Runs are made only of whole-row tasks cut fresh from the job
    /// (a requeued task goes alone), and, with other live workers, at most `max(1, rows
    /// left / (RUN_SHARE x other live workers))` rows long, so a job's last rows, and a band
    /// of expensive rows on a wide farm, still spread over the workers (a lone worker leaves
    /// nobody short). Empty: nothing now.
    pub fn lease_run(
        &mut self,
        worker: WorkerId,
        max_rows: u32,
    ) -> Result<Vec<Assignment>, FarmError> {
        let LeaseOutcome::Task(first) = self.lease(worker)? else {
            return Ok(Vec::new());
        };
        // The other live workers, whom a long run could leave without work.
        let others = self.live_workers().saturating_sub(1);
        let mut run = vec![first];
        loop {
            let last = run.last().expect("the run has its first task");
            let rows: u32 = run.iter().map(|a| a.y1 - a.y0).sum();
            let Some(job) = self.jobs.get(&last.job_id) else {
                break;
            };
            let next_rows = match job.policy {
                TaskPolicy::Rows(n) => n.max(1),
                _ => break,
            };
            // The rows left when the run began (those cut for it included).
            let left = job.sub.height - job.cut_y + rows;
            let cap = match others {
                0 => max_rows,
                n => max_rows.min((left / (RUN_SHARE * n)).max(1)),
            };
            let follows = job.pending.is_empty()
                && job.cut_x == 0
                && job.cut_y == last.y1
                && job.cut_y < job.sub.height
                && (last.x0, last.x1) == (0, job.sub.width);
            if !follows || rows + next_rows.min(job.sub.height - job.cut_y) > cap {
                break;
            }
            match self.lease(worker)? {
                LeaseOutcome::Task(a) => {
                    if let Some(l) = self.leases.get_mut(&a.lease_id) {
                        l.run = run[0].lease_id;
                    }
                    run.push(a)
                }
                LeaseOutcome::NoTask => break,
            }
        }
        Ok(run)
    }

    /// Extend the worker's live leases among `leases`; returns those that are not (revoked).
    pub fn heartbeat(
        &mut self,
        worker: WorkerId,
        leases: &[LeaseId],
    ) -> Result<Vec<LeaseId>, FarmError> {
        self.known_worker(worker)?;
        self.seen(worker);
        self.expire_due();
        let expires = self.clock.now() + self.config.lease_timeout;
        let mut revoked = Vec::new();
        for id in leases {
            match self.leases.get_mut(id) {
                Some(l) if l.live && l.worker == worker => l.expires = expires,
                _ => revoked.push(*id),
            }
        }
        Ok(revoked)
    }

    /// Put expired leases' tasks back in their queues; returns the jobs touched. A
    /// registration silent for half the lease timeout or more when its lease expires is
    /// lost, and blamed for the first run it had not handed in (the one it was rendering,
    /// or had just rendered): that run's tasks count it, and a task lost on
    /// `max_task_losses` distinct registrations fails its job. Its other leases go back
    /// without blame, as do leases of a worker still calling (a lost reply, not a loss).
    pub fn expire_due(&mut self) -> Vec<JobId> {
        let now = self.clock.now();
        let mut touched = Vec::new();
        let due: Vec<LeaseId> = self
            .live
            .iter()
            .filter(|id| self.leases.get(id).is_some_and(|l| l.expires <= now))
            .copied()
            .collect();
        // Mark the newly lost registrations while every lease of theirs is still live.
        let mut lost_now: Vec<WorkerId> = due
            .iter()
            .filter_map(|id| self.leases.get(id))
            .map(|l| l.worker)
            .collect();
        lost_now.sort_unstable();
        lost_now.dedup();
        for worker in lost_now {
            self.mark_lost(worker, now);
        }
        let mut to_fail = Vec::new();
        for id in due {
            self.live.remove(&id);
            let Some(lease) = self.leases.get_mut(&id) else {
                continue;
            };
            lease.live = false;
            let (job_id, task_ix, worker, run) = (lease.job, lease.task, lease.worker, lease.run);
            let blamed = self
                .workers
                .get(&worker)
                .is_some_and(|w| w.lost == Some(run));
            let label = self.label(worker);
            if let Some(job) = self.jobs.get_mut(&job_id) {
                job.expired_leases += 1;
                if self.expired.len() < MAX_EXPIRED_KEPT {
                    self.expired.push(Expired {
                        job: job_id,
                        worker,
                        worker_name: self
                            .workers
                            .get(&worker)
                            .map(|w| w.name.clone())
                            .unwrap_or_default(),
                    });
                }
                requeue(job, task_ix, id, now);
                touched.push(job.id);
                let task = &mut job.tasks[task_ix];
                if blamed
                    && task.state != TaskState::Done
                    && !job.state.is_final()
                    && task.blame.lost(worker, label) >= self.config.max_task_losses as usize
                {
                    let rows = poison::rows(task.y0, task.y1, task.x0, task.x1, job.sub.width);
                    to_fail.push((job_id, task.blame.lost_reason(&rows)));
                }
            }
        }
        for (job, reason) in to_fail {
            self.fail(job, reason);
        }
        touched.sort_unstable();
        touched.dedup();
        touched
    }

    /// If `worker` is silent for half the lease timeout or more and not yet lost, mark it
    /// lost, blamed for its first live run; count it in that run's job and the loss log,
    /// and forget the oldest lost registrations of its name past [`KEEP_LOST_PER_NAME`].
    fn mark_lost(&mut self, worker: WorkerId, now: Duration) {
        let Some(w) = self.workers.get(&worker) else {
            return;
        };
        if w.lost.is_some() || now.saturating_sub(w.last_seen) < self.config.lease_timeout / 2 {
            return;
        }
        let Some((run, job)) = self
            .live
            .iter()
            .filter_map(|id| self.leases.get(id))
            .filter(|l| l.worker == worker)
            .map(|l| (l.run, l.job))
            .min()
        else {
            return;
        };
        let name = w.name.clone();
        if let Some(w) = self.workers.get_mut(&worker) {
            w.lost = Some(run);
        }
        if let Some(j) = self.jobs.get_mut(&job) {
            poison::tally(&mut j.lost, &name);
        }
        self.loss_log.record(&name, now);
        let mut lost: Vec<(Duration, WorkerId)> = self
            .workers
            .iter()
            .filter(|(_, w)| w.lost.is_some() && w.name == name)
            .map(|(&id, w)| (w.last_seen, id))
            .collect();
        if lost.len() > KEEP_LOST_PER_NAME {
            lost.sort_unstable();
            let holding = self.holding();
            for &(_, id) in &lost[..lost.len() - KEEP_LOST_PER_NAME] {
                if id != worker && !holding.contains(&id) {
                    self.workers.remove(&id);
                }
            }
        }
    }

    /// Workers holding a live lease.
    fn holding(&self) -> HashSet<WorkerId> {
        self.live
            .iter()
            .filter_map(|l| self.leases.get(l))
            .map(|l| l.worker)
            .collect()
    }

    /// Fail a job that is not final yet with `reason`: its queue emptied, its leases
    /// revoked, and it noted for [`Scheduler::take_failed`].
    fn fail(&mut self, job_id: JobId, reason: String) {
        let Some(job) = self.jobs.get_mut(&job_id) else {
            return;
        };
        if job.state.is_final() {
            return;
        }
        job.state = JobState::Failed;
        job.finished_unix_us = Some(self.clock.unix_now_us());
        job.error = Some(reason);
        job.pending.clear();
        self.revoke_job_leases(job_id);
        self.failed.push(job_id);
    }

    /// Jobs that failed since the last call, for the farm to store and announce.
    pub fn take_failed(&mut self) -> Vec<JobId> {
        std::mem::take(&mut self.failed)
    }

    /// Periodic upkeep (the farm's ticker): forget registrations silent for
    /// [`FORGET_SILENT_AFTER`] without a live lease, and fail jobs that every live worker
    /// is kept off.
    pub fn housekeep(&mut self) {
        let now = self.clock.now();
        let holding = self.holding();
        self.workers.retain(|id, w| {
            holding.contains(id) || now.saturating_sub(w.last_seen) <= FORGET_SILENT_AFTER
        });
        let banned: Vec<JobId> = self
            .jobs
            .values()
            .filter(|j| !j.banned.is_empty() && !j.state.is_final())
            .map(|j| j.id)
            .collect();
        for job in banned {
            self.fail_if_unservable(job);
        }
    }

    /// Fail the job if there are live workers, every one of them is kept off it by its
    /// failures, and no other worker holds a lease of it.
    fn fail_if_unservable(&mut self, job_id: JobId) {
        let now = self.clock.now();
        let window = self.config.lease_timeout.max(LIVE_WINDOW_MIN);
        let Some(job) = self.jobs.get(&job_id) else {
            return;
        };
        let mut live: Vec<WorkerId> = self
            .workers
            .iter()
            .filter(|(_, w)| now.saturating_sub(w.last_seen) <= window)
            .map(|(&id, _)| id)
            .collect();
        let rendering = self
            .live
            .iter()
            .filter_map(|l| self.leases.get(l))
            .any(|l| l.job == job_id && !job.banned.contains(&l.worker));
        if live.is_empty() || rendering || live.iter().any(|w| !job.banned.contains(w)) {
            return;
        }
        live.sort_unstable();
        let reason = poison::unservable_reason(live.iter().filter_map(|w| job.failures.get(w)));
        self.fail(job_id, reason);
    }

    /// Names that lost registrations in the last [`poison::CRASH_LOOP_WINDOW`], with how
    /// many, by name; [`poison::CRASH_LOOP_LOSSES`] or more is a crash loop.
    pub fn lost_registrations(&self) -> Vec<(String, u32)> {
        self.loss_log.recent(self.clock.now())
    }

    /// Hand in a task's pixels with its render time only. Errors leave the image untouched.
    pub fn complete<'p>(
        &mut self,
        worker: WorkerId,
        lease_id: LeaseId,
        pixels: impl Into<PixelSlice<'p>>,
        counters: &Counters,
        busy: Duration,
    ) -> Result<Completion, FarmError> {
        let report = TaskReport {
            render: busy,
            worker_wait: Duration::ZERO,
        };
        self.complete_timed(worker, lease_id, pixels, counters, report)
    }

    /// Hand in a task's pixels with the worker's timing. Errors leave the image untouched.
    /// A segment that does not finish its row is `Accepted` with `y0 == y1` (no new row).
    /// Float pixels for an 8-bit job are quantised as the PNG writer quantises them.
    pub fn complete_timed<'p>(
        &mut self,
        worker: WorkerId,
        lease_id: LeaseId,
        pixels: impl Into<PixelSlice<'p>>,
        counters: &Counters,
        report: TaskReport,
    ) -> Result<Completion, FarmError> {
        let pixels = pixels.into();
        let busy = report.render;
        let worker_name = self.known_worker(worker)?.name.clone();
        self.seen(worker);
        let now = self.clock.now();
        let lease = self
            .leases
            .get_mut(&lease_id)
            .ok_or(FarmError::UnknownLease(lease_id))?;
        if lease.worker != worker {
            return Err(FarmError::NotYourLease { lease: lease_id });
        }
        let job = self
            .jobs
            .get_mut(&lease.job)
            .ok_or(FarmError::UnknownJob(lease.job))?;
        let task_ix = lease.task;
        let leased_at = lease.leased_at;
        let t = &job.tasks[task_ix];
        let (y0, y1, x0, x1, ready_at) = (t.y0, t.y1, t.x0, t.x1, t.ready_at);
        let expected = (y1 - y0) as usize * (x1 - x0) as usize;
        if pixels.len() != expected {
            return Err(FarmError::WrongLength {
                expected,
                got: pixels.len(),
            });
        }
        pixels.check_into(job.pixels.format())?;
        lease.live = false;
        self.live.remove(&lease_id);
        if job.tasks[task_ix].state == TaskState::Done {
            job.late_results += 1;
            return Ok(Completion::Dropped(
                "late duplicate: the task is already done",
            ));
        }
        // A paused job takes the results of the tasks it had leased.
        if !matches!(job.state, JobState::Running | JobState::Paused) {
            return Ok(Completion::Dropped("the job is no longer running"));
        }
        // A late result for a requeued (or re-leased) task is still the right pixels:
        // take it and revoke whoever holds the task now.
        if let TaskState::Leased(other) = job.tasks[task_ix].state
            && other != lease_id
            && let Some(o) = self.leases.get_mut(&other)
        {
            o.live = false;
            self.live.remove(&other);
        }
        job.pending.retain(|&t| t != task_ix);
        job.tasks[task_ix].state = TaskState::Done;
        let w = job.sub.width as usize;
        let first = y0 as usize * w + x0 as usize;
        job.pixels.write(first, pixels)?;
        // Rows this task finished (a segment finishes its row only with the row's last piece).
        let mut finished = (y1, y0);
        for y in y0..y1 {
            let done = &mut job.row_px_done[y as usize];
            *done += x1 - x0;
            if *done == job.sub.width {
                finished = (finished.0.min(y), finished.1.max(y + 1));
            }
        }
        let (y0, y1) = if finished.0 < finished.1 {
            finished
        } else {
            (y0, y0)
        };
        job.rows_done += y1 - y0;
        job.counters.merge(counters);
        job.last_row_at = Some(now);
        let lease_to_complete = now.saturating_sub(leased_at);
        job.timings.push(TaskTiming {
            worker_id: worker,
            y0: job.tasks[task_ix].y0,
            y1: job.tasks[task_ix].y1,
            x0,
            x1,
            leased_at: leased_at.saturating_sub(job.first_lease_at.unwrap_or(leased_at)),
            queue_wait: leased_at.saturating_sub(ready_at),
            render: report.render,
            worker_wait: report.worker_wait,
            transfer: lease_to_complete
                .saturating_sub(report.render)
                .saturating_sub(report.worker_wait),
        });
        let share = job.shares.entry(worker).or_insert_with(|| Share {
            worker_id: worker,
            name: worker_name,
            ..Share::default()
        });
        share.rows += y1 - y0;
        share.pixels +=
            u64::from(x1 - x0) * u64::from(job.tasks[task_ix].y1 - job.tasks[task_ix].y0);
        share.tasks += 1;
        share.busy += busy;
        let job_complete = job.rows_done == job.sub.height;
        if job_complete {
            job.state = JobState::Assembling;
        }
        Ok(Completion::Accepted {
            job_id: job.id,
            y0,
            y1,
            job_complete,
        })
    }

    /// Hand in a run (leases in row order, each one's rows directly after the previous
    /// one's, whole rows of one job, all this worker's) with the pixels of all its rows.
    /// Checked as a whole first: a bad run changes nothing. Then each task is completed on
    /// its own ([`Scheduler::complete_timed`]: late duplicates dropped, the rest accepted);
    /// the counters go with the first, render time is shared by rows.
    pub fn complete_run<'p>(
        &mut self,
        worker: WorkerId,
        leases: &[LeaseId],
        pixels: impl Into<PixelSlice<'p>>,
        counters: &Counters,
        report: TaskReport,
    ) -> Result<Vec<Completion>, FarmError> {
        let pixels = pixels.into();
        if leases.is_empty() {
            return Err(FarmError::BadRun("no lease handed in".into()));
        }
        if leases.len() == 1 {
            return Ok(vec![
                self.complete_timed(worker, leases[0], pixels, counters, report)?,
            ]);
        }
        self.known_worker(worker)?;
        let mut pieces = Vec::with_capacity(leases.len());
        for (i, &id) in leases.iter().enumerate() {
            let lease = self.leases.get(&id).ok_or(FarmError::UnknownLease(id))?;
            if lease.worker != worker {
                return Err(FarmError::NotYourLease { lease: id });
            }
            if leases[..i].contains(&id) {
                return Err(FarmError::BadRun(format!("lease {id} is in the run twice")));
            }
            let job = self
                .jobs
                .get(&lease.job)
                .ok_or(FarmError::UnknownJob(lease.job))?;
            let t = &job.tasks[lease.task];
            if (t.x0, t.x1) != (0, job.sub.width) {
                return Err(FarmError::BadRun(format!(
                    "lease {id} is a row segment: a run is whole rows"
                )));
            }
            if let Some(&(prev_job, _, prev_y1)) = pieces.last()
                && (prev_job != lease.job || prev_y1 != t.y0)
            {
                return Err(FarmError::BadRun(format!(
                    "lease {id} (job {}, rows {}..{}) does not follow the run's rows (job {prev_job}, up to row {prev_y1})",
                    lease.job, t.y0, t.y1
                )));
            }
            pieces.push((lease.job, t.y0, t.y1));
        }
        let width = self.jobs[&pieces[0].0].sub.width as usize;
        let rows: u32 = pieces.iter().map(|&(_, y0, y1)| y1 - y0).sum();
        let expected = rows as usize * width;
        if pixels.len() != expected {
            return Err(FarmError::WrongLength {
                expected,
                got: pixels.len(),
            });
        }
        pixels.check_into(self.jobs[&pieces[0].0].pixels.format())?;
        let mut out = Vec::with_capacity(leases.len());
        let mut at = 0;
        let none = Counters::default();
        // The run's counters go in with its first accepted task.
        let mut unmerged = Some(counters);
        for (&id, &(_, y0, y1)) in leases.iter().zip(&pieces) {
            let n = (y1 - y0) as usize * width;
            // Each task's share of the band's render; the rest of it the task waited.
            let render = report.render * (y1 - y0) / rows;
            let share = TaskReport {
                render,
                worker_wait: report.worker_wait + (report.render - render),
            };
            let c = unmerged.unwrap_or(&none);
            let done = self.complete_timed(worker, id, pixels.range(at..at + n), c, share)?;
            if matches!(done, Completion::Accepted { .. }) {
                unmerged = None;
            }
            out.push(done);
            at += n;
        }
        Ok(out)
    }

    /// Give a lease back without a result.
    pub fn release(
        &mut self,
        worker: WorkerId,
        lease_id: LeaseId,
        reason: ReleaseReason,
        message: &str,
    ) -> Result<JobId, FarmError> {
        self.known_worker(worker)?;
        let now = self.clock.now();
        let lease = self
            .leases
            .get_mut(&lease_id)
            .ok_or(FarmError::UnknownLease(lease_id))?;
        if lease.worker != worker {
            return Err(FarmError::NotYourLease { lease: lease_id });
        }
        let job_id = lease.job;
        if !lease.live {
            return Ok(job_id);
        }
        lease.live = false;
        self.live.remove(&lease_id);
        let task_ix = lease.task;
        let Some(job) = self.jobs.get_mut(&job_id) else {
            return Ok(job_id);
        };
        requeue(job, task_ix, lease_id, now);
        if reason == ReleaseReason::Failed {
            let label = match self.workers.get(&worker) {
                Some(w) => poison::label(&w.name, w.pid),
                None => format!("worker {worker}"),
            };
            let t = &job.tasks[task_ix];
            let rows = poison::rows(t.y0, t.y1, t.x0, t.x1, job.sub.width);
            job.failed_tasks += 1;
            let fails = job
                .failures
                .entry(worker)
                .or_insert_with(|| WorkerFailures {
                    count: 0,
                    label: label.clone(),
                    rows: String::new(),
                    message: String::new(),
                });
            fails.count += 1;
            fails.rows = rows.clone();
            fails.message = message.to_string();
            let banned_now =
                fails.count >= self.config.max_worker_failures && job.banned.insert(worker);
            let task = &mut job.tasks[task_ix];
            task.failures += 1;
            let distinct = task.blame.failed(worker, label, message);
            let reason = if distinct >= self.config.max_task_losses as usize {
                Some(task.blame.failed_reason(&rows, None))
            } else if task.failures >= self.config.max_task_failures {
                Some(task.blame.failed_reason(&rows, Some(task.failures)))
            } else {
                None
            };
            match reason {
                Some(reason) => self.fail(job_id, reason),
                None if banned_now => self.fail_if_unservable(job_id),
                None => {}
            }
        }
        Ok(job_id)
    }

    fn revoke_job_leases(&mut self, job: JobId) {
        let ids: Vec<LeaseId> = self
            .live
            .iter()
            .filter(|id| self.leases.get(id).is_some_and(|l| l.job == job))
            .copied()
            .collect();
        for id in ids {
            self.live.remove(&id);
            if let Some(l) = self.leases.get_mut(&id) {
                l.live = false;
            }
        }
    }

    /// Cancel a job (no-op on a final one); returns its snapshot.
    pub fn cancel(&mut self, job_id: JobId) -> Result<JobView, FarmError> {
        let job = self
            .jobs
            .get_mut(&job_id)
            .ok_or(FarmError::UnknownJob(job_id))?;
        if !job.state.is_final() {
            job.state = JobState::Cancelled;
            job.finished_unix_us = Some(self.clock.unix_now_us());
            job.pending.clear();
            self.revoke_job_leases(job_id);
        }
        self.job(job_id)
    }

    fn job_mut(&mut self, job_id: JobId) -> Result<&mut Job, FarmError> {
        self.jobs
            .get_mut(&job_id)
            .ok_or(FarmError::UnknownJob(job_id))
    }

    /// Set a job's priority (any state but final). Tasks already leased are not taken
    /// back: only new leases follow the new order.
    pub fn set_priority(&mut self, job_id: JobId, priority: i32) -> Result<JobView, FarmError> {
        let job = self.job_mut(job_id)?;
        if job.state.is_final() {
            return Err(FarmError::WrongState {
                job: job_id,
                state: job.state.name(),
                action: "change the priority of",
            });
        }
        job.sub.meta.priority = priority;
        self.job(job_id)
    }

    /// Pause a queued or running job: no new leases; leased tasks still finish. Pausing a
    /// paused job changes nothing.
    pub fn pause(&mut self, job_id: JobId) -> Result<JobView, FarmError> {
        let job = self.job_mut(job_id)?;
        match job.state {
            JobState::Queued | JobState::Running => job.state = JobState::Paused,
            JobState::Paused => {}
            state => {
                return Err(FarmError::WrongState {
                    job: job_id,
                    state: state.name(),
                    action: "pause",
                });
            }
        }
        self.job(job_id)
    }

    /// Resume a paused job (Queued if nothing of it was leased yet, else Running); a
    /// queued or running job is left as it is.
    pub fn resume(&mut self, job_id: JobId) -> Result<JobView, FarmError> {
        let job = self.job_mut(job_id)?;
        match job.state {
            JobState::Paused => job.state = resumed_state(job),
            JobState::Queued | JobState::Running => {}
            state => {
                return Err(FarmError::WrongState {
                    job: job_id,
                    state: state.name(),
                    action: "resume",
                });
            }
        }
        self.job(job_id)
    }

    /// Queue again the unfinished rows of a failed or cancelled job, keeping its finished
    /// rows, its summary and its id; its error, failure counts, blame and bans are cleared.
    /// Returns whether every row is already in (then the caller must write the image).
    pub fn retry(&mut self, job_id: JobId) -> Result<bool, FarmError> {
        let now = self.clock.now();
        let job = self.job_mut(job_id)?;
        if !matches!(job.state, JobState::Failed | JobState::Cancelled) || job.corrupt {
            return Err(FarmError::WrongState {
                job: job_id,
                state: if job.corrupt {
                    "failed with a corrupt log"
                } else {
                    job.state.name()
                },
                action: "retry",
            });
        }
        job.error = None;
        job.finished_unix_us = None;
        job.failures.clear();
        job.banned.clear();
        job.pending.clear();
        for (ix, task) in job.tasks.iter_mut().enumerate() {
            task.failures = 0;
            task.blame = Blame::default();
            if task.state != TaskState::Done {
                task.state = TaskState::Pending;
                task.ready_at = now;
                job.pending.push_back(ix);
            }
        }
        if job.rows_done == job.sub.height {
            job.state = JobState::Assembling;
            return Ok(true);
        }
        job.state = resumed_state(job);
        Ok(false)
    }

    /// The submission of a job (to submit it again).
    pub fn submission(&self, job_id: JobId) -> Result<Submission, FarmError> {
        self.jobs
            .get(&job_id)
            .map(|j| j.sub.clone())
            .ok_or(FarmError::UnknownJob(job_id))
    }

    /// The summary of a job, to store it.
    pub fn summary(&self, job_id: JobId) -> Result<Summary, FarmError> {
        let view = self.job(job_id)?;
        Ok(Summary {
            started_unix_us: view.started_unix_us,
            finished_unix_us: view.finished_unix_us,
            wall: view.wall,
            shares: view.shares,
            counters: view.counters,
            timings: self.jobs[&job_id].timings.clone(),
            late_results: view.late_results,
            expired_leases: view.expired_leases,
            failed_tasks: view.failed_tasks,
        })
    }

    /// Record now as the job's finish time unless it has one (the image is being
    /// written: the stored summary carries the same instant the job shows).
    pub fn stamp_finished(&mut self, job_id: JobId) {
        let now = self.clock.unix_now_us();
        if let Some(job) = self.jobs.get_mut(&job_id) {
            job.finished_unix_us.get_or_insert(now);
        }
    }

    /// The job's start time, if it has one the store does not have yet; marks it stored
    /// (the caller stores it with the job's next piece).
    pub fn take_unstored_start(&mut self, job_id: JobId) -> Option<u64> {
        let job = self.jobs.get_mut(&job_id)?;
        if job.start_stored {
            return None;
        }
        job.start_stored = job.started_unix_us.is_some();
        job.started_unix_us
    }

    /// Keep ids of new jobs at or above `next` (the store's counter: ids are never reused).
    pub fn start_job_ids_at(&mut self, next: JobId) {
        self.next_job = self.next_job.max(next);
    }

    /// Jobs in a final state that ended more than `keep` ago, oldest id first, with how
    /// long ago they ended.
    pub fn ended_before(&self, keep: Duration) -> Vec<(JobId, Duration)> {
        let now = self.clock.unix_now_us();
        self.jobs
            .values()
            .filter(|j| j.state.is_final())
            .filter_map(|j| {
                let ago = Duration::from_micros(now.saturating_sub(j.finished_unix_us?));
                (ago > keep).then_some((j.id, ago))
            })
            .collect()
    }

    /// The id the next submit gets.
    pub fn next_job_id(&self) -> JobId {
        self.next_job
    }

    /// Lease and worker ids start at `first` (a restarted durable master picks a fresh
    /// range, so a result on a lease from before the restart can never match a new one).
    pub fn start_ids_at(&mut self, first: u64) {
        self.next_worker = self.next_worker.max(first);
        self.next_lease = self.next_lease.max(first);
    }

    /// Pixels a result for `lease_id` from `worker` must hold; `None` when the lease is
    /// unknown or not that worker's.
    pub fn lease_pixels(&self, worker: WorkerId, lease_id: LeaseId) -> Option<usize> {
        self.leases.get(&lease_id).filter(|l| l.worker == worker)?;
        let (_, y0, y1, x0, x1) = self.lease_piece(lease_id)?;
        Some((y1 - y0) as usize * (x1 - x0) as usize)
    }

    /// Pixels a run of the worker's leases covers together, if every one is the worker's,
    /// none repeats and they fit in one image (else `None`: `complete_run` says why).
    pub fn run_pixels(&self, worker: WorkerId, leases: &[LeaseId]) -> Option<usize> {
        let distinct: HashSet<LeaseId> = leases.iter().copied().collect();
        if distinct.len() != leases.len() {
            return None;
        }
        let total: usize = leases
            .iter()
            .map(|&id| self.lease_pixels(worker, id))
            .sum::<Option<usize>>()?;
        (total as u64 <= crate::limits::MAX_JOB_PIXELS).then_some(total)
    }

    /// `rows` accepted rows of `job` are being stored: [`Scheduler::job`]
    /// leaves them out until [`Scheduler::release_stored`].
    pub fn hold_unstored(&mut self, job: JobId, rows: u32) {
        if let Some(j) = self.jobs.get_mut(&job) {
            j.rows_unstored += rows;
        }
    }

    /// `rows` rows held by [`Scheduler::hold_unstored`] are on disk (or
    /// failed to store: the RPC fails, the rows count as before).
    pub fn release_stored(&mut self, job: JobId, rows: u32) {
        if let Some(j) = self.jobs.get_mut(&job) {
            j.rows_unstored = j.rows_unstored.saturating_sub(rows);
        }
    }

    /// The job and the piece `(y0, y1, x0, x1)` a lease covers (for storing its result).
    pub fn lease_piece(&self, lease_id: LeaseId) -> Option<(JobId, u32, u32, u32, u32)> {
        let l = self.leases.get(&lease_id)?;
        let t = self.jobs.get(&l.job)?.tasks.get(l.task)?;
        Some((l.job, t.y0, t.y1, t.x0, t.x1))
    }

    /// Bring back a job from the store after a restart, under its old id: its accepted
    /// pieces go into the image, and only what they do not cover is leased again (rows
    /// with a gap are requeued as segments; untouched rows below are cut by the policy).
    /// A corrupt log comes back Failed, its pieces unused. Returns whether the job has all
    /// its rows and still needs its image written.
    pub fn restore(&mut self, stored: crate::store::StoredJob) -> Result<bool, FarmError> {
        let id = stored.id;
        if self.jobs.contains_key(&id) {
            return Err(FarmError::Other(format!("job {id} restored twice")));
        }
        let keep_next = self.next_job.max(id + 1);
        self.next_job = id;
        self.submit(stored.sub)?;
        self.next_job = keep_next;
        let now = self.clock.now();
        let Some(job) = self.jobs.get_mut(&id) else {
            return Err(FarmError::UnknownJob(id));
        };
        job.policy = stored.policy;
        job.submitted_unix_us = stored.submitted_unix_us;
        job.started_unix_us = stored.started_unix_us;
        job.start_stored = stored.started_unix_us.is_some();
        if let Some(sum) = stored.summary {
            job.started_unix_us = job.started_unix_us.or(sum.started_unix_us);
            job.start_stored = job.started_unix_us.is_some();
            job.finished_unix_us = sum.finished_unix_us;
            job.wall_before = sum.wall;
            job.shares = sum.shares.into_iter().map(|s| (s.worker_id, s)).collect();
            job.counters = sum.counters;
            job.timings = sum.timings;
            job.late_results = sum.late_results;
            job.expired_leases = sum.expired_leases;
            job.failed_tasks = sum.failed_tasks;
        }
        if stored.corrupt {
            job.corrupt = true;
            job.state = JobState::Failed;
            job.error = Some(format!(
                "the store's log of this job is corrupt ({}); its pieces were not used",
                stored.problem.unwrap_or_default()
            ));
            return Ok(false);
        }
        let w = job.sub.width;
        let mut covered: Vec<Vec<(u32, u32)>> = vec![Vec::new(); job.sub.height as usize];
        for p in &stored.pieces {
            let n = (p.x1 - p.x0) as usize;
            for y in p.y0..p.y1 {
                let src = (y - p.y0) as usize * n;
                let dst = y as usize * w as usize + p.x0 as usize;
                job.pixels.write(dst, p.pixels.range(src..src + n))?;
                covered[y as usize].push((p.x0, p.x1));
            }
        }
        // The untouched rows at the bottom are cut lazily as usual; above them, every gap.
        let first_untouched = covered
            .iter()
            .rposition(|c| !c.is_empty())
            .map_or(0, |y| y as u32 + 1);
        for (y, spans) in covered.iter_mut().enumerate() {
            spans.sort_unstable();
            let mut x = 0;
            let mut done = 0;
            for &(a, b) in spans.iter() {
                if a > x && (y as u32) < first_untouched {
                    job.tasks.push(Task {
                        y0: y as u32,
                        y1: y as u32 + 1,
                        x0: x,
                        x1: a,
                        state: TaskState::Pending,
                        failures: 0,
                        ready_at: now,
                        blame: Blame::default(),
                    });
                    job.pending.push_back(job.tasks.len() - 1);
                }
                done += b.saturating_sub(a.max(x));
                x = x.max(b);
            }
            if x < w && (y as u32) < first_untouched {
                job.tasks.push(Task {
                    y0: y as u32,
                    y1: y as u32 + 1,
                    x0: x,
                    x1: w,
                    state: TaskState::Pending,
                    failures: 0,
                    ready_at: now,
                    blame: Blame::default(),
                });
                job.pending.push_back(job.tasks.len() - 1);
            }
            job.row_px_done[y] = done.min(w);
            if done >= w {
                job.rows_done += 1;
            }
        }
        job.cut_y = first_untouched;
        job.cut_x = 0;
        if !stored.pieces.is_empty() {
            job.state = JobState::Running;
        }
        match stored.end {
            Some((state, error)) if state != JobState::Finished => {
                job.state = state;
                job.error = error;
                job.pending.clear();
                Ok(false)
            }
            None if stored.paused && job.rows_done < job.sub.height => {
                job.state = JobState::Paused;
                Ok(false)
            }
            _ if job.rows_done == job.sub.height => {
                // Finished, or every row stored before the image was: (re)write it.
                job.state = JobState::Assembling;
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    /// Forget a job that is in a final state (`octofarm rm`).
    pub fn remove(&mut self, job_id: JobId) -> Result<(), FarmError> {
        let job = self
            .jobs
            .get(&job_id)
            .ok_or(FarmError::UnknownJob(job_id))?;
        if !job.state.is_final() {
            return Err(FarmError::NotFinal {
                job: job_id,
                state: job.state.name(),
            });
        }
        self.jobs.remove(&job_id);
        self.leases.retain(|_, l| l.job != job_id);
        Ok(())
    }

    /// The pixels of a job in `Assembling`, for writing its image.
    pub fn image_input(&self, job_id: JobId) -> Result<(u32, u32, Pixels), FarmError> {
        let job = self
            .jobs
            .get(&job_id)
            .ok_or(FarmError::UnknownJob(job_id))?;
        Ok((job.sub.width, job.sub.height, job.pixels.clone()))
    }

    /// The image was written: the job is Finished (or Failed with `Err`).
    pub fn image_written(
        &mut self,
        job_id: JobId,
        result: Result<(Option<PathBuf>, Arc<Vec<u8>>), String>,
    ) -> Result<(), FarmError> {
        let job = self
            .jobs
            .get_mut(&job_id)
            .ok_or(FarmError::UnknownJob(job_id))?;
        if job.state != JobState::Assembling {
            return Ok(());
        }
        job.finished_unix_us
            .get_or_insert_with(|| self.clock.unix_now_us());
        match result {
            Ok((path, png)) => {
                job.state = JobState::Finished;
                job.image_path = path;
                job.png = Some(png);
            }
            Err(e) => {
                job.state = JobState::Failed;
                job.error = Some(format!("writing the image failed: {e}"));
            }
        }
        Ok(())
    }

    /// The PNG of a Finished job.
    pub fn image(&self, job_id: JobId) -> Result<Arc<Vec<u8>>, FarmError> {
        let job = self
            .jobs
            .get(&job_id)
            .ok_or(FarmError::UnknownJob(job_id))?;
        match (&job.png, job.state) {
            (Some(png), JobState::Finished) => Ok(png.clone()),
            _ => Err(FarmError::NotFinished {
                job: job_id,
                state: job.state.name(),
            }),
        }
    }

    /// The scene bytes for a content hash, if any job has it.
    pub fn scene(&self, hash: &str) -> Option<Arc<Vec<u8>>> {
        self.jobs
            .values()
            .find(|j| j.sub.scene_hash == hash)
            .map(|j| j.sub.scene.clone())
    }

    /// Runs of finished rows with their pixels (for a watcher's first message).
    pub fn finished_rows(&self, job_id: JobId) -> Vec<(u32, u32, Pixels)> {
        let Some(job) = self.jobs.get(&job_id) else {
            return Vec::new();
        };
        let w = job.sub.width as usize;
        let mut runs: Vec<(u32, u32)> = Vec::new();
        for y in (0..job.sub.height).filter(|&y| job.row_px_done[y as usize] == job.sub.width) {
            match runs.last_mut() {
                Some(last) if last.1 == y => last.1 = y + 1,
                _ => runs.push((y, y + 1)),
            }
        }
        runs.into_iter()
            .map(|(y0, y1)| {
                (
                    y0,
                    y1,
                    job.pixels
                        .range(y0 as usize * w..y1 as usize * w)
                        .to_owned(),
                )
            })
            .collect()
    }

    /// Pixels of rows `y0..y1` of a job (for watch events).
    pub fn rows(&self, job_id: JobId, y0: u32, y1: u32) -> Pixels {
        self.jobs
            .get(&job_id)
            .map_or(Pixels::Rgb8(Vec::new()), |j| {
                let w = j.sub.width as usize;
                j.pixels.range(y0 as usize * w..y1 as usize * w).to_owned()
            })
    }

    /// The pixels of an accepted piece `(y0, y1, x0, x1)` of a job, in its format (for
    /// storing; a piece is whole rows or part of one row, so its pixels are contiguous).
    pub fn piece_pixels(
        &self,
        job_id: JobId,
        (y0, y1, x0, x1): (u32, u32, u32, u32),
    ) -> Option<Pixels> {
        let j = self.jobs.get(&job_id)?;
        let w = j.sub.width as usize;
        let first = y0 as usize * w + x0 as usize;
        let n = (y1 - y0) as usize * (x1 - x0) as usize;
        (first + n <= j.pixels.len()).then(|| j.pixels.range(first..first + n).to_owned())
    }

    /// Whether job `job_id` has reached a final state (an unknown job counts as final:
    /// nothing more will happen to it).
    pub fn job_is_final(&self, job_id: JobId) -> bool {
        self.jobs.get(&job_id).is_none_or(|j| j.state.is_final())
    }

    /// A snapshot of one job.
    pub fn job(&self, job_id: JobId) -> Result<JobView, FarmError> {
        let job = self
            .jobs
            .get(&job_id)
            .ok_or(FarmError::UnknownJob(job_id))?;
        Ok(self.view(job))
    }

    /// Snapshots of every job, oldest first.
    pub fn jobs(&self) -> Vec<JobView> {
        self.jobs.values().map(|j| self.view(j)).collect()
    }

    /// One page of the jobs `q` selects, oldest first, and whether more follow it.
    pub fn list(&self, q: &JobQuery) -> (Vec<JobView>, bool) {
        let mut selected = self
            .jobs
            .range(q.after.saturating_add(1)..)
            .map(|(_, j)| j)
            .filter(|j| q.matches(j.state, &j.sub.meta));
        let page: Vec<JobView> = selected
            .by_ref()
            .take(q.limit.max(1))
            .map(|j| self.view(j))
            .collect();
        let more = selected.next().is_some();
        (page, more)
    }

    fn view(&self, job: &Job) -> JobView {
        let now = self.clock.now();
        let active: HashSet<WorkerId> = self
            .live
            .iter()
            .filter_map(|id| self.leases.get(id))
            .filter(|l| l.job == job.id)
            .map(|l| l.worker)
            .collect();
        let end = if job.state.is_final() || job.state == JobState::Assembling {
            job.last_row_at.unwrap_or(now)
        } else {
            now
        };
        JobView {
            id: job.id,
            scene_name: job.sub.scene_name.clone(),
            scene_hash: job.sub.scene_hash.clone(),
            settings: job.sub.settings.clone(),
            width: job.sub.width,
            height: job.sub.height,
            state: job.state,
            rows_done: job.rows_done - job.rows_unstored.min(job.rows_done),
            rows_per_task: match job.policy {
                TaskPolicy::Rows(n) => n,
                _ => 0,
            },
            policy: job.policy,
            timings: if job.state.is_final() || job.state == JobState::Assembling {
                job.timings.clone()
            } else {
                Vec::new()
            },
            active_workers: active.len() as u32,
            error: job.error.clone(),
            image_path: job.image_path.clone(),
            queued_for: Duration::from_micros(
                self.clock
                    .unix_now_us()
                    .saturating_sub(job.submitted_unix_us),
            ),
            wall: job.wall_before
                + job
                    .first_lease_at
                    .map(|t| end.saturating_sub(t))
                    .unwrap_or_default(),
            shares: job.shares.values().cloned().collect(),
            counters: job.counters.clone(),
            late_results: job.late_results,
            expired_leases: job.expired_leases,
            failed_tasks: job.failed_tasks,
            lost_workers: job.lost.iter().map(|(n, &c)| (n.clone(), c)).collect(),
            meta: job.sub.meta.clone(),
            submitted_unix_us: job.submitted_unix_us,
            started_unix_us: job.started_unix_us,
            finished_unix_us: job.finished_unix_us,
        }
    }
}

/// The state a paused or retried job goes on in: Running once anything of it was leased
/// or done, else Queued.
fn resumed_state(job: &Job) -> JobState {
    if job.first_lease_at.is_some() || job.rows_done > 0 || job.started_unix_us.is_some() {
        JobState::Running
    } else {
        JobState::Queued
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::MIN_SEGMENT_PIXELS;

    const W: u32 = 4;
    const H: u32 = 3;

    fn farm() -> (Scheduler, ManualClock) {
        let clock = ManualClock::default();
        let config = SchedulerConfig {
            lease_timeout: Duration::from_secs(5),
            ..SchedulerConfig::default()
        };
        (Scheduler::new(config, Arc::new(clock.clone())), clock)
    }

    fn submission(height: u32) -> Submission {
        Submission {
            scene_name: "t.nff".into(),
            scene: Arc::new(b"scene".to_vec()),
            scene_hash: "h".into(),
            settings: RenderSettings::default(),
            width: W,
            height,
            rows_per_task: None,
            output: PixelFormat::Rgb8,
            meta: Default::default(),
        }
    }

    fn row(v: u8, rows: u32) -> Pixels {
        Pixels::Rgb8(vec![v; (W * rows * 3) as usize])
    }

    /// One row of value `y` for each `y` of `ys`, as one band.
    fn band(ys: std::ops::Range<u8>) -> Pixels {
        Pixels::Rgb8(ys.flat_map(|y| vec![y; W as usize * 3]).collect())
    }

    fn lease(s: &mut Scheduler, w: WorkerId) -> Assignment {
        match s.lease(w).unwrap() {
            LeaseOutcome::Task(a) => a,
            LeaseOutcome::NoTask => panic!("expected a task"),
        }
    }

    fn done(s: &mut Scheduler, w: WorkerId, a: &Assignment) -> Completion {
        let px = row(a.y0 as u8, a.y1 - a.y0);
        s.complete(
            w,
            a.lease_id,
            &px,
            &Counters::default(),
            Duration::from_millis(10),
        )
        .unwrap()
    }

    fn ids(run: &[Assignment]) -> Vec<LeaseId> {
        run.iter().map(|a| a.lease_id).collect()
    }

    fn rows_of(run: &[Assignment]) -> Vec<(u32, u32)> {
        run.iter().map(|a| (a.y0, a.y1)).collect()
    }

    #[test]
    fn a_run_is_consecutive_one_row_tasks_with_their_own_leases() {
        let (mut s, _) = farm();
        let w = s.register("w");
        let job = s.submit(submission(200)).unwrap();
        let run = s.lease_run(w, 8).unwrap();
        assert_eq!(
            rows_of(&run),
            (0..8).map(|y| (y, y + 1)).collect::<Vec<_>>()
        );
        let mut l = ids(&run);
        l.dedup();
        assert_eq!(l.len(), 8, "one lease per task");
        // Handed in as one band: every task done, the rows in place.
        let px = band(0..8);
        let c = s
            .complete_run(
                w,
                &ids(&run),
                &px,
                &Counters::default(),
                TaskReport::default(),
            )
            .unwrap();
        assert!(c.iter().all(|c| matches!(c, Completion::Accepted { .. })));
        assert_eq!(s.job(job).unwrap().rows_done, 8);
        assert_eq!(s.rows(job, 3, 4), row(3, 1));
        // The next run follows on.
        assert_eq!(s.lease_run(w, 8).unwrap()[0].y0, 8);
    }

    #[test]
    fn rows_being_stored_are_not_shown_until_they_are_on_disk() {
        // Proves: a durable master's accepted rows stay out of the job view
        // while they are being stored, and count once stored.
        let (mut s, _) = farm();
        let w = s.register("w");
        let job = s.submit(submission(200)).unwrap();
        let run = s.lease_run(w, 8).unwrap();
        let px = band(0..8);
        s.complete_run(
            w,
            &ids(&run),
            &px,
            &Counters::default(),
            TaskReport::default(),
        )
        .unwrap();
        s.hold_unstored(job, 8);
        assert_eq!(s.job(job).unwrap().rows_done, 0, "shown before stored");
        s.release_stored(job, 5);
        assert_eq!(s.job(job).unwrap().rows_done, 5);
        s.release_stored(job, 3);
        assert_eq!(s.job(job).unwrap().rows_done, 8);
    }

    #[test]
    fn runs_shrink_near_the_end_and_never_take_a_requeued_task_along() {
        let (mut s, clock) = farm();
        let a = s.register("a");
        let b = s.register("b");
        s.submit(submission(200)).unwrap();
        // 200 rows, one other worker: at most 200 / 16 = 12 rows a run, so 8.
        let ra = s.lease_run(a, 8).unwrap();
        assert_eq!(rows_of(&ra).len(), 8);
        // 192 left: 8 again; near the end (under 32 rows left) they shrink to one row.
        let rb = s.lease_run(b, 8).unwrap();
        assert_eq!(
            rows_of(&rb),
            (8..16).map(|y| (y, y + 1)).collect::<Vec<_>>()
        );
        let mut lens = Vec::new();
        loop {
            let r = s.lease_run(b, 8).unwrap();
            if r.is_empty() {
                break;
            }
            lens.push(r.len());
            s.heartbeat(a, &ids(&ra)).unwrap();
        }
        assert!(lens.windows(2).all(|p| p[0] >= p[1]), "{lens:?}");
        assert_eq!(lens.last(), Some(&1));
        // a's leases expire (b's too, b never heartbeats): requeued rows go one at a time.
        clock.advance(Duration::from_secs(6));
        let again = s.lease_run(b, 8).unwrap();
        assert_eq!(
            again.len(),
            1,
            "a requeued task is not extended: {:?}",
            rows_of(&again)
        );
        // max_rows 1 = one task, as `lease`.
        assert_eq!(s.lease_run(b, 1).unwrap().len(), 1);
        // Tasks of 3 rows: a run of 8 rows holds two of them.
        let (mut s, _) = farm();
        let w = s.register("w");
        s.submit(Submission {
            rows_per_task: Some(3),
            ..submission(300)
        })
        .unwrap();
        assert_eq!(rows_of(&s.lease_run(w, 8).unwrap()), vec![(0, 3), (3, 6)]);
    }

    #[test]
    fn a_bad_run_changes_nothing() {
        let (mut s, _) = farm();
        let a = s.register("a");
        let b = s.register("b");
        let job = s.submit(submission(256)).unwrap();
        let ra = s.lease_run(a, 4).unwrap();
        let rb = s.lease_run(b, 4).unwrap();
        let l = ids(&ra);
        let px = |rows: u32| row(1, rows);
        let none = Counters::default();
        let t = TaskReport::default();
        // A gap, a repeat, another worker's lease, the wrong total size.
        let gap = [l[0], l[2]];
        assert!(matches!(
            s.complete_run(a, &gap, &px(2), &none, t),
            Err(FarmError::BadRun(_))
        ));
        let twice = [l[0], l[1], l[1]];
        assert!(matches!(
            s.complete_run(a, &twice, &px(3), &none, t),
            Err(FarmError::BadRun(_))
        ));
        assert_eq!(s.run_pixels(a, &twice), None);
        let theirs = [l[3], rb[0].lease_id];
        assert!(matches!(
            s.complete_run(a, &theirs, &px(2), &none, t),
            Err(FarmError::NotYourLease { .. })
        ));
        assert!(matches!(
            s.complete_run(a, &l, &px(3), &none, t),
            Err(FarmError::WrongLength {
                expected: 16,
                got: 12
            })
        ));
        assert!(matches!(
            s.complete_run(a, &[l[0], 999], &px(2), &none, t),
            Err(FarmError::UnknownLease(999))
        ));
        assert_eq!(s.job(job).unwrap().rows_done, 0, "nothing went in");
        assert_eq!(s.rows(job, 0, 1), row(0, 1));
        // The good run still goes in afterwards.
        assert_eq!(s.run_pixels(a, &l), Some(16));
        let c = s.complete_run(a, &l, &px(4), &none, t).unwrap();
        assert_eq!(c.len(), 4);
        assert_eq!(s.job(job).unwrap().rows_done, 4);
    }

    #[test]
    fn a_run_with_a_task_done_meanwhile_drops_only_that_task() {
        let (mut s, clock) = farm();
        let a = s.register("a");
        let b = s.register("b");
        let job = s.submit(submission(256)).unwrap();
        let ra = s.lease_run(a, 3).unwrap();
        // a's leases expire; b takes one of their rows again (requeued: alone) and hands
        // it in first.
        clock.advance(Duration::from_secs(6));
        let rb = s.lease_run(b, 3).unwrap();
        assert_eq!(rb.len(), 1);
        let y = rb[0].y0;
        assert!(y < 3);
        let Completion::Accepted { .. } = done(&mut s, b, &rb[0]) else {
            panic!("b's row goes in")
        };
        let px = row(7, 3);
        let c = s
            .complete_run(
                a,
                &ids(&ra),
                &px,
                &Counters::default(),
                TaskReport::default(),
            )
            .unwrap();
        for (i, c) in c.iter().enumerate() {
            assert_eq!(
                matches!(c, Completion::Dropped(_)),
                i as u32 == y,
                "{i}: {c:?}"
            );
        }
        assert_eq!(s.job(job).unwrap().rows_done, 3);
        for r in 0..3 {
            let want = if r == y { y as u8 } else { 7 };
            assert_eq!(s.rows(job, r, r + 1), row(want, 1), "row {r}");
        }
    }

    #[test]
    fn one_scanline_per_task_in_order_then_assembling() {
        // Proves: the default task is one scanline, handed out top to bottom, and the last
        // row moves the job to Assembling.
        let (mut s, _) = farm();
        let job = s.submit(submission(H)).unwrap();
        let w = s.register("w");
        for y in 0..H {
            let a = lease(&mut s, w);
            assert_eq!((a.y0, a.y1), (y, y + 1));
            let c = done(&mut s, w, &a);
            assert_eq!(
                c,
                Completion::Accepted {
                    job_id: job,
                    y0: y,
                    y1: y + 1,
                    job_complete: y == H - 1
                }
            );
        }
        assert_eq!(s.job(job).unwrap().state, JobState::Assembling);
        let (_, _, px) = s.image_input(job).unwrap();
        assert_eq!(
            px.range(2 * W as usize..2 * W as usize + 1),
            PixelSlice::Rgb8(&[2; 3])
        );
        assert!(matches!(s.lease(w).unwrap(), LeaseOutcome::NoTask));
    }

    #[test]
    fn rows_per_task_cuts_runs_and_clips_the_last() {
        // Proves: --rows-per-task N makes runs of N rows; the last run is clipped.
        let (mut s, _) = farm();
        let mut sub = submission(5);
        sub.rows_per_task = Some(2);
        s.submit(sub).unwrap();
        let w = s.register("w");
        let spans: Vec<_> = (0..3)
            .map(|_| lease(&mut s, w))
            .map(|a| (a.y0, a.y1))
            .collect();
        assert_eq!(spans, vec![(0, 2), (2, 4), (4, 5)]);
    }

    #[test]
    fn jobs_run_fifo() {
        // Proves: the older job's tasks are leased first; the second starts when the first
        // has nothing pending.
        let (mut s, _) = farm();
        let j1 = s.submit(submission(1)).unwrap();
        let j2 = s.submit(submission(1)).unwrap();
        let w = s.register("w");
        assert_eq!(lease(&mut s, w).job_id, j1);
        assert_eq!(lease(&mut s, w).job_id, j2);
    }

    fn with_priority(height: u32, priority: i32) -> Submission {
        Submission {
            meta: crate::job::JobMeta {
                priority,
                ..Default::default()
            },
            ..submission(height)
        }
    }

    #[test]
    fn higher_priority_first_then_fifo_within_a_priority() {
        // Proves: leases come from the highest priority first, and among equal priorities
        // from the oldest job; a negative priority waits behind the default 0.
        let (mut s, _) = farm();
        let low = s.submit(with_priority(1, -1)).unwrap();
        let a = s.submit(with_priority(1, 0)).unwrap();
        let b = s.submit(with_priority(1, 0)).unwrap();
        let high = s.submit(with_priority(1, 5)).unwrap();
        let w = s.register("w");
        let order: Vec<JobId> = (0..4).map(|_| lease(&mut s, w).job_id).collect();
        assert_eq!(order, vec![high, a, b, low]);
    }

    #[test]
    fn a_new_priority_orders_new_leases_only() {
        // Proves: raising a job's priority sends the next lease to it, while the task
        // already leased from the other job stays leased and is accepted.
        let (mut s, _) = farm();
        let first = s.submit(submission(H)).unwrap();
        let second = s.submit(submission(H)).unwrap();
        let w = s.register("w");
        let held = lease(&mut s, w);
        assert_eq!(held.job_id, first);
        assert_eq!(s.set_priority(second, 3).unwrap().meta.priority, 3);
        assert_eq!(lease(&mut s, w).job_id, second);
        assert!(matches!(
            done(&mut s, w, &held),
            Completion::Accepted { .. }
        ));
        assert_eq!(s.job(first).unwrap().rows_done, 1);
        // A final job's priority is not changed.
        s.cancel(first).unwrap();
        assert!(matches!(
            s.set_priority(first, 1),
            Err(FarmError::WrongState { .. })
        ));
    }

    #[test]
    fn a_paused_job_gets_no_leases_but_takes_its_leased_results() {
        // Proves: pause stops new leases from that job (the other job gets them), a task
        // leased before the pause is accepted, and resume makes the job lease again.
        let (mut s, _) = farm();
        let p = s.submit(submission(H)).unwrap();
        let other = s.submit(submission(H)).unwrap();
        let w = s.register("w");
        let held = lease(&mut s, w);
        assert_eq!(held.job_id, p);
        assert_eq!(s.pause(p).unwrap().state, JobState::Paused);
        assert_eq!(s.pause(p).unwrap().state, JobState::Paused, "idempotent");
        for _ in 0..H {
            assert_eq!(lease(&mut s, w).job_id, other);
        }
        assert!(matches!(s.lease(w).unwrap(), LeaseOutcome::NoTask));
        assert!(matches!(
            done(&mut s, w, &held),
            Completion::Accepted { .. }
        ));
        assert_eq!(s.job(p).unwrap().rows_done, 1);
        assert_eq!(s.resume(p).unwrap().state, JobState::Running);
        assert_eq!(lease(&mut s, w).job_id, p);
        // Resuming a never-leased paused job makes it Queued again.
        let q = s.submit(submission(H)).unwrap();
        s.pause(q).unwrap();
        assert_eq!(s.resume(q).unwrap().state, JobState::Queued);
    }

    #[test]
    fn an_expired_lease_of_a_paused_job_waits_for_its_resume() {
        // Proves: a lease of a paused job that expires is not lost: its task is leased
        // again once the job is resumed, and the job finishes.
        let (mut s, clock) = farm();
        let p = s.submit(submission(1)).unwrap();
        let w = s.register("w");
        let held = lease(&mut s, w);
        s.pause(p).unwrap();
        clock.advance(Duration::from_secs(6));
        s.expire_due();
        assert!(matches!(s.lease(w).unwrap(), LeaseOutcome::NoTask));
        s.resume(p).unwrap();
        let again = lease(&mut s, w);
        assert_eq!((again.job_id, again.y0), (p, held.y0));
        assert!(matches!(
            done(&mut s, w, &again),
            Completion::Accepted {
                job_complete: true,
                ..
            }
        ));
    }

    #[test]
    fn retry_queues_only_the_unfinished_rows() {
        // Proves: a cancelled job retried leases only the rows not done before the cancel
        // (including the one whose lease the cancel revoked), and finishes with each row
        // accepted once; retry of a running job is refused.
        let (mut s, _) = farm();
        let job = s.submit(submission(H)).unwrap();
        let w = s.register("w");
        let first = lease(&mut s, w);
        done(&mut s, w, &first);
        let revoked = lease(&mut s, w);
        assert!(matches!(s.retry(job), Err(FarmError::WrongState { .. })));
        s.cancel(job).unwrap();
        assert!(s.job(job).unwrap().finished_unix_us.is_some());
        assert!(!s.retry(job).unwrap(), "rows are missing");
        let view = s.job(job).unwrap();
        assert_eq!((view.state, view.rows_done), (JobState::Running, 1));
        assert_eq!(view.finished_unix_us, None);
        let mut rows = Vec::new();
        while let LeaseOutcome::Task(a) = s.lease(w).unwrap() {
            rows.push(a.y0);
            done(&mut s, w, &a);
        }
        rows.sort_unstable();
        assert_eq!(rows, (1..H).collect::<Vec<_>>());
        assert!(rows.contains(&revoked.y0));
        let view = s.job(job).unwrap();
        assert_eq!((view.state, view.rows_done), (JobState::Assembling, H));
        assert_eq!(view.shares[0].rows, H, "every row accepted once");
    }

    #[test]
    fn pages_follow_ids_and_filters() {
        // Proves: a listing selects by state, name and labels, in pages of `limit` after
        // the previous page's last id, and says whether more follow.
        let (mut s, _) = farm();
        let mut ids = Vec::new();
        for i in 0..5 {
            let mut sub = submission(1);
            sub.meta.name = if i % 2 == 0 { "even" } else { "odd" }.into();
            sub.meta.labels.insert("i".into(), i.to_string());
            ids.push(s.submit(sub).unwrap());
        }
        s.cancel(ids[4]).unwrap();
        let page = |s: &Scheduler, q: JobQuery| {
            let (views, more) = s.list(&q);
            (views.iter().map(|v| v.id).collect::<Vec<_>>(), more)
        };
        let q = JobQuery {
            limit: 2,
            ..JobQuery::default()
        };
        assert_eq!(page(&s, q.clone()), (vec![ids[0], ids[1]], true));
        let next = JobQuery {
            after: ids[1],
            ..q.clone()
        };
        assert_eq!(page(&s, next), (vec![ids[2], ids[3]], true));
        let last = JobQuery {
            after: ids[3],
            ..q.clone()
        };
        assert_eq!(page(&s, last), (vec![ids[4]], false));
        let even = JobQuery {
            name: Some("even".into()),
            limit: 10,
            ..JobQuery::default()
        };
        assert_eq!(
            page(&s, even.clone()),
            (vec![ids[0], ids[2], ids[4]], false)
        );
        let queued_even = JobQuery {
            state: Some(JobState::Queued),
            ..even
        };
        assert_eq!(page(&s, queued_even), (vec![ids[0], ids[2]], false));
        let label = JobQuery {
            labels: [("i".to_string(), "3".to_string())].into(),
            limit: 10,
            ..JobQuery::default()
        };
        assert_eq!(page(&s, label), (vec![ids[3]], false));
    }

    #[test]
    fn an_expired_lease_goes_back_to_the_queue_and_the_late_result_is_dropped() {
        // Proves: without heartbeat a lease expires after the timeout, the task is leased to
        // another worker, and once that one completes it the first result is a duplicate.
        let (mut s, clock) = farm();
        let job = s.submit(submission(1)).unwrap();
        let (a, b) = (s.register("a"), s.register("b"));
        let la = lease(&mut s, a);
        assert!(matches!(s.lease(b).unwrap(), LeaseOutcome::NoTask));
        clock.advance(Duration::from_secs(4));
        assert!(s.heartbeat(a, &[la.lease_id]).unwrap().is_empty());
        clock.advance(Duration::from_secs(4));
        assert!(
            matches!(s.lease(b).unwrap(), LeaseOutcome::NoTask),
            "heartbeat extended it"
        );
        clock.advance(Duration::from_secs(2));
        let lb = lease(&mut s, b);
        assert_eq!((lb.y0, lb.y1), (0, 1));
        assert_eq!(s.heartbeat(a, &[la.lease_id]).unwrap(), vec![la.lease_id]);
        assert!(matches!(
            done(&mut s, b, &lb),
            Completion::Accepted {
                job_complete: true,
                ..
            }
        ));
        assert!(matches!(done(&mut s, a, &la), Completion::Dropped(_)));
        let v = s.job(job).unwrap();
        assert_eq!((v.expired_leases, v.late_results), (1, 1));
        assert_eq!(v.shares.len(), 1);
        // The expiry (done inside b's lease call) is kept for the master's log, once.
        let logged = s.take_expired();
        assert_eq!(
            logged,
            vec![Expired {
                job,
                worker: a,
                worker_name: "a".into()
            }]
        );
        assert!(s.take_expired().is_empty());
    }

    #[test]
    fn a_late_result_before_the_retry_is_taken_and_the_retry_is_revoked() {
        // Proves: pixels are deterministic, so an expired lease's result still counts if it
        // arrives first; the new holder's lease is revoked.
        let (mut s, clock) = farm();
        s.submit(submission(1)).unwrap();
        let (a, b) = (s.register("a"), s.register("b"));
        let la = lease(&mut s, a);
        clock.advance(Duration::from_secs(6));
        let lb = lease(&mut s, b);
        assert!(matches!(done(&mut s, a, &la), Completion::Accepted { .. }));
        assert_eq!(s.heartbeat(b, &[lb.lease_id]).unwrap(), vec![lb.lease_id]);
        assert!(matches!(done(&mut s, b, &lb), Completion::Dropped(_)));
    }

    #[test]
    fn bad_results_are_refused_and_the_image_is_unaffected() {
        // Proves: wrong length, unknown lease, another worker's lease and unknown worker are
        // errors, and none of them writes pixels or counts rows.
        let (mut s, _) = farm();
        let job = s.submit(submission(1)).unwrap();
        let (a, b) = (s.register("a"), s.register("b"));
        let la = lease(&mut s, a);
        let c = Counters::default();
        let d = Duration::ZERO;
        assert!(matches!(
            s.complete(a, la.lease_id, &row(9, 2), &c, d),
            Err(FarmError::WrongLength {
                expected: 4,
                got: 8
            })
        ));
        assert!(matches!(
            s.complete(a, 999, &row(9, 1), &c, d),
            Err(FarmError::UnknownLease(999))
        ));
        assert!(matches!(
            s.complete(b, la.lease_id, &row(9, 1), &c, d),
            Err(FarmError::NotYourLease { .. })
        ));
        assert!(matches!(
            s.complete(77, la.lease_id, &row(9, 1), &c, d),
            Err(FarmError::UnknownWorker(77))
        ));
        let v = s.job(job).unwrap();
        assert_eq!(v.rows_done, 0);
        assert!(s.image_input(job).unwrap().2.rgb8().iter().all(|&b| b == 0));
        assert!(matches!(done(&mut s, a, &la), Completion::Accepted { .. }));
    }

    #[test]
    fn a_repeatedly_failing_worker_is_kept_off_the_job() {
        // Proves: after max_worker_failures failed tasks a worker gets no more tasks of that
        // job, and the failed task goes to another worker.
        let (mut s, _) = farm();
        let job = s.submit(submission(2)).unwrap();
        let (bad, good) = (s.register("bad"), s.register("good"));
        for _ in 0..3 {
            let l = lease(&mut s, bad);
            assert_eq!(l.y0, 0);
            s.release(bad, l.lease_id, ReleaseReason::Failed, "boom")
                .unwrap();
        }
        assert!(matches!(s.lease(bad).unwrap(), LeaseOutcome::NoTask));
        let l = lease(&mut s, good);
        assert_eq!(l.y0, 0, "the failed task goes first");
        assert_eq!(s.job(job).unwrap().failed_tasks, 3);
        assert_eq!(s.job(job).unwrap().state, JobState::Running);
    }

    #[test]
    fn a_task_failing_everywhere_fails_the_job() {
        // Proves: a task that fails on max_task_losses (3) distinct workers fails its job
        // with the message.
        let (mut s, _) = farm();
        let job = s.submit(submission(1)).unwrap();
        for i in 0..3 {
            let w = s.register(&format!("w{i}"));
            let l = lease(&mut s, w);
            s.release(w, l.lease_id, ReleaseReason::Failed, "no luck")
                .unwrap();
        }
        let v = s.job(job).unwrap();
        assert_eq!(v.state, JobState::Failed);
        assert!(v.error.unwrap().contains("no luck"));
    }

    #[test]
    fn returned_leases_are_requeued_without_blame() {
        // Proves: a stopping worker's returned lease is requeued and not counted as failure.
        let (mut s, _) = farm();
        let job = s.submit(submission(1)).unwrap();
        let w = s.register("w");
        for _ in 0..5 {
            let l = lease(&mut s, w);
            s.release(w, l.lease_id, ReleaseReason::Returned, "")
                .unwrap();
        }
        assert_eq!(s.job(job).unwrap().failed_tasks, 0);
        assert_eq!(lease(&mut s, w).y0, 0);
    }

    #[test]
    fn cancel_revokes_leases_and_drops_pending_tasks() {
        // Proves: cancelling stops the job: no more tasks, held leases revoked, results dropped.
        let (mut s, _) = farm();
        let job = s.submit(submission(H)).unwrap();
        let w = s.register("w");
        let l = lease(&mut s, w);
        assert_eq!(s.cancel(job).unwrap().state, JobState::Cancelled);
        assert!(matches!(s.lease(w).unwrap(), LeaseOutcome::NoTask));
        assert_eq!(s.heartbeat(w, &[l.lease_id]).unwrap(), vec![l.lease_id]);
        assert!(matches!(done(&mut s, w, &l), Completion::Dropped(_)));
        assert_eq!(s.cancel(job).unwrap().state, JobState::Cancelled);
        assert!(matches!(s.image(job), Err(FarmError::NotFinished { .. })));
    }

    #[test]
    fn summary_computes_effective_utilisation() {
        // Proves: EU = sum(busy) / (wall * N) with the per-worker shares.
        let (mut s, clock) = farm();
        let job = s.submit(submission(2)).unwrap();
        let (a, b) = (s.register("a"), s.register("b"));
        let la = lease(&mut s, a);
        let lb = lease(&mut s, b);
        clock.advance(Duration::from_millis(100));
        let c = Counters::default();
        s.complete(a, la.lease_id, &row(0, 1), &c, Duration::from_millis(90))
            .unwrap();
        s.complete(b, lb.lease_id, &row(0, 1), &c, Duration::from_millis(70))
            .unwrap();
        let v = s.job(job).unwrap();
        assert_eq!(v.wall, Duration::from_millis(100));
        assert_eq!(v.t1_estimate(), Duration::from_millis(160));
        assert!((v.effective_utilisation().unwrap() - 0.8).abs() < 1e-9);
        assert_eq!(v.shares[0].rows + v.shares[1].rows, 2);
    }

    #[test]
    fn unknown_worker_must_register() {
        // Proves: a worker id this master never issued (e.g. after a restart) is refused.
        let (mut s, _) = farm();
        assert!(matches!(s.lease(42), Err(FarmError::UnknownWorker(42))));
        assert!(matches!(
            s.heartbeat(42, &[]),
            Err(FarmError::UnknownWorker(42))
        ));
    }

    #[test]
    fn finished_rows_are_merged_into_runs() {
        // Proves: a watcher's first message gets contiguous runs of finished rows.
        let (mut s, _) = farm();
        let job = s.submit(submission(4)).unwrap();
        let w = s.register("w");
        let ls: Vec<_> = (0..4).map(|_| lease(&mut s, w)).collect();
        for i in [0, 1, 3] {
            done(&mut s, w, &ls[i]);
        }
        let runs: Vec<_> = s
            .finished_rows(job)
            .into_iter()
            .map(|(a, b, _)| (a, b))
            .collect();
        assert_eq!(runs, vec![(0, 2), (3, 4)]);
    }

    /// Lease and complete everything with `workers` workers taking turns; returns the
    /// tasks' `(y0, y1, x0, x1)` in lease order and checks every pixel is written once.
    fn run_policy(
        policy: TaskPolicy,
        width: u32,
        height: u32,
        workers: u32,
    ) -> Vec<(u32, u32, u32, u32)> {
        let clock = ManualClock::default();
        let config = SchedulerConfig {
            policy,
            ..SchedulerConfig::default()
        };
        let mut s = Scheduler::new(config, Arc::new(clock.clone()));
        let ws: Vec<WorkerId> = (0..workers).map(|i| s.register(&format!("w{i}"))).collect();
        let job = s
            .submit(Submission {
                width,
                height,
                ..submission(height)
            })
            .unwrap();
        let mut spans = Vec::new();
        let mut seen = vec![0u32; (width * height) as usize];
        'outer: loop {
            let mut held = Vec::new();
            for &w in &ws {
                match s.lease(w).unwrap() {
                    LeaseOutcome::Task(a) => held.push((w, a)),
                    LeaseOutcome::NoTask => {}
                }
            }
            if held.is_empty() {
                break 'outer;
            }
            clock.advance(Duration::from_micros(100));
            for (w, a) in held {
                spans.push((a.y0, a.y1, a.x0, a.x1));
                for y in a.y0..a.y1 {
                    for x in a.x0..a.x1 {
                        seen[(y * width + x) as usize] += 1;
                    }
                }
                let px = vec![[1.0; 3]; a.pixels()];
                let report = TaskReport {
                    render: Duration::from_micros(60),
                    worker_wait: Duration::from_micros(10),
                };
                s.complete_timed(w, a.lease_id, &px, &Counters::default(), report)
                    .unwrap();
            }
        }
        assert!(
            seen.iter().all(|&n| n == 1),
            "{policy}: every pixel exactly once"
        );
        let v = s.job(job).unwrap();
        assert_eq!(v.state, JobState::Assembling, "{policy}");
        assert_eq!(v.rows_done, height, "{policy}");
        assert_eq!(
            v.shares.iter().map(|s| s.pixels).sum::<u64>(),
            u64::from(width * height)
        );
        assert_eq!(
            s.finished_rows(job).len(),
            1,
            "{policy}: one run of finished rows"
        );
        spans
    }

    #[test]
    fn every_policy_cuts_every_pixel_exactly_once() {
        // Proves: each policy, for farms narrower and wider than the image, hands out every
        // pixel exactly once and finishes the job.
        for policy in [
            TaskPolicy::Rows(1),
            TaskPolicy::Rows(3),
            TaskPolicy::Guided { k: 2 },
            TaskPolicy::Segments,
            TaskPolicy::GuidedSegments { k: 2 },
        ] {
            for workers in [1, 3, 8, 40] {
                run_policy(policy, 37, 7, workers);
            }
        }
    }

    #[test]
    fn guided_chunks_shrink_to_one_row() {
        // Proves: guided self-scheduling cuts ceil(remaining / (k * W)) rows: 100 rows,
        // 2 workers, k = 2 -> 25, 19, 14, ... down to single rows.
        let spans = run_policy(TaskPolicy::Guided { k: 2 }, 4, 100, 2);
        let sizes: Vec<u32> = spans.iter().map(|t| t.1 - t.0).collect();
        assert_eq!(&sizes[..4], &[25, 19, 14, 11]);
        assert!(sizes.windows(2).all(|p| p[1] <= p[0]));
        assert_eq!(*sizes.last().unwrap(), 1);
    }

    #[test]
    fn segments_split_rows_when_workers_outnumber_them() {
        // Proves: with 10 workers and 4 rows, `Segments` cuts each row into ceil(10/4) = 3
        // pieces (12 tasks >= 10 workers); with 4 workers it cuts whole rows.
        let spans = run_policy(TaskPolicy::Segments, 30, 4, 10);
        assert_eq!(spans.len(), 12);
        assert_eq!(spans[0], (0, 1, 0, 10));
        assert_eq!(spans[2], (0, 1, 20, 30));
        let spans = run_policy(TaskPolicy::Segments, 30, 4, 4);
        assert!(spans.iter().all(|t| t.2 == 0 && t.3 == 30));
    }

    #[test]
    fn guided_segments_use_pixels_then_segments() {
        // Proves: the pixel-guided policy starts with whole rows and ends in row segments no
        // smaller than MIN_SEGMENT_PIXELS (except a row's remainder).
        let spans = run_policy(TaskPolicy::GuidedSegments { k: 2 }, 100, 50, 4);
        assert!(spans[0].1 - spans[0].0 > 1 && spans[0].3 == 100);
        assert!(spans.iter().any(|t| t.3 - t.2 < 100));
        assert!(
            spans
                .iter()
                .all(|t| t.3 - t.2 >= MIN_SEGMENT_PIXELS || t.3 == 100)
        );
    }

    #[test]
    fn task_timings_are_recorded() {
        // Proves: each accepted task records its worker, queue wait (submit -> lease), the
        // reported render and worker wait, and transfer = lease->complete - both.
        let (mut s, clock) = farm();
        let job = s.submit(submission(2)).unwrap();
        let w = s.register("w");
        clock.advance(Duration::from_millis(5));
        let a = lease(&mut s, w);
        clock.advance(Duration::from_millis(30));
        let report = TaskReport {
            render: Duration::from_millis(20),
            worker_wait: Duration::from_millis(4),
        };
        s.complete_timed(w, a.lease_id, &row(0, 1), &Counters::default(), report)
            .unwrap();
        assert!(
            s.job(job).unwrap().timings.is_empty(),
            "empty while running"
        );
        let b = lease(&mut s, w);
        done(&mut s, w, &b);
        let t = s.job(job).unwrap().timings;
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].worker_id, w);
        assert_eq!(t[0].queue_wait, Duration::from_millis(5));
        assert_eq!(t[0].render, Duration::from_millis(20));
        assert_eq!(t[0].transfer, Duration::from_millis(6));
        assert_eq!(t[1].queue_wait, Duration::from_millis(35));
        assert_eq!(t[1].leased_at, Duration::from_millis(30));
    }

    #[test]
    fn policies_parse_and_print() {
        // Proves: the flag syntax round-trips and bad names are refused.
        for s in [
            "rows:1",
            "rows:8",
            "guided:2",
            "segments",
            "guided-segments:3",
        ] {
            assert_eq!(TaskPolicy::parse(s).unwrap().to_string(), s);
        }
        assert_eq!(
            TaskPolicy::parse("guided").unwrap(),
            TaskPolicy::Guided { k: 2 }
        );
        assert!(TaskPolicy::parse("rows:0").is_err());
        assert!(TaskPolicy::parse("fifo").is_err());
    }

    #[tokio::test(start_paused = true)]
    async fn leases_expire_on_paused_tokio_time() {
        // Proves: with the service's clock (tokio time), a lease expires exactly after the
        // timeout and not before, without sleeping for real.
        let config = SchedulerConfig {
            lease_timeout: Duration::from_secs(30),
            ..SchedulerConfig::default()
        };
        let mut s = Scheduler::new(config, Arc::new(crate::server::TokioClock::default()));
        let job = s.submit(submission(1)).unwrap();
        let w = s.register("w");
        lease(&mut s, w);
        tokio::time::advance(Duration::from_secs(29)).await;
        assert!(s.expire_due().is_empty());
        tokio::time::advance(Duration::from_secs(1)).await;
        assert_eq!(s.expire_due(), vec![job]);
        assert_eq!(lease(&mut s, w).y0, 0, "the task is back in the queue");
    }
}
