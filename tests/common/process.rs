//! A real `octofarm serve --data-dir` process for the tests where restarts matter: started
//! on a fixed port, SIGKILLed (killed when dropped), started again on the same directory.
//! Must not sleep where an event can be awaited (connecting polls, as a client would).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// The `octofarm` binary of this build (cargo builds it for `cli/tests`).
pub fn master_binary() -> PathBuf {
    let w = super::worker_binary();
    let bin = w.with_file_name(format!("octofarm{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: cargo build --release --bins",
        bin.display()
    );
    bin
}

/// A port free right now on 127.0.0.1.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A fresh, empty directory under the system's temp dir.
pub fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("octofarm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A served master; SIGKILLed when dropped.
pub struct Served {
    child: Child,
    /// Its URL.
    pub url: String,
}

impl Served {
    /// `octofarm serve` on 127.0.0.1:`port` with its data in `dir` (lease timeout 2 s).
    pub fn start(port: u16, dir: &Path) -> Served {
        let child = Command::new(master_binary())
            .args([
                "serve",
                "--listen",
                &format!("127.0.0.1:{port}"),
                "--lease-timeout",
                "2",
            ])
            .arg("--data-dir")
            .arg(dir)
            .env_remove("OCTOFARM_TOKEN")
            .env_remove("OCTOFARM_TOKEN_FILE")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("octofarm serve starts");
        Served {
            child,
            url: format!("http://127.0.0.1:{port}"),
        }
    }

    /// A client, once the master answers.
    pub async fn client(&self) -> super::JobClient {
        for _ in 0..400 {
            if let Ok(c) = super::client::connect(&self.url).await {
                return c;
            }
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
        panic!("master at {} never came up", self.url);
    }

    /// SIGKILL it and wait until it is gone.
    pub fn kill9(mut self) {
        self.child.kill().expect("SIGKILL");
        self.child.wait().unwrap();
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
