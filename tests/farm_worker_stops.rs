//! A worker asked to stop (SIGTERM / ctrl-c in the binary) hands in what it rendered and
//! returns the leases it prefetched, so nothing waits for a lease to expire.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stopping_worker_returns_its_leases() {
    // Proves: with a lease timeout far longer than the test's limit, a job whose first
    // worker stops mid-way still finishes promptly on a second worker, and no lease expired.
    let path = scene("spd/balls-2.nff");
    // 16 samples a pixel: ~1 s of rendering, so the job is far from done when the first
    // worker stops (it holds at most a few runs of 8 rows).
    let settings = octofarm_shared::RenderSettings {
        spp: 16,
        ..sized(128, 400)
    };
    let master = Master::start(test_config(Duration::from_secs(3600))).await;
    let first = Worker::start(&master.url, "leaving", 1);
    let mut client = master.client().await;
    let job = submit(&mut client, &path, &settings).await;
    wait_for(&mut client, job, |j| j.rows_done >= 5).await;
    let report = first.stop().await;
    assert!(report.rows > 0);
    let left = poll_until(&mut client, job, |j| j.active_workers == 0).await;
    assert!(left.rows_done < left.rows_total, "stopped before the end");
    let second = Worker::start(&master.url, "staying", 1);
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    assert_eq!(done.summary.as_ref().unwrap().expired_leases, 0);
    assert!(fetch(&mut client, job).await == local_png(&path, &settings));
    second.stop().await;
    master.stop().await;
}
