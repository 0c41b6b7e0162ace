//! The real `octofarm-worker` that cannot work says why and exits with its own status
//! instead of retrying forever: a wrong token (4, UNAUTHENTICATED), a client's token
//! (5, PERMISSION_DENIED), a `--master` without a scheme (3); an unreachable master is
//! retried with backoff, each retry logged.

mod common;
use common::*;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

const WORKER_TOKEN: &str = "worker-s3cret";
const CLIENT_TOKEN: &str = "client-s3cret";

/// `octofarm-worker` with `args` (one thread, no token from the environment), stderr piped.
fn spawn_worker(args: &[&str]) -> Child {
    Command::new(worker_binary())
        .args(["--threads", "1"])
        .args(args)
        .env_remove("OCTOFARM_TOKEN")
        .env_remove("OCTOFARM_TOKEN_FILE")
        .env_remove("OCTOFARM_MASTER")
        .env_remove("RUST_LOG")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn octofarm-worker")
}

/// Its stderr, line by line, as the lines come.
fn lines(child: &mut Child) -> mpsc::Receiver<String> {
    let stderr = child.stderr.take().expect("stderr piped");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// Run the worker to its exit: (exit status, everything it wrote on stderr). A worker
/// still running after [`TIMEOUT`] is killed and fails the test.
fn run_to_exit(args: &[&str]) -> (Option<i32>, String) {
    let mut child = spawn_worker(args);
    let rx = lines(&mut child);
    let mut text = String::new();
    loop {
        match rx.recv_timeout(TIMEOUT) {
            Ok(line) => {
                text.push_str(&line);
                text.push('\n');
            }
            // stderr closed: the process is gone.
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("octofarm-worker {args:?} did not exit; stderr so far:\n{text}");
            }
        }
    }
    let status = child.wait().expect("wait for octofarm-worker");
    (status.code(), text)
}

fn master_config() -> octofarm_master::MasterConfig {
    octofarm_master::MasterConfig {
        worker_token: Some(WORKER_TOKEN.into()),
        client_token: Some(CLIENT_TOKEN.into()),
        ..test_config(Duration::from_secs(10))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_with_a_wrong_token_exits_4_and_says_unauthenticated() {
    // Proves: a wrong token ends the worker at its first call with status 4 and a line
    // naming the refusal and the flag to fix; the token itself is never printed.
    let master = Master::start(master_config()).await;
    let url = master.url.clone();
    let (code, stderr) = tokio::task::spawn_blocking(move || {
        run_to_exit(&["--master", &url, "--token", "not-the-token"])
    })
    .await
    .unwrap();
    assert_eq!(code, Some(4), "stderr:\n{stderr}");
    assert!(
        stderr.contains("the master refused this worker (Unauthenticated): wrong token")
            && stderr.contains("--worker-token"),
        "stderr:\n{stderr}"
    );
    assert!(
        !stderr.contains("not-the-token"),
        "the secret stays out: {stderr}"
    );
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_with_a_clients_token_exits_5_and_says_permission_denied() {
    // Proves: a client's credential is known but not a worker's: status 5, and the line
    // says which role it has and which one WorkerService wants.
    let master = Master::start(master_config()).await;
    let url = master.url.clone();
    let (code, stderr) = tokio::task::spawn_blocking(move || {
        run_to_exit(&["--master", &url, "--token", CLIENT_TOKEN])
    })
    .await
    .unwrap();
    assert_eq!(code, Some(5), "stderr:\n{stderr}");
    assert!(
        stderr.contains("(PermissionDenied): a client credential may not call WorkerService"),
        "stderr:\n{stderr}"
    );
    master.stop().await;
}

#[test]
fn a_master_url_without_a_scheme_exits_3_with_the_url_it_meant() {
    // Proves: `--master 127.0.0.1:50051` is refused before any connect, status 3, with the
    // URL to write instead.
    let (code, stderr) = run_to_exit(&["--master", "127.0.0.1:50051"]);
    assert_eq!(code, Some(3), "stderr:\n{stderr}");
    assert!(
        stderr.contains(
            "bad master URL \"127.0.0.1:50051\": it must start with http:// or https:// (e.g. http://127.0.0.1:50051)"
        ),
        "stderr:\n{stderr}"
    );
}

#[test]
fn an_unreachable_master_is_retried_and_each_retry_logged() {
    // Proves: with nothing listening the worker keeps trying (it does not exit) and logs
    // every retry with its number, the cause and the growing delay.
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let url = format!("http://127.0.0.1:{port}");
    let mut child = spawn_worker(&["--master", &url]);
    let rx = lines(&mut child);
    let mut retries = Vec::new();
    while retries.len() < 3 {
        let line = rx
            .recv_timeout(TIMEOUT)
            .unwrap_or_else(|e| panic!("no retry line ({e}); seen {retries:?}"));
        if line.contains("retry ") {
            retries.push(line);
        }
    }
    let still_running = child.try_wait().unwrap().is_none();
    let _ = child.kill();
    let _ = child.wait();
    assert!(still_running, "the worker keeps trying");
    for (i, line) in retries.iter().enumerate() {
        assert!(
            line.contains(&format!("master {url} unreachable"))
                && line.contains("Connection refused")
                && line.contains(&format!("retry {} in", i + 1)),
            "{line}"
        );
        // Each cause said once ("tcp connect error: tcp connect error" was the doubling).
        let parts: Vec<&str> = line.split(": ").collect();
        assert!(parts.windows(2).all(|w| w[0] != w[1]), "{line}");
    }
    assert!(
        retries[0].contains("in 0.1 s") && retries[2].contains("in 0.4 s"),
        "{retries:?}"
    );
}
