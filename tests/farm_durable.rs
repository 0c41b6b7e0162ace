//! The durable master: the real `octofarm serve --data-dir` binary SIGKILLed mid-job and
//! restarted on the same directory finishes the job byte-identical, re-renders only rows
//! that were not stored, and `octofarm rm` reclaims a finished job's space; a corrupted log
//! is reported and its job comes back FAILED instead of being used.

mod common;
use common::*;
use octofarm_proto::v1;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// The `octofarm` binary of this build (cargo builds it for `cli/tests`).
fn master_binary() -> PathBuf {
    let w = worker_binary();
    let bin = w.with_file_name(format!("octofarm{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: cargo build --release --bins",
        bin.display()
    );
    bin
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn serve(port: u16, dir: &Path) -> Child {
    Command::new(master_binary())
        .args([
            "serve",
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--lease-timeout",
            "2",
        ])
        .arg("--data-dir")
        .arg(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("octofarm serve starts")
}

async fn connect(url: &str) -> octofarm_master::client::JobClient {
    for _ in 0..200 {
        if let Ok(c) = octofarm_master::client::connect(url).await {
            return c;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    panic!("master at {url} never came up");
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("octofarm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sigkilled_master_resumes_its_job_byte_identical() {
    // Proves: every row acknowledged before SIGKILL is back after the restart (rows_done
    // right after restart >= the last count seen), the restarted master renders only the
    // rest, the job keeps its id and the PNG equals the local render byte for byte.
    let path = scene("spd/balls-3.nff");
    // About 2 s of rendering for one single-threaded worker: time to kill it mid-job.
    let mut settings = sized(256, 256);
    settings.spp = 16;
    let expected = local_png(&path, &settings);
    let dir = tmp_dir("durable");
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}");
    let mut master = serve(port, &dir);
    let mut client = connect(&url).await;
    let workers = [Worker::start(&url, "w0", 1)];
    let job = submit(&mut client, &path, &settings).await;
    let seen = wait_for(&mut client, job, |j| j.rows_done >= 24).await;
    master.kill().expect("SIGKILL");
    master.wait().unwrap();
    let acked_before_kill = seen.rows_done;
    assert!(
        acked_before_kill < 256,
        "killed mid-job (raise the size if this fails)"
    );

    let mut master = serve(port, &dir);
    let mut client = connect(&url).await;
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished, "{:?}", done.error);
    // The restarted master accepted only rows it did not have: the rest came from disk.
    let after: u32 = rows_by_name(&done).iter().map(|(_, r)| r).sum();
    let stored = 256 - after;
    assert!(
        stored >= acked_before_kill,
        "no acknowledged row lost: {stored} stored < {acked_before_kill} seen"
    );
    let report = workers.into_iter().next().unwrap().stop().await;
    // Every row the worker was told "accepted" by the first master is among the stored.
    let acked_by_first = report.rows - u64::from(after);
    assert!(
        acked_by_first <= u64::from(stored),
        "{acked_by_first} > {stored}"
    );
    assert!(
        fetch(&mut client, job).await == expected,
        "byte-identical after the crash"
    );
    let png = dir.join(format!("job-{job}.png"));
    assert_eq!(std::fs::read(&png).unwrap(), expected, "the stored PNG too");
    println!(
        "rows seen before kill: {acked_before_kill}, stored: {stored}, acked by the first master: {acked_by_first}, rendered after restart: {after}"
    );

    // rm: a finished job goes away with its log and image.
    let log = dir.join("jobs").join(format!("job-{job}.log"));
    assert!(log.exists());
    client
        .delete_job(v1::DeleteJobRequest { job_id: job })
        .await
        .unwrap();
    assert!(!log.exists() && !png.exists(), "space reclaimed");
    let gone = client
        .get_job(v1::GetJobRequest { job_id: job })
        .await
        .unwrap_err();
    assert_eq!(gone.code(), tonic::Code::NotFound);
    master.kill().unwrap();
    master.wait().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corrupted_log_is_reported_and_not_used() {
    // Proves: a job whose log has a flipped byte in a stored row comes back FAILED with the
    // store's message after a restart, and the master says so on stderr; rm still removes it.
    let path = scene("spd/balls-2.nff");
    let settings = sized(16, 4);
    let dir = tmp_dir("corrupt");
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}");
    let mut master = serve(port, &dir);
    let mut client = connect(&url).await;
    let w = Worker::start(&url, "w", 1);
    let job = submit(&mut client, &path, &settings).await;
    assert_eq!(
        wait_final(&mut client, job).await.state(),
        v1::JobState::Finished
    );
    w.stop().await;
    master.kill().unwrap();
    master.wait().unwrap();

    let log = dir.join("jobs").join(format!("job-{job}.log"));
    let mut bytes = std::fs::read(&log).unwrap();
    let at = bytes.len() - 100; // inside the last stored rows
    bytes[at] ^= 0x40;
    std::fs::write(&log, &bytes).unwrap();
    let mut master = serve(port, &dir);
    let mut client = connect(&url).await;
    let j = client
        .get_job(v1::GetJobRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(j.state(), v1::JobState::Failed);
    assert!(j.error.contains("corrupt"), "{}", j.error);
    client
        .delete_job(v1::DeleteJobRequest { job_id: job })
        .await
        .unwrap();
    master.kill().unwrap();
    let out = master.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("CRC mismatch"),
        "reported on stderr: {stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
