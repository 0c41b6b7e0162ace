//! Docker and Compose for the container tests: whether an engine answers, which Compose CLI
//! works (`docker compose` or `docker-compose`), the images, and a compose project that is
//! always torn down (`Drop`, which also runs while a failed test unwinds). Every external
//! command runs with a deadline.
//!
//! Must not touch: the farm itself. It drives containers and binaries from outside only.
#![allow(dead_code)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Longest a single docker / compose command may take (image builds included).
pub const DOCKER_TIMEOUT: Duration = Duration::from_secs(180);

/// Set to 1 (as `.ci/run` does) to make a missing Docker engine a failure, not a skip.
pub const REQUIRE_ENV: &str = "OCTOFARM_REQUIRE_DOCKER";

/// Project names of test stacks start with this, then the test process id.
pub const PROJECT_PREFIX: &str = "octofarm-test-";

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Wait for `child` at most `timeout`; kill it if it overruns. `None` = it overran.
pub fn wait_bounded(child: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + timeout;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return Some(status),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(25)),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
        }
    }
}

/// Run a command to completion within `timeout`, capturing stdout and stderr.
pub fn run_bounded(cmd: &mut Command, timeout: Duration) -> Result<Output, String> {
    let what = format!("{cmd:?}");
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("{what}: cannot start: {e}"))?;
    // Drain both pipes on threads so a chatty command cannot block on a full pipe.
    let mut out = child.stdout.take().expect("stdout piped");
    let mut err = child.stderr.take().expect("stderr piped");
    let out_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = out.read_to_end(&mut v);
        v
    });
    let err_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = err.read_to_end(&mut v);
        v
    });
    let status = wait_bounded(&mut child, timeout);
    let stdout = out_t.join().unwrap_or_default();
    let stderr = err_t.join().unwrap_or_default();
    match status {
        Some(status) => Ok(Output {
            status,
            stdout,
            stderr,
        }),
        None => Err(format!(
            "{what}: no answer within {timeout:?}; stderr: {}",
            String::from_utf8_lossy(&stderr)
        )),
    }
}

/// Run a command that must succeed; its stdout, trimmed.
pub fn run_ok(cmd: &mut Command, timeout: Duration) -> String {
    let what = format!("{cmd:?}");
    let out = run_bounded(cmd, timeout).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.status.success(),
        "{what} failed ({}):\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// `docker ARGS...`, which must succeed; its stdout, trimmed.
pub fn docker(args: &[&str]) -> String {
    run_ok(Command::new("docker").args(args), DOCKER_TIMEOUT)
}

/// Does a Docker engine answer (`docker info`)?
pub fn engine_answers() -> bool {
    run_bounded(
        Command::new("docker").args(["info", "--format", "{{.ServerVersion}}"]),
        Duration::from_secs(30),
    )
    .is_ok_and(|o| o.status.success())
}

/// The Compose CLI that works here: `docker compose` (v2) or `docker-compose` (v1).
pub fn compose_cli() -> Option<Vec<String>> {
    let candidates: [&[&str]; 2] = [&["docker", "compose"], &["docker-compose"]];
    candidates.into_iter().find_map(|argv| {
        let ok = run_bounded(
            Command::new(argv[0]).args(&argv[1..]).arg("version"),
            Duration::from_secs(30),
        )
        .is_ok_and(|o| o.status.success());
        ok.then(|| argv.iter().map(|s| s.to_string()).collect())
    })
}

/// Whether the container test should run: the Compose CLI if Docker and Compose answer. If
/// not, it prints why the test is skipped and returns `None`, unless `OCTOFARM_REQUIRE_DOCKER=1`,
/// where it panics instead (CI must never pass the test silently).
pub fn docker_or_skip(test: &str) -> Option<Vec<String>> {
    let required = std::env::var(REQUIRE_ENV).is_ok_and(|v| v == "1");
    let found = if engine_answers() {
        compose_cli().ok_or("neither `docker compose` nor `docker-compose` works")
    } else {
        Err("no Docker engine answers (`docker info` failed)")
    };
    match found {
        Ok(cli) => Some(cli),
        Err(why) => {
            assert!(!required, "{test}: {why}, and {REQUIRE_ENV}=1 requires it");
            eprintln!("{test}: SKIPPED: {why} (set {REQUIRE_ENV}=1 to make this a failure)");
            None
        }
    }
}

/// The directory holding the binaries built by the same `cargo test` run (target/<profile>).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("target dir")
        .to_path_buf()
}

/// A binary from [`bin_dir`], which must exist.
pub fn binary(name: &str) -> PathBuf {
    let bin = bin_dir().join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: build it with `cargo test --workspace --release` (cli/ and worker/ tests make cargo build it) or `cargo build --release --workspace --bins`",
        bin.display()
    );
    bin
}

/// Build octofarm-master:TAG and octofarm-worker:TAG from the binaries in [`bin_dir`]
/// (no cargo build, nothing pulled).
pub fn build_images(tag: &str) {
    binary("octofarm");
    binary("octofarm-worker");
    let script = repo().join("docker").join("build-images.sh");
    run_ok(
        Command::new("bash")
            .arg(&script)
            .arg("--bin-dir")
            .arg(bin_dir())
            .args(["--tag", tag, "--quiet"]),
        DOCKER_TIMEOUT,
    );
}

/// Remove the test images of one tag (best effort).
pub fn remove_images(tag: &str) {
    for image in ["octofarm-master", "octofarm-worker"] {
        let _ = run_bounded(
            Command::new("docker").args(["rmi", &format!("{image}:{tag}")]),
            DOCKER_TIMEOUT,
        );
    }
}

/// A compose project from the repository's docker-compose.yml, torn down on drop
/// (`down -v --remove-orphans`), on success and failure alike.
pub struct Project {
    /// The project name (`-p`).
    pub name: String,
    cli: Vec<String>,
    env: Vec<(String, String)>,
    unset: Vec<String>,
    up: bool,
}

impl Project {
    /// A project named `name`, its compose variables set from `env`; nothing started yet.
    pub fn new(cli: Vec<String>, name: &str, env: &[(&str, &str)]) -> Project {
        Project {
            name: name.to_string(),
            cli,
            env: env
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            unset: Vec::new(),
            up: false,
        }
    }

    /// Keep a variable of this process out of compose's environment (e.g. OCTOFARM_NAME,
    /// which would give every scaled worker the same name).
    pub fn unset(&mut self, key: &str) {
        self.unset.push(key.to_string());
    }

    fn command(&self, args: &[&str]) -> Command {
        let mut cmd = Command::new(&self.cli[0]);
        cmd.args(&self.cli[1..])
            .arg("-f")
            .arg(repo().join("docker-compose.yml"))
            .args(["-p", &self.name])
            .args(args)
            .current_dir(repo());
        for k in &self.unset {
            cmd.env_remove(k);
        }
        for (k, v) in &self.env {
            cmd.env(k, v);
        }
        cmd
    }

    /// `compose ARGS...`, which must succeed; its stdout, trimmed.
    pub fn compose(&self, args: &[&str]) -> String {
        run_ok(&mut self.command(args), DOCKER_TIMEOUT)
    }

    /// `up -d --scale worker=N`: returns once the master is healthy (compose waits for it
    /// before it starts the workers).
    pub fn up(&mut self, workers: usize) {
        self.up = true;
        let scale = format!("worker={workers}");
        self.compose(&["up", "-d", "--scale", &scale]);
    }

    /// The host address a service's container port is published on, e.g. 127.0.0.1:49153.
    pub fn port(&self, service: &str, port: u16) -> String {
        let out = self.compose(&["port", service, &port.to_string()]);
        out.lines()
            .last()
            .unwrap_or_default()
            .trim()
            .replace("0.0.0.0:", "127.0.0.1:")
    }

    /// The full ids of a service's containers, sorted.
    pub fn containers(&self, service: &str) -> Vec<String> {
        let mut ids: Vec<String> = self
            .compose(&["ps", "-q", service])
            .lines()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty())
            .collect();
        ids.sort();
        ids
    }

    /// The last lines of every service's log, for a failure report.
    pub fn logs(&self) -> String {
        run_bounded(
            &mut self.command(&["logs", "--no-color", "--tail", "40"]),
            Duration::from_secs(60),
        )
        .map(|o| {
            String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr)
        })
        .unwrap_or_else(|e| e)
    }

    /// `down -v --remove-orphans` (containers, network, named volumes); idempotent.
    pub fn down(&mut self) {
        if !self.up {
            return;
        }
        self.up = false;
        match run_bounded(
            &mut self.command(&["down", "-v", "--remove-orphans", "-t", "5"]),
            DOCKER_TIMEOUT,
        ) {
            Ok(o) if o.status.success() => {}
            Ok(o) => eprintln!(
                "compose down {} failed: {}",
                self.name,
                String::from_utf8_lossy(&o.stderr)
            ),
            Err(e) => eprintln!("compose down {}: {e}", self.name),
        }
    }
}

impl Drop for Project {
    fn drop(&mut self) {
        if std::thread::panicking() && self.up {
            eprintln!("--- logs of {} ---\n{}", self.name, self.logs());
        }
        self.down();
    }
}

/// Tear down test projects left by test processes that no longer run (killed before their
/// `Drop` could run), found by their compose project label or network name.
pub fn reap_stale_projects(cli: &[String]) {
    let mut names: Vec<String> = Vec::new();
    let listings: [&[&str]; 2] = [
        &[
            "ps",
            "-a",
            "--filter",
            "label=com.docker.compose.project",
            "--format",
            "{{.Label \"com.docker.compose.project\"}}",
        ],
        &[
            "network",
            "ls",
            "--filter",
            "name=octofarm-test-",
            "--format",
            "{{.Name}}",
        ],
    ];
    for args in listings {
        if let Ok(o) = run_bounded(Command::new("docker").args(args), Duration::from_secs(60)) {
            for line in String::from_utf8_lossy(&o.stdout).lines() {
                let name = line.trim().trim_end_matches("_default").to_string();
                if name.starts_with(PROJECT_PREFIX) && !names.contains(&name) {
                    names.push(name);
                }
            }
        }
    }
    for name in names {
        let pid = name[PROJECT_PREFIX.len()..].parse::<u32>().ok();
        let alive = pid.is_some_and(|p| Path::new(&format!("/proc/{p}")).exists());
        if pid.is_some() && !alive {
            eprintln!("removing stale test project {name}");
            let mut stale = Project::new(cli.to_vec(), &name, &[]);
            stale.up = true;
            stale.down();
            remove_images(&format!("test-{}", pid.unwrap_or_default()));
        }
    }
}
