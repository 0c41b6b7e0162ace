//! Cancelling a job stops it and frees its workers for the next job.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_stops_the_job_and_frees_the_workers() {
    // Proves: after CancelJob no more rows are taken, leases are dropped, FetchImage says
    // FAILED_PRECONDITION, and the same workers then finish another job.
    let path = scene("spd/balls-2.nff");
    let big = sized(128, 4000);
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let ws = [
        Worker::start(&master.url, "w0", 1),
        Worker::start(&master.url, "w1", 1),
    ];
    let mut client = master.client().await;
    let job = submit(&mut client, &path, &big).await;
    wait_for(&mut client, job, |j| j.rows_done >= 4).await;
    let cancelled = client
        .cancel_job(v1::CancelJobRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(cancelled.state(), v1::JobState::Cancelled);
    let idle = poll_until(&mut client, job, |j| j.active_workers == 0).await;
    assert!(
        idle.rows_done < idle.rows_total,
        "cancel came before the end"
    );
    let err = client
        .fetch_image(v1::FetchImageRequest { job_id: job })
        .await
        .expect_err("no image for a cancelled job");
    assert_eq!(err.code(), tonic::Code::FailedPrecondition);

    let small = sized(32, 32);
    let next = submit(&mut client, &path, &small).await;
    let done = wait_final(&mut client, next).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    assert!(fetch(&mut client, next).await == local_png(&path, &small));
    let after = client
        .get_job(v1::GetJobRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        after.rows_done, idle.rows_done,
        "no rows accepted after cancel settled"
    );
    for w in ws {
        w.stop().await;
    }
    master.stop().await;
}
