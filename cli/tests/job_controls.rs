//! The job controls as a user types them, against a real `octofarm serve` with no worker
//! (jobs stay where the commands put them): `pause`, `priority`, `jobs --state`,
//! `resume`, `cancel`, `retry`, `resubmit`, each line as printed, and the refusals
//! (retry of a queued job, a malformed label) with exit code and message.

mod common;
use common::{octofarm, serve, tmp_dir};

/// Run `octofarm ARGS --master URL`: (exit code, stdout, stderr).
fn run(url: &str, args: &[&str]) -> (i32, String, String) {
    let out = octofarm()
        .args(args)
        .args(["--master", url])
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// Run and expect success; its stdout.
fn ok(url: &str, args: &[&str]) -> String {
    let (code, out, err) = run(url, args);
    assert_eq!(code, 0, "{args:?}: {out}{err}");
    out
}

#[test]
fn controls_print_the_state_they_leave_the_job_in() {
    let dir = tmp_dir("controls");
    let (_master, url) = serve(&dir.join("data"));
    let scene = format!("{}/../scenes/thesis/image1.nff", env!("CARGO_MANIFEST_DIR"));
    let submit = |name: &str| {
        ok(
            &url,
            &[
                "submit", "--size", "16x12", "--name", name, "--label", "shot=7", &scene,
            ],
        )
    };
    assert_eq!(submit("one"), "1\n");
    assert_eq!(submit("two"), "2\n");
    assert_eq!(ok(&url, &["pause", "1"]), "job 1 paused\n");
    assert_eq!(
        ok(&url, &["priority", "1", "-4"]),
        "job 1 paused, priority -4\n"
    );
    let paused = ok(&url, &["jobs", "--state", "paused"]);
    assert_eq!(paused.lines().count(), 1, "{paused}");
    assert!(
        paused.starts_with("    1  paused") && paused.contains("name one  priority -4  shot=7"),
        "{paused}"
    );
    assert_eq!(ok(&url, &["resume", "1"]), "job 1 queued\n");
    assert_eq!(ok(&url, &["cancel", "2"]), "job 2 cancelled\n");
    assert_eq!(ok(&url, &["retry", "2"]), "job 2 queued\n");
    assert_eq!(ok(&url, &["resubmit", "2"]), "3\n");
    let named = ok(&url, &["jobs", "--name", "two", "--label", "shot=7"]);
    let ids: Vec<&str> = named
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    assert_eq!(ids, ["2", "3"], "the resubmitted job keeps name and labels");

    let (code, _, err) = run(&url, &["retry", "1"]);
    assert_eq!(code, 1);
    assert!(err.contains("job 1 is queued: cannot retry it"), "{err}");
    let (code, _, err) = run(&url, &["submit", "--label", "nolabel", &scene]);
    assert_eq!(code, 2, "a usage error: {err}");
    assert!(err.contains("is not KEY=VALUE"), "{err}");
    let (code, _, err) = run(&url, &["submit", "--label", "a b=c", &scene]);
    assert_eq!(code, 1);
    assert!(err.contains("label key"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
