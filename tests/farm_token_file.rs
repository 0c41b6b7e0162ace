//! The real `octofarm-worker --token-file` works for a master that requires a token: the
//! token is the file's first line (trimmed), never on the command line.

mod common;
use common::*;
use octofarm_proto::v1;
use std::process::{Command, Stdio};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_reads_its_token_from_a_file() {
    // Proves: a worker given only --token-file renders a token-protected master's job.
    let dir = std::env::temp_dir().join(format!("octofarm-worker-token-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let token_file = dir.join("token");
    std::fs::write(&token_file, "  worker-s3cret \nignored second line\n").unwrap();
    let master = Master::start(octofarm_master::MasterConfig {
        token: Some("worker-s3cret".into()),
        ..test_config(Duration::from_secs(10))
    })
    .await;
    let mut worker = Command::new(worker_binary())
        .args(["--master", &master.url, "--threads", "1", "--token-file"])
        .arg(&token_file)
        .env_remove("OCTOFARM_TOKEN")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn octofarm-worker");
    let access = octofarm_proto::auth::Access {
        token: Some("worker-s3cret".into()),
        ca: None,
    };
    let mut client = octofarm_master::client::connect_with(&master.url, &access)
        .await
        .unwrap();
    let path = scene("thesis/image1.nff");
    let settings = sized(24, 16);
    let job = submit(&mut client, &path, &settings).await;
    let done = wait_final(&mut client, job).await;
    worker.kill().unwrap();
    worker.wait().unwrap();
    assert_eq!(done.state(), v1::JobState::Finished);
    assert!(fetch(&mut client, job).await == local_png(&path, &settings));
    master.stop().await;
}
