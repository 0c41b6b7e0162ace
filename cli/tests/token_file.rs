//! `--token-file` keeps the token out of `ps`: a real `octofarm serve --token-file` requires
//! the file's first line, and `octofarm jobs --token-file` with the same file is let in,
//! with another file's token refused (UNAUTHENTICATED), and an empty file is an error
//! before anything is sent.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

fn octofarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_octofarm"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("octofarm-tokenfile-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// A served master, killed when dropped.
struct Serve(std::process::Child);

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn jobs(url: &str, token_file: &PathBuf) -> Output {
    octofarm()
        .args(["jobs", "--master", url, "--token-file"])
        .arg(token_file)
        .env_remove("OCTOFARM_TOKEN")
        .output()
        .unwrap()
}

#[test]
fn serve_and_clients_read_the_token_from_a_file() {
    let (good, bad, empty) = (tmp("good"), tmp("bad"), tmp("empty"));
    std::fs::write(&good, "s3cret-token\n").unwrap();
    std::fs::write(&bad, "other-token\n").unwrap();
    std::fs::write(&empty, "\n").unwrap();
    let mut child = octofarm()
        .args(["serve", "--listen", "127.0.0.1:0", "--data-dir"])
        .arg(tmp("data"))
        .arg("--token-file")
        .arg(&good)
        .env_remove("OCTOFARM_TOKEN")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let serve = Serve(child);
    // The master's first line: "octofarm master listening on ADDR, token required, ...".
    let mut line = String::new();
    BufReader::new(stderr).read_line(&mut line).unwrap();
    assert!(line.contains("token required"), "{line}");
    let addr = line
        .split("listening on ")
        .nth(1)
        .and_then(|r| r.split([',', ' ']).next())
        .unwrap_or_else(|| panic!("no address in {line:?}"));
    let url = format!("http://{addr}");

    let ok = jobs(&url, &good);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let refused = jobs(&url, &bad);
    assert_eq!(refused.status.code(), Some(1));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.to_lowercase().contains("token"), "{err}");
    let none = jobs(&url, &empty);
    assert_eq!(none.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&none.stderr).contains("the first line is empty"),
        "{}",
        String::from_utf8_lossy(&none.stderr)
    );
    drop(serve);
}
