//! `--json` of the farm commands, parsed: `submit --json` prints the queued job, `watch
//! --json` one job object a line up to the finished one, `jobs --json` one line per job
//! (filtered by label and state), `fetch --json` the image written; every line is one
//! JSON object of the schema in docs/json.md.

mod common;
use common::{octofarm, serve, tmp_dir};
use serde_json::Value;
use tokio::sync::oneshot;

/// Run `octofarm ARGS --master URL`; its stdout lines, each parsed as JSON.
fn json_lines(url: &str, args: &[&str]) -> Vec<Value> {
    let out = octofarm()
        .args(args)
        .args(["--master", url])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{args:?}: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l:?}: {e}")))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn json_output_parses_line_by_line() {
    let dir = tmp_dir("json");
    let (_master, url) = serve(&dir.join("data"));
    let scene = format!("{}/../scenes/thesis/image1.nff", env!("CARGO_MANIFEST_DIR"));

    // No worker yet: the job is queued as submitted.
    let submitted = json_lines(
        &url,
        &[
            "submit",
            "--json",
            "--size",
            "16x12",
            "--name",
            "shot-1",
            "--label",
            "team=a",
            "--label",
            "take=2",
            "--priority",
            "-3",
            &scene,
        ],
    );
    assert_eq!(submitted.len(), 1);
    let job = &submitted[0];
    assert_eq!(job["kind"], "job");
    assert_eq!(job["state"], "queued");
    assert_eq!(job["name"], "shot-1");
    assert_eq!(job["labels"]["team"], "a");
    assert_eq!(job["labels"]["take"], "2");
    assert_eq!(job["priority"], -3);
    assert_eq!(job["rows_total"], 12);
    assert!(job["submitted_unix_us"].as_u64().unwrap() > 0);
    assert!(job["started_unix_us"].is_null());
    let id = job["job_id"].as_u64().unwrap();
    let id_arg = id.to_string();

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
    let watch_url = url.clone();
    let watched =
        tokio::task::spawn_blocking(move || json_lines(&watch_url, &["watch", "--json", &id_arg]))
            .await
            .unwrap();
    assert!(!watched.is_empty());
    assert!(
        watched
            .iter()
            .all(|j| j["kind"] == "job" && j["job_id"] == id)
    );
    let last = watched.last().unwrap();
    assert_eq!(last["state"], "finished");
    assert_eq!(last["rows_done"], 12);
    assert!(last["finished_unix_us"].as_u64() >= last["started_unix_us"].as_u64());
    let workers = last["summary"]["workers"].as_array().unwrap();
    assert_eq!(workers[0]["rows"], 12);
    assert!(last["summary"]["counters"].as_object().unwrap().len() > 1);

    let listed = json_lines(&url, &["jobs", "--json", "--label", "team=a"]);
    assert_eq!(listed.len(), 1);
    assert_eq!(listed[0]["job_id"], id);
    assert!(json_lines(&url, &["jobs", "--json", "--label", "team=b"]).is_empty());
    assert!(json_lines(&url, &["jobs", "--json", "--state", "queued"]).is_empty());
    assert_eq!(
        json_lines(
            &url,
            &["jobs", "--json", "--state", "finished", "--name", "shot-1"]
        )
        .len(),
        1
    );

    let out = dir.join("out.png");
    let fetched = json_lines(
        &url,
        &[
            "fetch",
            "--json",
            &id.to_string(),
            "-o",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(fetched.len(), 1);
    assert_eq!(fetched[0]["kind"], "image");
    assert_eq!(fetched[0]["job_id"], id);
    let bytes = std::fs::metadata(&out).unwrap().len();
    assert_eq!(fetched[0]["bytes"].as_u64(), Some(bytes));

    let _ = stop.send(());
    worker.await.unwrap().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
