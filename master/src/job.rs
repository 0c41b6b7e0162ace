//! What a job is, as every part of the master sees it: ids, states, submissions, the
//! policies that cut it into tasks, and read-only views of jobs and workers.
//!
//! Owns: these plain data types and their small helpers. Must not touch: scheduling (the
//! [`crate::scheduler`] changes them), storage, the wire (`grpc::convert`).
//!
//! Job states, as in the `.proto`:
//!
//! | state      | meaning                                         | next states                   |
//! |------------|-------------------------------------------------|-------------------------------|
//! | Queued     | accepted, no task leased yet                    | Running, Paused, Cancelled    |
//! | Running    | at least one task leased or done                | Assembling, Paused, Cancelled, Failed |
//! | Paused     | no new leases; leased tasks still finish        | Queued/Running (resume), Assembling (its leased tasks were the last rows), Cancelled, Failed |
//! | Assembling | every row is in; the PNG is being written       | Finished, Failed              |
//! | Finished   | the image is written and can be fetched         | (final)                       |
//! | Cancelled  | a client cancelled it; its leases revoked       | Queued/Running (retry)        |
//! | Failed     | it cannot finish (see `error`)                  | Queued/Running (retry)        |
//!
//! Which job the next lease comes from: the highest [`JobMeta::priority`], then the lowest id
//! (the oldest), decided at lease time only (leased tasks are not taken back).

pub use crate::pixels::PixelFormat;
use octofarm_shared::{Counters, RenderSettings};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// A job's id, never reused on one data directory (the store keeps the next one).
pub type JobId = u64;
/// A worker's id, valid until the master restarts.
pub type WorkerId = u64;
/// A lease's id, never reused on one master run.
pub type LeaseId = u64;

/// How a job is cut into tasks. Tasks are cut lazily, at lease time, from the part of the
/// image not yet handed out (top to bottom, left to right), so a policy may look at how
/// much is left and how many workers are live. `W` below = live workers (seen within the
/// lease timeout), `H` = image rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskPolicy {
    /// `n` whole scanlines per task (the thesis: n = 1).
    Rows(u32),
    /// Guided self-scheduling: `ceil(remaining rows / (k * W))` whole rows, at least 1.
    Guided {
        /// Chunks per worker of what is left (larger = smaller chunks).
        k: u32,
    },
    /// One row per task, but when workers outnumber rows (`W > H`) each row is cut into
    /// `ceil(W / H)` segments, so there are at least as many tasks as workers (the
    /// thesis' remedy for a farm wider than the image).
    Segments,
    /// Guided self-scheduling over pixels: `ceil(remaining pixels / (k * W))` pixels, at
    /// least [`MIN_SEGMENT_PIXELS`]; whole rows while the chunk is a row or more, row
    /// segments once it is less (the tail of a job, or a farm wider than the image).
    GuidedSegments {
        /// Chunks per worker of what is left.
        k: u32,
    },
}

/// The smallest task `GuidedSegments` cuts, in pixels: below this the per-task message
/// overhead outweighs any balance gained.
pub const MIN_SEGMENT_PIXELS: u32 = 32;

/// The policy the master runs when neither a submit nor `serve` says
/// (chosen from the measurements and simulations in `docs/scaling.md`).
pub const DEFAULT_POLICY: TaskPolicy = TaskPolicy::Rows(1);

impl TaskPolicy {
    /// Parse `rows:N`, `guided:K`, `segments`, `guided-segments:K` (`:K` defaults to 2,
    /// `rows` alone means one row).
    pub fn parse(s: &str) -> Result<TaskPolicy, String> {
        let (name, arg) = match s.split_once(':') {
            Some((n, a)) => (n, Some(a)),
            None => (s, None),
        };
        let num = |default: u32| -> Result<u32, String> {
            match arg {
                None => Ok(default),
                Some(a) => match a.parse::<u32>() {
                    Ok(v) if v >= 1 => Ok(v),
                    _ => Err(format!("policy {s:?}: {a:?} is not a whole number >= 1")),
                },
            }
        };
        match name {
            "rows" => Ok(TaskPolicy::Rows(num(1)?)),
            "guided" => Ok(TaskPolicy::Guided { k: num(2)? }),
            "segments" if arg.is_none() => Ok(TaskPolicy::Segments),
            "guided-segments" => Ok(TaskPolicy::GuidedSegments { k: num(2)? }),
            _ => Err(format!(
                "unknown policy {s:?} (rows:N, guided:K, segments, guided-segments:K)"
            )),
        }
    }
}

impl std::fmt::Display for TaskPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TaskPolicy::Rows(n) => write!(f, "rows:{n}"),
            TaskPolicy::Guided { k } => write!(f, "guided:{k}"),
            TaskPolicy::Segments => write!(f, "segments"),
            TaskPolicy::GuidedSegments { k } => write!(f, "guided-segments:{k}"),
        }
    }
}

/// See the state table in the module doc.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobState {
    /// Accepted, nothing leased yet.
    Queued,
    /// Some task leased or done.
    Running,
    /// All rows in, image being written.
    Assembling,
    /// Image written.
    Finished,
    /// Cancelled by a client.
    Cancelled,
    /// Cannot finish.
    Failed,
    /// No new leases until resumed; leased tasks still finish.
    Paused,
}

impl JobState {
    /// Finished, Cancelled or Failed.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            JobState::Finished | JobState::Cancelled | JobState::Failed
        )
    }

    /// Lowercase name for messages.
    pub fn name(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Assembling => "assembling",
            JobState::Finished => "finished",
            JobState::Cancelled => "cancelled",
            JobState::Failed => "failed",
            JobState::Paused => "paused",
        }
    }

    /// Parse a [`JobState::name`].
    pub fn parse(s: &str) -> Option<JobState> {
        [
            JobState::Queued,
            JobState::Running,
            JobState::Paused,
            JobState::Assembling,
            JobState::Finished,
            JobState::Cancelled,
            JobState::Failed,
        ]
        .into_iter()
        .find(|j| j.name() == s)
    }
}

/// What a user names a job by and how urgent it is (`submit --name --label --priority`),
/// checked by [`crate::limits::check_meta`].
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobMeta {
    /// A name for listings; empty = none.
    #[serde(default)]
    pub name: String,
    /// Labels, key -> value.
    #[serde(default)]
    pub labels: BTreeMap<String, String>,
    /// Higher runs first; equal priorities run oldest first.
    #[serde(default)]
    pub priority: i32,
}

/// Which jobs a listing shows, and where a page starts.
#[derive(Debug, Clone, Default)]
pub struct JobQuery {
    /// Only this state.
    pub state: Option<JobState>,
    /// Only jobs with exactly this name.
    pub name: Option<String>,
    /// Only jobs carrying every one of these labels.
    pub labels: BTreeMap<String, String>,
    /// Only jobs with a larger id (the previous page's last).
    pub after: JobId,
    /// Most jobs in the page (at least 1).
    pub limit: usize,
}

impl JobQuery {
    /// Whether a job with this state and meta is selected (paging aside).
    pub fn matches(&self, state: JobState, meta: &JobMeta) -> bool {
        self.state.is_none_or(|s| s == state)
            && self.name.as_ref().is_none_or(|n| *n == meta.name)
            && self
                .labels
                .iter()
                .all(|(k, v)| meta.labels.get(k) == Some(v))
    }
}

/// What a job's summary is made of, as stored when the job ends and restored after a
/// restart, so that the job reads the same before and after.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// When its first task was leased (microseconds since the Unix epoch).
    pub started_unix_us: Option<u64>,
    /// When it reached its final state.
    pub finished_unix_us: Option<u64>,
    /// T(N): first lease to last row.
    pub wall: Duration,
    /// Per-worker shares, by worker id.
    pub shares: Vec<Share>,
    /// Merged counters.
    pub counters: Counters,
    /// Accepted tasks' timings, in completion order.
    pub timings: Vec<TaskTiming>,
    /// Late duplicate results dropped.
    pub late_results: u32,
    /// Leases that expired.
    pub expired_leases: u32,
    /// Tasks reported failed.
    pub failed_tasks: u32,
}

/// What a client submits, already parsed and checked by the service.
#[derive(Debug, Clone)]
pub struct Submission {
    /// Name for listings and parser messages.
    pub scene_name: String,
    /// The scene text.
    pub scene: Arc<Vec<u8>>,
    /// Content hash of `scene`.
    pub scene_hash: String,
    /// Settings, with width and height made explicit.
    pub settings: RenderSettings,
    /// Image width (>= 1).
    pub width: u32,
    /// Image height (>= 1).
    pub height: u32,
    /// Scanlines per task; `None` = the scheduler's default.
    pub rows_per_task: Option<u32>,
    /// What the master keeps of each pixel: 8-bit for the PNG (every submit today), floats
    /// only for a job with a float output.
    pub output: PixelFormat,
    /// Name, labels and priority.
    pub meta: JobMeta,
}

/// One accepted task's timing, as the master saw it (thesis ch. IV: where the time went).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskTiming {
    /// Who rendered it.
    pub worker_id: WorkerId,
    /// First scanline.
    pub y0: u32,
    /// One past the last scanline.
    pub y1: u32,
    /// First pixel of a row segment (0 for whole rows).
    pub x0: u32,
    /// One past the last pixel (`width` for whole rows).
    pub x1: u32,
    /// Lease time, from the job's first lease.
    pub leased_at: Duration,
    /// Queue wait: from the task being ready (submit, or requeue) to its lease.
    pub queue_wait: Duration,
    /// Render time, as the worker measured it.
    pub render: Duration,
    /// Time it waited in the worker's prefetch queue, as the worker measured it.
    pub worker_wait: Duration,
    /// Transfer: lease to completion minus render and worker wait, i.e. the task's trip to
    /// the worker and the result's trip back (both ends measured, see `docs/scaling.md`).
    pub transfer: Duration,
}

/// One worker's part in a job.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Share {
    /// Worker id.
    pub worker_id: WorkerId,
    /// Worker name.
    pub name: String,
    /// Rows accepted from it (rows it finished; a row cut into segments counts for the
    /// worker that handed in its last piece).
    pub rows: u32,
    /// Pixels accepted from it (exact under every policy).
    pub pixels: u64,
    /// Tasks accepted from it.
    pub tasks: u32,
    /// Rendering time it reported.
    pub busy: Duration,
}

/// A read-only snapshot of a worker (for the dashboard; the gRPC API has no worker listing).
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerView {
    /// Id.
    pub id: WorkerId,
    /// Name it registered with.
    pub name: String,
    /// Process id it registered with (0 = not told).
    pub pid: u32,
    /// Render threads it registered with (0 = not told).
    pub threads: u32,
    /// Called within the lease timeout.
    pub live: bool,
    /// Its live leases as (job, y0, y1).
    pub leases: Vec<(JobId, u32, u32)>,
    /// Rows accepted from it over every job.
    pub rows: u64,
    /// Rendering time it reported over every job.
    pub busy: Duration,
    /// Time since it registered.
    pub registered_for: Duration,
    /// Time since its last call.
    pub last_seen_ago: Duration,
}

/// A read-only snapshot of a job.
#[derive(Debug, Clone)]
pub struct JobView {
    /// Id.
    pub id: JobId,
    /// Scene name.
    pub scene_name: String,
    /// Scene hash.
    pub scene_hash: String,
    /// Settings (explicit size).
    pub settings: RenderSettings,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// State.
    pub state: JobState,
    /// Rows done.
    pub rows_done: u32,
    /// Scanlines per task (`TaskPolicy::Rows`); 0 for the other policies.
    pub rows_per_task: u32,
    /// How the job is cut into tasks.
    pub policy: TaskPolicy,
    /// Per-task timings, in completion order; filled once the job is Assembling or final
    /// (empty while it runs, so progress snapshots stay small).
    pub timings: Vec<TaskTiming>,
    /// Workers holding a live lease on it.
    pub active_workers: u32,
    /// Why it failed.
    pub error: Option<String>,
    /// Where the PNG was written.
    pub image_path: Option<PathBuf>,
    /// Time since submit.
    pub queued_for: Duration,
    /// T(N): first lease to last row (or to now while running).
    pub wall: Duration,
    /// Per-worker shares, by worker id.
    pub shares: Vec<Share>,
    /// Merged counters.
    pub counters: Counters,
    /// Late duplicate results dropped.
    pub late_results: u32,
    /// Leases that expired.
    pub expired_leases: u32,
    /// Tasks reported failed.
    pub failed_tasks: u32,
    /// Registrations lost while holding a task of it, as (worker name, how many), by name.
    pub lost_workers: Vec<(String, u32)>,
    /// Name, labels and priority.
    pub meta: JobMeta,
    /// Submit time, microseconds since the Unix epoch.
    pub submitted_unix_us: u64,
    /// First lease, microseconds since the Unix epoch.
    pub started_unix_us: Option<u64>,
    /// Final state reached, microseconds since the Unix epoch.
    pub finished_unix_us: Option<u64>,
}

impl JobView {
    /// T(1) estimate: the sum of the workers' busy times.
    pub fn t1_estimate(&self) -> Duration {
        self.shares.iter().map(|s| s.busy).sum()
    }

    /// EU = T(1) / (T(N) * N), N = workers that contributed; `None` before any row.
    pub fn effective_utilisation(&self) -> Option<f64> {
        let n = self.shares.len() as f64;
        let wall = self.wall.as_secs_f64();
        (n > 0.0 && wall > 0.0).then(|| self.t1_estimate().as_secs_f64() / (wall * n))
    }

    /// Rows per second over the wall time.
    pub fn rows_per_second(&self) -> f64 {
        let wall = self.wall.as_secs_f64();
        if wall > 0.0 {
            f64::from(self.rows_done) / wall
        } else {
            0.0
        }
    }
}
