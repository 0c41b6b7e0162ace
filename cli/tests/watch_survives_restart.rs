//! A client following a job survives its master's restart: `submit --wait -o` (the same
//! follower as `watch` and `fetch --wait`) against a real `octofarm serve` that is
//! SIGKILLed and started again on the same port and data directory says once that it lost
//! the master, reconnects, and writes the finished image once a worker renders the job.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, Command, Stdio};
use tokio::sync::oneshot;

fn octofarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_octofarm"))
}

/// A served master, killed when dropped.
struct Serve(Child);

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `octofarm serve` on `listen` with `data`; its bound address, read from its first line.
fn serve(listen: &str, data: &Path) -> (Serve, String) {
    let mut child = octofarm()
        .args(["serve", "--listen", listen, "--data-dir"])
        .arg(data)
        .env_remove("OCTOFARM_TOKEN")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stderr.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .split("listening on ")
        .nth(1)
        .and_then(|r| r.split([',', ' ']).next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    (Serve(child), addr)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_wait_survives_a_master_restart() {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("octofarm-restart-{}", std::process::id()));
    let data = dir.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let (first, addr) = serve("127.0.0.1:0", &data);
    let url = format!("http://{addr}");

    // No worker yet: the job stays queued while the master goes away.
    let out = dir.join("out.png");
    let scene = format!("{}/../scenes/thesis/image1.nff", env!("CARGO_MANIFEST_DIR"));
    let mut client = octofarm()
        .args([
            "submit", "--master", &url, "--size", "16x12", "--wait", "-q", "-o",
        ])
        .arg(&out)
        .arg(&scene)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut errors: BufReader<ChildStderr> = BufReader::new(client.stderr.take().unwrap());
    let mut line = String::new();
    errors.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "job 1", "submit's first line");

    drop(first); // SIGKILL
    let (_second, again) = serve(&addr, &data);
    assert_eq!(again, addr);
    let (stop, stopped) = oneshot::channel::<()>();
    let worker = tokio::spawn(octofarm_worker::run(
        octofarm_worker::WorkerConfig {
            threads: 1,
            ..octofarm_worker::WorkerConfig::new(&url)
        },
        async {
            let _ = stopped.await;
        },
    ));

    let result = tokio::task::spawn_blocking(move || {
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut errors, &mut rest).unwrap();
        (client.wait_with_output().unwrap(), rest)
    })
    .await
    .unwrap();
    let _ = stop.send(());
    worker.await.unwrap().unwrap();

    let (output, stderr) = result;
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}{stderr}");
    assert_eq!(
        stderr.matches("lost the master").count(),
        1,
        "told once: {stderr}"
    );
    assert!(stdout.contains(": finished, 12/12 rows"), "{stdout}");
    assert_eq!(image::open(&out).unwrap().to_rgb8().dimensions(), (16, 12));
}
