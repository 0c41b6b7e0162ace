//! A worker that joins while a job runs gets work from it.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_joining_mid_job_gets_work() {
    // Proves: tasks are pulled, so a late worker takes rows of the running job.
    let path = scene("spd/balls-2.nff");
    // 16 samples a pixel: ~1 s of rendering on one worker, so the job is far
    // from done when the late worker joins (at 1 spp it could finish first).
    let settings = octofarm_shared::RenderSettings {
        spp: 16,
        ..sized(160, 480)
    };
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let first = Worker::start(&master.url, "early", 1);
    let mut client = master.client().await;
    let job = submit(&mut client, &path, &settings).await;
    let running = wait_for(&mut client, job, |j| j.rows_done >= 10).await;
    assert_eq!(
        running.state(),
        v1::JobState::Running,
        "job still running when the worker joins"
    );
    let late = Worker::start(&master.url, "late", 1);
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    let rows = rows_by_name(&done);
    let late_rows = rows.iter().find(|(n, _)| n == "late").map_or(0, |r| r.1);
    assert!(late_rows > 0, "the late worker got no rows: {rows:?}");
    assert!(fetch(&mut client, job).await == local_png(&path, &settings));
    first.stop().await;
    late.stop().await;
    master.stop().await;
}
