//! The worker binary's command line (this test also makes cargo build the binary that the
//! workspace's end-to-end tests spawn).

use std::process::Command;

fn worker() -> Command {
    Command::new(env!("CARGO_BIN_EXE_octofarm-worker"))
}

#[test]
fn help_names_every_flag() {
    // Proves: --help documents --master, --threads and --name and exits 0.
    let out = worker().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in ["--master", "--threads", "--name"] {
        assert!(text.contains(flag), "{flag} missing from:\n{text}");
    }
}

#[test]
fn missing_master_is_a_usage_error() {
    // Proves: without --master (and no OCTOFARM_MASTER) the worker refuses to start.
    let out = worker().env_remove("OCTOFARM_MASTER").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--master"));
}

#[test]
fn bad_thread_count_is_a_usage_error() {
    // Proves: a non-numeric --threads is refused with exit code 2.
    let out = worker()
        .args(["--master", "http://127.0.0.1:1", "--threads", "many"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn empty_token_file_is_refused() {
    // Proves: a --token-file whose first line is empty stops the worker with the file named
    // and the configuration exit status.
    let path = std::env::temp_dir().join(format!("octofarm-empty-token-{}", std::process::id()));
    std::fs::write(&path, "\n").unwrap();
    let out = worker()
        .args(["--master", "http://127.0.0.1:1", "--token-file"])
        .arg(&path)
        .output()
        .unwrap();
    std::fs::remove_file(&path).unwrap();
    // 3: a configuration that cannot work (`octofarm_worker::exit::CONFIG`).
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("the first line is empty"), "{err}");
}
