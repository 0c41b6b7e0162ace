//! A finished job reads the same after its master is SIGKILLed and restarted on the same
//! data directory: summary (wall time, rows and busy time per worker, counters, EU, task
//! timings), name, labels, priority and its submitted / started / finished instants.

mod common;
use common::process::{Served, free_port, tmp_dir};
use common::*;
use octofarm_proto::v1;

async fn get(client: &mut JobClient, job_id: u64) -> v1::Job {
    client
        .get_job(v1::GetJobRequest { job_id })
        .await
        .unwrap()
        .into_inner()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_finished_jobs_summary_is_the_same_after_a_restart() {
    // Proves: GetJob of a finished job after a SIGKILL and restart equals GetJob before it,
    // field by field (only queued_us, the time since submit, goes on), and the instants
    // are real and in order: submitted <= started <= finished.
    let path = scene("spd/balls-2.nff");
    let settings = sized(48, 32);
    let dir = tmp_dir("history");
    let port = free_port();
    let master = Served::start(port, &dir);
    let mut client = master.client().await;
    let worker = Worker::start(&master.url, "history-w", 1);
    let bytes = std::fs::read(&path).unwrap();
    let job = client::submit_request(
        &mut client,
        v1::SubmitJobRequest {
            scene: bytes,
            scene_name: "balls-2.nff".into(),
            settings: Some((&settings).into()),
            name: "history".into(),
            labels: [("shot".to_string(), "12".to_string())].into(),
            priority: 3,
            ..Default::default()
        },
    )
    .await
    .unwrap()
    .job_id;
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished, "{}", done.error);
    worker.stop().await;
    let mut before = get(&mut client, job).await;
    drop(client);
    master.kill9();

    let master = Served::start(port, &dir);
    let mut client = master.client().await;
    let mut after = get(&mut client, job).await;

    let s = before.summary.clone().unwrap();
    assert!(s.wall_us > 0 || s.tasks.iter().any(|t| t.render_us > 0));
    assert_eq!(s.workers.len(), 1);
    assert_eq!(s.workers[0].rows, 32);
    assert!(s.counters.iter().any(|c| c.value > 0), "counters kept");
    assert!(
        before.submitted_unix_us > 1_600_000_000_000_000,
        "a real instant"
    );
    assert!(before.submitted_unix_us <= before.started_unix_us);
    assert!(before.started_unix_us <= before.finished_unix_us);
    for j in [&mut before, &mut after] {
        j.summary.as_mut().unwrap().queued_us = 0;
    }
    assert_eq!(after.summary, before.summary, "the summary, field by field");
    assert_eq!(after, before, "the whole job, field by field");
    assert_eq!((after.name.as_str(), after.priority), ("history", 3));
    drop(master);
    let _ = std::fs::remove_dir_all(&dir);
}
