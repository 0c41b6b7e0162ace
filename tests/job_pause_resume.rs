//! Pause and resume: a job paused mid-run gets no new leases while another job runs (the
//! tasks it had leased finish), and once resumed it finishes byte-identical to a local
//! render.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_paused_job_waits_while_another_runs_then_finishes_identical() {
    // Proves: paused after its first rows, job P stays PAUSED with rows left while job Q,
    // submitted after the pause, renders completely on the only worker; resumed, P
    // finishes and its PNG equals `render --local` byte for byte.
    let path = scene("spd/balls-3.nff");
    // About 0.5 s for one single-threaded worker: time to pause it mid-job.
    let mut settings = sized(128, 128);
    settings.spp = 16;
    let expected = local_png(&path, &settings);
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let mut client = master.client().await;
    let p = submit(&mut client, &path, &settings).await;
    let worker = Worker::start(&master.url, "only", 1);
    wait_for(&mut client, p, |j| j.rows_done >= 4).await;
    let paused = client
        .pause_job(v1::PauseJobRequest { job_id: p })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(paused.state(), v1::JobState::Paused);
    let q = submit(&mut client, &path, &sized(32, 16)).await;
    let q_done = wait_final(&mut client, q).await;
    assert_eq!(q_done.state(), v1::JobState::Finished, "{}", q_done.error);
    // Q is done, so is every task of P the worker had leased before the pause (it
    // renders in lease order): P has taken none since.
    let held = client
        .get_job(v1::GetJobRequest { job_id: p })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(held.state(), v1::JobState::Paused);
    assert!(held.rows_done < 128, "rows left: {}", held.rows_done);
    assert_eq!(held.active_workers, 0, "no lease on the paused job");
    let resumed = client
        .resume_job(v1::ResumeJobRequest { job_id: p })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(resumed.state(), v1::JobState::Running);
    let done = wait_final(&mut client, p).await;
    assert_eq!(done.state(), v1::JobState::Finished, "{}", done.error);
    assert!(fetch(&mut client, p).await == expected, "byte-identical");
    println!(
        "paused at {} rows (of 128) while job {q} rendered",
        held.rows_done
    );
    worker.stop().await;
    master.stop().await;
}
