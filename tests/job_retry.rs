//! Retry: a job cancelled mid-run and retried renders only the rows it did not have, and
//! finishes byte-identical to a local render.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_retried_job_keeps_its_finished_rows() {
    // Proves: cancelled with R of 128 rows done (worker "before"), then retried and
    // rendered by another worker ("after"), the job finishes with "after" credited with
    // exactly 128 - R rows and "before" with R: no finished row was rendered again;
    // the PNG equals `render --local` byte for byte.
    let path = scene("spd/balls-3.nff");
    let mut settings = sized(128, 128);
    settings.spp = 16;
    let expected = local_png(&path, &settings);
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let mut client = master.client().await;
    let job = submit(&mut client, &path, &settings).await;
    let before = Worker::start(&master.url, "before", 1);
    wait_for(&mut client, job, |j| j.rows_done >= 4).await;
    let cancelled = client
        .cancel_job(v1::CancelJobRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(cancelled.state(), v1::JobState::Cancelled);
    before.stop().await;
    let kept = client
        .get_job(v1::GetJobRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    let r = kept.rows_done;
    assert!((4..128).contains(&r), "cancelled mid-job: {r} rows");
    let retried = client
        .retry_job(v1::RetryJobRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(retried.state(), v1::JobState::Running);
    assert_eq!(retried.rows_done, r, "finished rows kept");
    assert_eq!(retried.finished_unix_us, 0);
    let after = Worker::start(&master.url, "after", 1);
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished, "{}", done.error);
    let mut rows = rows_by_name(&done);
    rows.sort();
    assert_eq!(
        rows,
        vec![("after".to_string(), 128 - r), ("before".to_string(), r)],
        "each row rendered once"
    );
    assert!(fetch(&mut client, job).await == expected, "byte-identical");
    // A finished job cannot be retried.
    let refused = client
        .retry_job(v1::RetryJobRequest { job_id: job })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::FailedPrecondition);
    println!("cancelled at {r} of 128 rows; retry rendered {}", 128 - r);
    after.stop().await;
    master.stop().await;
}
