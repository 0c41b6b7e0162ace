//! `/metrics` agrees with the job summary once a job has finished.

mod common;
mod web;
use common::*;
use std::time::Duration;
use web::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_match_the_job_summary() {
    // Proves: after one job on two workers, /metrics shows 1 finished job, rows rendered =
    // image height, rays by kind = the summary's counters, lease expiries and tasks = the
    // summary's, 2 live workers, and an RPC latency histogram per method whose buckets are
    // cumulative and end in its count.
    let (config, http) = with_http(test_config(Duration::from_secs(10)), None);
    let master = Master::start(config).await;
    let ws = [
        Worker::start(&master.url, "m0", 1),
        Worker::start(&master.url, "m1", 1),
    ];
    let mut client = master.client().await;
    let path = scene("spd/balls-2.nff");
    let job = submit(&mut client, &path, &sized(64, 48)).await;
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), octofarm_proto::v1::JobState::Finished);
    let summary = done.summary.clone().expect("summary");

    let answer = tokio::task::spawn_blocking(move || get(http, "/metrics", &[]))
        .await
        .unwrap();
    assert_eq!(answer.status, 200);
    assert!(
        answer
            .header("content-type")
            .is_some_and(|c| c.starts_with("text/plain; version=0.0.4"))
    );
    let text = answer.text();
    let m = |series: &str| -> f64 {
        sample(&text, series).unwrap_or_else(|| panic!("no {series} in\n{text}"))
    };
    assert_eq!(m("octofarm_jobs{state=\"finished\"}"), 1.0);
    for st in [
        "queued",
        "running",
        "paused",
        "assembling",
        "cancelled",
        "failed",
    ] {
        assert_eq!(m(&format!("octofarm_jobs{{state=\"{st}\"}}")), 0.0, "{st}");
    }
    assert_eq!(m("octofarm_rows_rendered_total"), 48.0);
    let counter = |name: &str| -> f64 {
        summary
            .counters
            .iter()
            .find(|c| c.name == name)
            .map_or(0.0, |c| c.value as f64)
    };
    let mut rays = 0.0;
    for kind in [
        "primary",
        "shadow",
        "reflected",
        "refracted",
        "total_internal",
    ] {
        let v = m(&format!("octofarm_rays_cast_total{{kind=\"{kind}\"}}"));
        assert_eq!(v, counter(&format!("rays_{kind}")), "rays {kind}");
        rays += v;
    }
    assert_eq!(counter("rays_primary"), 64.0 * 48.0, "one eye ray a pixel");
    assert!(rays >= 64.0 * 48.0);
    assert_eq!(
        m("octofarm_lease_expiries_total"),
        f64::from(summary.expired_leases)
    );
    let tasks: u32 = summary.workers.iter().map(|w| w.tasks).sum();
    assert_eq!(m("octofarm_tasks_completed_total"), f64::from(tasks));
    assert_eq!(
        m("octofarm_late_results_total"),
        f64::from(summary.late_results)
    );
    assert_eq!(m("octofarm_workers{state=\"live\"}"), 2.0);
    assert_eq!(m("octofarm_workers{state=\"lost\"}"), 0.0);

    // RPC latency: one SubmitJob; a CompleteTask per run of up to DEFAULT_RUN_ROWS
    // one-row tasks at least.
    let submit = "method=\"octofarm.v1.JobService/SubmitJob\"";
    assert_eq!(
        m(&format!("octofarm_rpc_duration_seconds_count{{{submit}}}")),
        1.0
    );
    let complete = "method=\"octofarm.v1.WorkerService/CompleteTask\"";
    let count = m(&format!(
        "octofarm_rpc_duration_seconds_count{{{complete}}}"
    ));
    let runs = tasks.div_ceil(octofarm_worker::DEFAULT_RUN_ROWS);
    assert!(
        count >= f64::from(runs),
        "{count} CompleteTask calls < {runs} runs of {tasks} tasks"
    );
    let buckets: Vec<f64> = text
        .lines()
        .filter(|l| {
            l.starts_with(&format!(
                "octofarm_rpc_duration_seconds_bucket{{{complete},"
            ))
        })
        .map(|l| l.rsplit_once(' ').unwrap().1.parse().unwrap())
        .collect();
    assert!(buckets.len() > 2);
    assert!(
        buckets.windows(2).all(|w| w[0] <= w[1]),
        "cumulative: {buckets:?}"
    );
    assert_eq!(*buckets.last().unwrap(), count, "+Inf bucket = count");

    for w in ws {
        w.stop().await;
    }
    master.stop().await;
}
