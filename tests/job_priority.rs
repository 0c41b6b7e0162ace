//! Priorities with one worker: the job of highest priority finishes first, equal
//! priorities finish oldest first, and SetJobPriority reorders jobs still waiting.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;

async fn submit_with(client: &mut JobClient, name: &str, priority: i32) -> u64 {
    let bytes = std::fs::read(scene("spd/balls-2.nff")).unwrap();
    client::submit_request(
        client,
        v1::SubmitJobRequest {
            scene: bytes,
            scene_name: "balls-2.nff".into(),
            settings: Some((&sized(32, 16)).into()),
            name: name.into(),
            priority,
            ..Default::default()
        },
    )
    .await
    .unwrap()
    .job_id
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_worker_renders_jobs_by_priority_then_age() {
    // Proves: submitted before the only worker starts as low, low, high, low-then-raised
    // to 9, the jobs finish (finished_unix_us) in the order raised, high, low, low.
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let mut client = master.client().await;
    let low1 = submit_with(&mut client, "low1", 0).await;
    let low2 = submit_with(&mut client, "low2", 0).await;
    let high = submit_with(&mut client, "high", 5).await;
    let raised = submit_with(&mut client, "raised", 0).await;
    let job = client
        .set_job_priority(v1::SetJobPriorityRequest {
            job_id: raised,
            priority: 9,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(job.priority, 9);
    let worker = Worker::start(&master.url, "only", 1);
    let mut finished = Vec::new();
    for id in [low1, low2, high, raised] {
        let done = wait_final(&mut client, id).await;
        assert_eq!(done.state(), v1::JobState::Finished, "{}", done.error);
        assert!(done.finished_unix_us >= done.started_unix_us);
        finished.push((done.finished_unix_us, done.name));
    }
    finished.sort_unstable();
    let order: Vec<&str> = finished.iter().map(|(_, n)| n.as_str()).collect();
    assert_eq!(order, ["raised", "high", "low1", "low2"]);
    worker.stop().await;
    master.stop().await;
}
