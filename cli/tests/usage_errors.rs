//! Flags the command line gets wrong get one clear line naming the cause: `submit -o`
//! without `--wait`, negative numbers given as `--ambient -1` (they reach the settings'
//! own check instead of clap's "unexpected argument"), `serve`'s `OCTOFARM_ROWS_PER_TASK`
//! (read like every serve flag's variable), `serve` with no data directory to default to,
//! and a scene over the master's size limit.

use std::process::{Command, Output};

fn octofarm(args: &[&str], env: &[(&str, Option<&str>)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_octofarm"));
    c.args(args);
    for (k, v) in env {
        match v {
            Some(v) => c.env(k, v),
            None => c.env_remove(k),
        };
    }
    c.output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scene() -> String {
    format!("{}/../scenes/thesis/image1.nff", env!("CARGO_MANIFEST_DIR"))
}

/// `submit -o x.png` without `--wait` names the missing flag, not a usage line that
/// makes other flags look required; it exits 1 before connecting anywhere.
#[test]
fn submit_out_without_wait_says_it_needs_wait() {
    let o = octofarm(
        &[
            "submit",
            "--master",
            "http://127.0.0.1:1",
            "-o",
            "x.png",
            &scene(),
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.starts_with("error: -o x.png needs --wait"), "{err}");
    assert!(!err.contains("Usage:"), "{err}");
}

/// `--ambient -1` (and `--cutoff -1`) is parsed as a number and refused by the settings'
/// own range check, with its value.
#[test]
fn negative_numbers_reach_the_settings_check() {
    for (flag, expect) in [
        ("--ambient", "ambient -1 must be a finite number >= 0"),
        ("--cutoff", "cutoff -1 is outside 0..=1"),
    ] {
        let o = octofarm(
            &[
                "render",
                "--local",
                flag,
                "-1",
                "-o",
                "/nonexistent/x.png",
                &scene(),
            ],
            &[],
        );
        assert_eq!(o.status.code(), Some(1));
        let err = stderr(&o);
        assert!(err.contains(expect), "{flag}: {err}");
        assert!(!err.contains("unexpected argument"), "{flag}: {err}");
    }
}

/// `OCTOFARM_ROWS_PER_TASK` is `serve --rows-per-task`: its value is checked like the flag's.
#[test]
fn serve_reads_rows_per_task_from_the_environment() {
    let o = octofarm(
        &[
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--data-dir",
            "/nonexistent",
        ],
        &[("OCTOFARM_ROWS_PER_TASK", Some("0"))],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("'--rows-per-task <N>'"),
        "{}",
        stderr(&o)
    );
}

/// With neither XDG_STATE_HOME nor HOME set, `serve` has no default data directory and
/// says so instead of writing into whatever folder it was started in.
#[test]
fn serve_without_a_state_directory_requires_data_dir() {
    let o = octofarm(
        &["serve", "--listen", "127.0.0.1:0"],
        &[
            ("HOME", None),
            ("XDG_STATE_HOME", None),
            ("OCTOFARM_DATA_DIR", None),
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("serve needs --data-dir"),
        "{}",
        stderr(&o)
    );
}

/// A scene over the master's limit (a sparse 300 MiB file) is refused before it is read or
/// sent, naming its size and the limit.
#[test]
fn submit_refuses_a_scene_over_the_masters_limit() {
    let path = std::env::temp_dir().join(format!("octofarm-big-{}.nff", std::process::id()));
    std::fs::File::create(&path)
        .unwrap()
        .set_len(300 << 20)
        .unwrap();
    let o = octofarm(
        &[
            "submit",
            "--master",
            "http://127.0.0.1:1",
            path.to_str().unwrap(),
        ],
        &[],
    );
    std::fs::remove_file(&path).unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("is 300 MiB, over the master's 255 MiB limit"),
        "{err}"
    );
}
