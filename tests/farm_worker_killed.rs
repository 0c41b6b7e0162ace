//! A worker process killed with SIGKILL mid-job: its leases expire, others finish the job.

mod common;
use common::*;
use octofarm_proto::v1;
use std::process::{Command, Stdio};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_worker_s_rows_are_rendered_elsewhere() {
    // Proves: SIGKILL of the real `octofarm-worker` binary while it holds leases does not
    // stop the job: the leases expire, another worker takes them, the image is identical.
    let path = scene("spd/balls-2.nff");
    // 16 samples a pixel, so the job is far from done when the worker is killed.
    let settings = octofarm_shared::RenderSettings {
        spp: 16,
        ..sized(128, 600)
    };
    let master = Master::start(test_config(Duration::from_millis(600))).await;
    let mut child = Command::new(worker_binary())
        .args([
            "--master",
            &master.url,
            "--threads",
            "1",
            "--name",
            "doomed",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn octofarm-worker");
    let mut client = master.client().await;
    let job = submit(&mut client, &path, &settings).await;
    let seen = wait_for(&mut client, job, |j| j.rows_done >= 5).await;
    child.kill().expect("SIGKILL the worker");
    child.wait().unwrap();
    assert_eq!(seen.state(), v1::JobState::Running, "killed before the end");

    let survivor = Worker::start(&master.url, "survivor", 1);
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    let rows = rows_by_name(&done);
    let doomed = rows.iter().find(|(n, _)| n == "doomed").map_or(0, |r| r.1);
    assert!(
        doomed > 0 && doomed < 600,
        "the killed worker did part of the job: {rows:?}"
    );
    assert!(fetch(&mut client, job).await == local_png(&path, &settings));
    survivor.stop().await;
    master.stop().await;
}
