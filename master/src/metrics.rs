//! `/metrics`: the farm in Prometheus' text exposition format (version 0.0.4), and the
//! tower layer that times every gRPC call.
//!
//! Owns: the RPC latency histograms ([`RpcLatency`], filled by [`RpcLayer`] on the tonic
//! server) and formatting a scheduler snapshot as metrics ([`render`]). Job, row, ray and
//! lease counts are read from the scheduler at scrape time, so they agree with the job
//! summaries by construction (jobs are never dropped from a master, so they only grow).
//! Hand-formatted: a few counters and one histogram type do not need a metrics crate, and
//! the exporter crates bring an HTTP server of their own. Must not touch: scheduling, or the
//! requests and responses it times (the layer only reads the path).

use crate::job::{JobState, JobView, WorkerView};
use std::fmt::Write as _;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

/// Upper bounds (seconds) of the RPC latency buckets: 0.5 ms to 10 s, so both a heartbeat
/// on loopback and a LeaseTask long poll (up to `MAX_LEASE_WAIT`, 5 s) land in a bucket.
pub const LATENCY_BUCKETS: [f64; 14] = [
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0,
];

/// The gRPC methods timed one by one; any other path is counted as `other` (so a client
/// cannot grow the label set).
const METHODS: [&str; 15] = [
    "octofarm.v1.JobService/SubmitJob",
    "octofarm.v1.JobService/GetJob",
    "octofarm.v1.JobService/ListJobs",
    "octofarm.v1.JobService/WatchJob",
    "octofarm.v1.JobService/CancelJob",
    "octofarm.v1.JobService/FetchImage",
    "octofarm.v1.WorkerService/Register",
    "octofarm.v1.WorkerService/LeaseTask",
    "octofarm.v1.WorkerService/Heartbeat",
    "octofarm.v1.WorkerService/CompleteTask",
    "octofarm.v1.WorkerService/ReleaseTask",
    "octofarm.v1.WorkerService/FetchScene",
    "grpc.health.v1.Health/Check",
    "grpc.health.v1.Health/Watch",
    "other",
];

/// One histogram: cumulative-on-output bucket counts, a count and a sum.
#[derive(Debug, Default)]
struct Histogram {
    /// Observations per bucket (not cumulative); the last slot is +Inf.
    buckets: [AtomicU64; LATENCY_BUCKETS.len() + 1],
    /// Observations.
    count: AtomicU64,
    /// Sum of observations, in nanoseconds.
    sum_ns: AtomicU64,
}

impl Histogram {
    fn observe(&self, d: Duration) {
        let s = d.as_secs_f64();
        let ix = LATENCY_BUCKETS
            .iter()
            .position(|&b| s <= b)
            .unwrap_or(LATENCY_BUCKETS.len());
        self.buckets[ix].fetch_add(1, Ordering::Relaxed);
        self.count.fetch_add(1, Ordering::Relaxed);
        self.sum_ns
            .fetch_add(d.as_nanos() as u64, Ordering::Relaxed);
    }
}

/// Latency of every gRPC call by method: time from the request's arrival to its response
/// headers (for streams, to the stream's start; for LeaseTask, including its long poll).
#[derive(Debug)]
pub struct RpcLatency {
    /// One histogram per entry of `METHODS`.
    by_method: Vec<Histogram>,
    /// Serialises a scrape against itself only (observations are lock-free).
    scrape: Mutex<()>,
}

impl Default for RpcLatency {
    fn default() -> Self {
        RpcLatency {
            by_method: METHODS.iter().map(|_| Histogram::default()).collect(),
            scrape: Mutex::new(()),
        }
    }
}

impl RpcLatency {
    /// Record one call to `path` (`/package.Service/Method`).
    pub fn observe(&self, path: &str, d: Duration) {
        let name = path.strip_prefix('/').unwrap_or(path);
        let ix = METHODS
            .iter()
            .position(|m| *m == name)
            .unwrap_or(METHODS.len() - 1);
        self.by_method[ix].observe(d);
    }

    /// Calls recorded for `method` (`Service/Method` or a full path); for tests.
    pub fn count(&self, method: &str) -> u64 {
        METHODS
            .iter()
            .position(|m| m.ends_with(method.trim_start_matches('/')))
            .map(|ix| self.by_method[ix].count.load(Ordering::Relaxed))
            .unwrap_or(0)
    }

    fn write(&self, out: &mut String) {
        let _guard = self.scrape.lock().unwrap_or_else(|p| p.into_inner());
        help(
            out,
            "octofarm_rpc_duration_seconds",
            "histogram",
            "gRPC calls from arrival to response headers (streams: to their start), by method.",
        );
        for (m, h) in METHODS.iter().zip(&self.by_method) {
            let count = h.count.load(Ordering::Relaxed);
            if count == 0 {
                continue;
            }
            let mut cumulative = 0;
            for (i, b) in h.buckets.iter().enumerate() {
                cumulative += b.load(Ordering::Relaxed);
                let le = LATENCY_BUCKETS
                    .get(i)
                    .map_or("+Inf".to_string(), |b| b.to_string());
                let _ = writeln!(
                    out,
                    "octofarm_rpc_duration_seconds_bucket{{method=\"{m}\",le=\"{le}\"}} {cumulative}"
                );
            }
            let sum = h.sum_ns.load(Ordering::Relaxed) as f64 / 1e9;
            let _ = writeln!(
                out,
                "octofarm_rpc_duration_seconds_sum{{method=\"{m}\"}} {sum}"
            );
            let _ = writeln!(
                out,
                "octofarm_rpc_duration_seconds_count{{method=\"{m}\"}} {count}"
            );
        }
    }
}

/// A tower layer for the tonic server that times each call into an [`RpcLatency`].
#[derive(Debug, Clone)]
pub struct RpcLayer(pub Arc<RpcLatency>);

impl<S> tower::Layer<S> for RpcLayer {
    type Service = RpcTimed<S>;

    fn layer(&self, inner: S) -> RpcTimed<S> {
        RpcTimed {
            inner,
            latency: self.0.clone(),
        }
    }
}

/// The service [`RpcLayer`] wraps around the tonic routes.
#[derive(Debug, Clone)]
pub struct RpcTimed<S> {
    inner: S,
    latency: Arc<RpcLatency>,
}

impl<S, B> tower::Service<http::Request<B>> for RpcTimed<S>
where
    S: tower::Service<http::Request<B>>,
    S::Future: Send + 'static,
{
    type Response = S::Response;
    type Error = S::Error;
    type Future = Pin<Box<dyn Future<Output = Result<S::Response, S::Error>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<B>) -> Self::Future {
        let path = req.uri().path().to_string();
        let latency = self.latency.clone();
        let start = Instant::now();
        let fut = self.inner.call(req);
        Box::pin(async move {
            let res = fut.await;
            latency.observe(&path, start.elapsed());
            res
        })
    }
}

fn help(out: &mut String, name: &str, kind: &str, text: &str) {
    let _ = writeln!(out, "# HELP {name} {text}");
    let _ = writeln!(out, "# TYPE {name} {kind}");
}

/// Every job state, in the order of the state table.
const STATES: [JobState; 7] = [
    JobState::Queued,
    JobState::Running,
    JobState::Paused,
    JobState::Assembling,
    JobState::Finished,
    JobState::Cancelled,
    JobState::Failed,
];

/// The ray kinds, as the renderer's counter names (`rays_<kind>`).
const RAY_KINDS: [&str; 5] = [
    "primary",
    "shadow",
    "reflected",
    "refracted",
    "total_internal",
];

/// The whole exposition: farm state from `jobs` and `workers`, then RPC latencies.
pub fn render(jobs: &[JobView], workers: &[WorkerView], rpc: &RpcLatency) -> String {
    let mut out = String::new();
    help(
        &mut out,
        "octofarm_jobs",
        "gauge",
        "Jobs on this master by state.",
    );
    for st in STATES {
        let n = jobs.iter().filter(|j| j.state == st).count();
        let _ = writeln!(out, "octofarm_jobs{{state=\"{}\"}} {n}", st.name());
    }
    let sum = |f: &dyn Fn(&JobView) -> u64| -> u64 { jobs.iter().map(f).sum() };
    let counters: [(&str, &str, u64); 5] = [
        (
            "octofarm_rows_rendered_total",
            "Scanlines accepted from workers, over every job.",
            sum(&|j| u64::from(j.rows_done)),
        ),
        (
            "octofarm_tasks_completed_total",
            "Tasks accepted from workers, over every job.",
            sum(&|j| j.shares.iter().map(|s| u64::from(s.tasks)).sum()),
        ),
        (
            "octofarm_lease_expiries_total",
            "Leases that expired without a heartbeat (their tasks went back to the queue).",
            sum(&|j| u64::from(j.expired_leases)),
        ),
        (
            "octofarm_late_results_total",
            "Results dropped as late duplicates.",
            sum(&|j| u64::from(j.late_results)),
        ),
        (
            "octofarm_failed_tasks_total",
            "Tasks workers reported failed.",
            sum(&|j| u64::from(j.failed_tasks)),
        ),
    ];
    for (name, text, v) in counters {
        help(&mut out, name, "counter", text);
        let _ = writeln!(out, "{name} {v}");
    }
    help(
        &mut out,
        "octofarm_rays_cast_total",
        "counter",
        "Rays cast by the workers, by kind (the renderer's rays_* counters), over every job.",
    );
    for kind in RAY_KINDS {
        let name = format!("rays_{kind}");
        let v: u64 = jobs
            .iter()
            .flat_map(|j| j.counters.to_pairs())
            .filter(|(n, _)| *n == name)
            .map(|(_, v)| v)
            .sum();
        let _ = writeln!(out, "octofarm_rays_cast_total{{kind=\"{kind}\"}} {v}");
    }
    help(
        &mut out,
        "octofarm_render_seconds_total",
        "counter",
        "Rendering time the workers reported, over every job.",
    );
    let busy: f64 = jobs
        .iter()
        .flat_map(|j| &j.shares)
        .map(|s| s.busy.as_secs_f64())
        .sum();
    let _ = writeln!(out, "octofarm_render_seconds_total {busy}");
    help(
        &mut out,
        "octofarm_workers",
        "gauge",
        "Registered workers: live (called within the lease timeout) or lost.",
    );
    let live = workers.iter().filter(|w| w.live).count();
    let _ = writeln!(out, "octofarm_workers{{state=\"live\"}} {live}");
    let _ = writeln!(
        out,
        "octofarm_workers{{state=\"lost\"}} {}",
        workers.len() - live
    );
    help(
        &mut out,
        "octofarm_leases_live",
        "gauge",
        "Tasks leased to workers right now.",
    );
    let leases: usize = workers.iter().map(|w| w.leases.len()).sum();
    let _ = writeln!(out, "octofarm_leases_live {leases}");
    rpc.write(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_buckets_are_cumulative_and_unknown_paths_are_other() {
        let rpc = RpcLatency::default();
        rpc.observe("/octofarm.v1.JobService/GetJob", Duration::from_micros(300));
        rpc.observe("/octofarm.v1.JobService/GetJob", Duration::from_millis(30));
        rpc.observe("/nobody/Knows", Duration::from_secs(60));
        let text = render(&[], &[], &rpc);
        let get = "method=\"octofarm.v1.JobService/GetJob\"";
        assert!(text.contains(&format!(
            "octofarm_rpc_duration_seconds_bucket{{{get},le=\"0.0005\"}} 1"
        )));
        assert!(text.contains(&format!(
            "octofarm_rpc_duration_seconds_bucket{{{get},le=\"0.025\"}} 1"
        )));
        assert!(text.contains(&format!(
            "octofarm_rpc_duration_seconds_bucket{{{get},le=\"0.05\"}} 2"
        )));
        assert!(text.contains(&format!(
            "octofarm_rpc_duration_seconds_bucket{{{get},le=\"+Inf\"}} 2"
        )));
        assert!(text.contains(&format!("octofarm_rpc_duration_seconds_count{{{get}}} 2")));
        assert!(
            text.contains("octofarm_rpc_duration_seconds_bucket{method=\"other\",le=\"10\"} 0")
        );
        assert!(
            text.contains("octofarm_rpc_duration_seconds_bucket{method=\"other\",le=\"+Inf\"} 1")
        );
        assert!(text.contains("octofarm_jobs{state=\"finished\"} 0"));
        assert_eq!(rpc.count("JobService/GetJob"), 2);
    }
}
