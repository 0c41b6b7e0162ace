//! The dashboard's Cancel button is as durable as gRPC CancelJob: a job cancelled from the
//! web page is still cancelled after the master restarts on the same data directory.

mod common;
mod web;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;
use web::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dashboard_cancel_survives_a_master_restart() {
    // Proves: POST /jobs/{id}/cancel answers 303, the job is Cancelled at once, and a new
    // master on the same directory restores it Cancelled (not queued again); a second job
    // left alone comes back still queued, so the restore itself is not what cancels.
    let dir = std::env::temp_dir().join(format!("octofarm-dash-cancel-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let durable = |c: octofarm_master::MasterConfig| octofarm_master::MasterConfig {
        data_dir: Some(dir.clone()),
        ..c
    };
    let (config, http) = with_http(durable(test_config(Duration::from_secs(10))), None);
    let master = Master::start(config).await;
    let mut client = master.client().await;
    let path = scene("spd/balls-2.nff");
    // No workers: both jobs stay queued.
    let cancelled = submit(&mut client, &path, &sized(16, 8)).await;
    let kept = submit(&mut client, &path, &sized(16, 8)).await;
    let answer = tokio::task::spawn_blocking(move || {
        request(http, "POST", &format!("/jobs/{cancelled}/cancel"), &[])
    })
    .await
    .unwrap();
    assert_eq!(answer.status, 303, "{answer:?}");
    let state = |c: &mut octofarm_master::client::JobClient, id| {
        let mut c = c.clone();
        async move {
            c.get_job(v1::GetJobRequest { job_id: id })
                .await
                .unwrap()
                .into_inner()
                .state()
        }
    };
    assert_eq!(state(&mut client, cancelled).await, v1::JobState::Cancelled);
    master.stop().await;

    let master = Master::start(durable(test_config(Duration::from_secs(10)))).await;
    let mut client = master.client().await;
    assert_eq!(state(&mut client, cancelled).await, v1::JobState::Cancelled);
    assert_eq!(state(&mut client, kept).await, v1::JobState::Queued);
    master.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}
