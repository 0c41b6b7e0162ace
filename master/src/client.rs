//! Client helpers for the `JobService`: connect, submit, follow, fetch, and the job summary
//! in the thesis' terms. Used by the `octofarm` client commands and by the tests.
//!
//! Owns: client-side calls and formatting of a job. Must not touch: terminal handling
//! (progress bars live in `octofarm-cli`) or the server.

use crate::error::FarmError;
use octofarm_proto::auth::{Access, Bearer};
use octofarm_proto::v1::job_service_client::JobServiceClient;
use octofarm_proto::{MAX_MESSAGE_BYTES, v1};
use octofarm_shared::RenderSettings;
use std::fmt::Write as _;
use tokio_stream::StreamExt;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

/// A connected job client (sending the token, if any, on every call).
pub type JobClient = JobServiceClient<InterceptedService<Channel, Bearer>>;

/// The master URL when neither `--master` nor `OCTOFARM_MASTER` says.
pub const DEFAULT_MASTER: &str = "http://127.0.0.1:50051";

/// Connect to a master's client face (no token, plain TCP).
pub async fn connect(url: &str) -> Result<JobClient, FarmError> {
    connect_with(url, &Access::default()).await
}

/// Connect to a master's client face with a token and/or a CA to trust.
pub async fn connect_with(url: &str, access: &Access) -> Result<JobClient, FarmError> {
    let bearer = access.bearer().map_err(FarmError::Other)?;
    let channel = access
        .endpoint(url)
        .map_err(FarmError::Other)?
        .tcp_nodelay(true)
        .connect()
        .await
        .map_err(|e| {
            // The transport's own message is only "transport error": add its causes, once
            // each (tonic's connect error prints its source and also returns it).
            FarmError::Other(format!(
                "cannot reach the master at {url}: {}",
                octofarm_proto::log::chain(&e)
            ))
        })?;
    Ok(JobServiceClient::with_interceptor(channel, bearer)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES))
}

/// Submit a scene; returns the queued job.
pub async fn submit(
    client: &mut JobClient,
    scene: Vec<u8>,
    scene_name: &str,
    settings: &RenderSettings,
    rows_per_task: u32,
) -> Result<v1::Job, FarmError> {
    submit_request(
        client,
        v1::SubmitJobRequest {
            scene,
            scene_name: scene_name.to_string(),
            settings: Some(settings.into()),
            rows_per_task,
            ..Default::default()
        },
    )
    .await
}

/// Submit a whole request (name, labels, priority too); returns the queued job.
pub async fn submit_request(
    client: &mut JobClient,
    req: v1::SubmitJobRequest,
) -> Result<v1::Job, FarmError> {
    let resp = client.submit_job(req).await?.into_inner();
    resp.job
        .ok_or_else(|| FarmError::Other("master sent no job".into()))
}

/// Every job `req` selects, oldest first, following the pages (its page_token is the
/// starting point).
pub async fn list_all(
    client: &mut JobClient,
    mut req: v1::ListJobsRequest,
) -> Result<Vec<v1::Job>, FarmError> {
    let mut jobs = Vec::new();
    loop {
        let page = client.list_jobs(req.clone()).await?.into_inner();
        jobs.extend(page.jobs);
        if page.next_page_token.is_empty() {
            return Ok(jobs);
        }
        req.page_token = page.next_page_token;
    }
}

/// Follow a job until it reaches a final state, calling `on_progress` on every message.
pub async fn wait(
    client: &mut JobClient,
    job_id: u64,
    mut on_progress: impl FnMut(&v1::JobProgress),
) -> Result<v1::Job, FarmError> {
    let mut stream = client
        .watch_job(v1::WatchJobRequest {
            job_id,
            include_pixels: false,
        })
        .await?
        .into_inner();
    while let Some(msg) = stream.next().await {
        let msg = msg?;
        on_progress(&msg);
        if let Some(job) = msg.job
            && job.state().is_final()
        {
            return Ok(job);
        }
    }
    // The stream ended early (master shutting down): report the last known state.
    Ok(client
        .get_job(v1::GetJobRequest { job_id })
        .await?
        .into_inner())
}

/// The PNG of a finished job (FAILED_PRECONDITION if it is not finished).
pub async fn fetch_image(client: &mut JobClient, job_id: u64) -> Result<Vec<u8>, FarmError> {
    let mut stream = client
        .fetch_image(v1::FetchImageRequest { job_id })
        .await?
        .into_inner();
    let mut png = Vec::new();
    while let Some(chunk) = stream.next().await {
        let chunk = chunk?;
        png.reserve(chunk.total_size as usize);
        png.extend_from_slice(&chunk.data);
    }
    Ok(png)
}

/// The state's lowercase name.
pub fn state_name(job: &v1::Job) -> &'static str {
    match job.state() {
        v1::JobState::Unspecified => "unknown",
        v1::JobState::Queued => "queued",
        v1::JobState::Running => "running",
        v1::JobState::Assembling => "assembling",
        v1::JobState::Finished => "finished",
        v1::JobState::Cancelled => "cancelled",
        v1::JobState::Failed => "failed",
        v1::JobState::Paused => "paused",
    }
}

/// One line per job for `octofarm jobs`; then, indented, the workers lost on it and why it
/// failed, when there is anything to say. The
/// first line ends with the job's name, priority and labels, when set.
pub fn format_job_line(job: &v1::Job) -> String {
    let mut line = format!(
        "{:>5}  {:<10}  {:>5}/{:<5}  {:>2} workers  {}x{}  {}",
        job.job_id,
        state_name(job),
        job.rows_done,
        job.rows_total,
        job.active_workers,
        job.width,
        job.height,
        job.scene_name
    );
    if !job.name.is_empty() {
        let _ = write!(line, "  name {}", job.name);
    }
    if job.priority != 0 {
        let _ = write!(line, "  priority {}", job.priority);
    }
    let mut labels: Vec<_> = job.labels.iter().collect();
    labels.sort_unstable();
    for (k, v) in labels {
        let _ = write!(line, "  {k}={v}");
    }
    if let Some(lost) = lost_workers(job) {
        let _ = write!(line, "\n       {lost}");
    }
    if !job.error.is_empty() {
        let _ = write!(line, "\n       error: {}", job.error);
    }
    line
}

/// `workers lost: 3 (host-a x3)`, or `None` when no worker was lost on the job.
pub fn lost_workers(job: &v1::Job) -> Option<String> {
    let lost = &job.summary.as_ref()?.lost_workers;
    let total: u32 = lost.iter().map(|l| l.registrations).sum();
    (total > 0).then(|| {
        let each: Vec<String> = lost
            .iter()
            .map(|l| format!("{} x{}", l.name, l.registrations))
            .collect();
        format!("workers lost: {total} ({})", each.join(", "))
    })
}

/// Per-worker task timings (render, transfer, worker-side wait, queue wait), from the
/// summary's task records: count, mean and max in milliseconds.
fn write_task_timings(out: &mut String, s: &v1::JobSummary) {
    if s.tasks.is_empty() {
        return;
    }
    let mut ids: Vec<u64> = s.tasks.iter().map(|t| t.worker_id).collect();
    ids.sort_unstable();
    ids.dedup();
    let _ = writeln!(
        out,
        "task timings, ms (mean / max): render, transfer (lease to result minus render and worker wait), worker wait, queue wait (ready to lease)"
    );
    let stat = |ts: &[&v1::TaskTiming], f: fn(&v1::TaskTiming) -> u64| -> String {
        let sum: u64 = ts.iter().map(|t| f(t)).sum();
        let max = ts.iter().map(|t| f(t)).max().unwrap_or(0);
        format!(
            "{:.2} / {:.2}",
            sum as f64 / ts.len().max(1) as f64 / 1000.0,
            max as f64 / 1000.0
        )
    };
    let all: Vec<&v1::TaskTiming> = s.tasks.iter().collect();
    let groups = ids
        .iter()
        .map(|id| {
            (
                format!("worker {id:>3}"),
                all.iter()
                    .copied()
                    .filter(|t| t.worker_id == *id)
                    .collect::<Vec<_>>(),
            )
        })
        .chain(std::iter::once(("all       ".to_string(), all.clone())));
    for (label, ts) in groups {
        let _ = writeln!(
            out,
            "  {label} {:>6} tasks  render {}  transfer {}  worker wait {}  queue wait {}",
            ts.len(),
            stat(&ts, |t| t.render_us),
            stat(&ts, |t| t.transfer_us),
            stat(&ts, |t| t.worker_wait_us),
            stat(&ts, |t| t.queue_wait_us),
        );
    }
}

/// The job summary: wall time, per-worker rows/busy/share, EU, counters.
pub fn format_summary(job: &v1::Job) -> String {
    let mut out = String::new();
    let s = job.summary.clone().unwrap_or_default();
    let _ = writeln!(
        out,
        "job {} ({}, {}x{}): {}, {}/{} rows",
        job.job_id,
        job.scene_name,
        job.width,
        job.height,
        state_name(job),
        job.rows_done,
        job.rows_total
    );
    if !job.error.is_empty() {
        let _ = writeln!(out, "error: {}", job.error);
    }
    let _ = writeln!(
        out,
        "wall time T(N): {:.3} s, {:.1} rows/s",
        s.wall_us as f64 / 1e6,
        s.rows_per_second
    );
    for w in &s.workers {
        let busy_share = if s.wall_us > 0 {
            w.busy_us as f64 / s.wall_us as f64 * 100.0
        } else {
            0.0
        };
        let _ = writeln!(
            out,
            "  worker {:>3} {:<20} {:>6} rows ({:>5.1} %)  busy {:.3} s ({:.0} % of wall)",
            w.worker_id,
            w.name,
            w.rows,
            w.share * 100.0,
            w.busy_us as f64 / 1e6,
            busy_share
        );
    }
    write_task_timings(&mut out, &s);
    if s.effective_utilisation > 0.0 {
        let _ = writeln!(
            out,
            "effective utilisation EU = T(1)/(T(N)*N) = {:.1} % (N = {}, T(1) estimated as the sum of busy times = {:.3} s)",
            s.effective_utilisation * 100.0,
            s.workers.len(),
            s.t1_estimate_us as f64 / 1e6
        );
    }
    if let Some(lost) = lost_workers(job) {
        let _ = writeln!(out, "{lost}");
    }
    if s.expired_leases + s.late_results + s.failed_tasks > 0 {
        let _ = writeln!(
            out,
            "expired leases {}, late results dropped {}, failed tasks {}",
            s.expired_leases, s.late_results, s.failed_tasks
        );
    }
    let counters: Vec<String> = s
        .counters
        .iter()
        .filter(|c| c.value > 0)
        .map(|c| format!("{} {}", c.name, c.value))
        .collect();
    if !counters.is_empty() {
        let _ = writeln!(out, "counters: {}", counters.join(", "));
    }
    if !job.image_path.is_empty() {
        let _ = writeln!(out, "image: {}", job.image_path);
    }
    out
}
