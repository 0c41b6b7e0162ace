//! Two jobs submitted together both finish, each byte-identical to its local render.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_jobs_submitted_together_both_finish_correctly() {
    // Proves: jobs queue FIFO, share the workers, and neither's rows leak into the other.
    let (a, sa) = (scene("spd/balls-2.nff"), sized(64, 48));
    let (b, sb) = (scene("thesis/image1.nff"), sized(48, 64));
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let ws = [
        Worker::start(&master.url, "w0", 1),
        Worker::start(&master.url, "w1", 1),
    ];
    let mut client = master.client().await;
    let ja = submit(&mut client, &a, &sa).await;
    let jb = submit(&mut client, &b, &sb).await;
    let (da, db) = (
        wait_final(&mut client, ja).await,
        wait_final(&mut client, jb).await,
    );
    assert_eq!(da.state(), v1::JobState::Finished);
    assert_eq!(db.state(), v1::JobState::Finished);
    assert!(
        fetch(&mut client, ja).await == local_png(&a, &sa),
        "job A differs"
    );
    assert!(
        fetch(&mut client, jb).await == local_png(&b, &sb),
        "job B differs"
    );
    let list = client
        .list_jobs(v1::ListJobsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        list.jobs.iter().map(|j| j.job_id).collect::<Vec<_>>(),
        vec![ja, jb]
    );
    for w in ws {
        w.stop().await;
    }
    master.stop().await;
}
