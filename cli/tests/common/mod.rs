//! Helpers for the CLI tests that need a master: the `octofarm` binary without a token in
//! its environment, and a real `octofarm serve` on a free port, killed when dropped.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// The `octofarm` binary of this build, with no token from the environment.
pub fn octofarm() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_octofarm"));
    c.env_remove("OCTOFARM_TOKEN")
        .env_remove("OCTOFARM_TOKEN_FILE")
        .env_remove("OCTOFARM_MASTER");
    c
}

/// A served master, killed when dropped.
pub struct Serve(Child);

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `octofarm serve` on a free port with `data`; its URL, read from its first line.
pub fn serve(data: &Path) -> (Serve, String) {
    let mut child = octofarm()
        .args(["serve", "--listen", "127.0.0.1:0", "--data-dir"])
        .arg(data)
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
    (Serve(child), format!("http://{addr}"))
}

/// A fresh, empty directory under the system's temp dir.
pub fn tmp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("octofarm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
