//! A real `octofarm-worker` with a small `--max-memory` refuses a scene whose
//! accelerators it cannot hold: the job fails with both figures in its error,
//! the worker logs the refusal, stays alive and renders the job queued behind.

mod common;
use common::*;
use octofarm_proto::v1;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scene_over_the_budget_fails_its_job_and_the_worker_renders_the_next() {
    // Proves: at 64x48, teapot-12's bound (about 187 MB) is over a 150 MB budget and
    // shells-1's (about 106 MB) is under it; the first job ends FAILED naming both
    // figures, the second finishes on the same process, identical to a local render.
    // The master runs its defaults: the one worker refuses the task three times, is kept
    // off the job, and with no live worker left that could render it the job fails.
    let started = Instant::now();
    let at = || format!("{:6.3} s", started.elapsed().as_secs_f64());
    let settings = sized(64, 48);
    let big = scene("spd/teapot-12.nff");
    let small = scene("spd/shells-1.nff");
    let config = test_config(Duration::from_secs(10));
    let master = Master::start(config).await;
    let mut client = master.client().await;
    let job_big = submit(&mut client, &big, &settings).await;
    let job_small = submit(&mut client, &small, &settings).await;
    println!(
        "{}  submitted job {job_big} (teapot-12), job {job_small} (shells-1)",
        at()
    );

    let log =
        std::env::temp_dir().join(format!("octofarm-maxmem-worker-{}.log", std::process::id()));
    let mut child = Command::new(worker_binary())
        .args(["--master", &master.url, "--threads", "1", "--name", "small"])
        .args(["--max-memory", "150M"])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("spawn octofarm-worker");
    println!("{}  started octofarm-worker --max-memory 150M", at());

    let failed = wait_final(&mut client, job_big).await;
    println!(
        "{}  job {job_big}: {:?}: {}",
        at(),
        failed.state(),
        failed.error
    );
    assert_eq!(failed.state(), v1::JobState::Failed, "{failed:?}");
    assert!(
        failed
            .error
            .contains(": no live worker can render it (small[")
            && failed.error.contains("]: 3 failures, last: ")
            && failed.error.contains("need up to 1")
            && failed
                .error
                .contains(" MB, over this worker's --max-memory 150.0 MB"),
        "{}",
        failed.error
    );

    let done = wait_final(&mut client, job_small).await;
    println!(
        "{}  job {job_small}: {:?}, rows by worker {:?}",
        at(),
        done.state(),
        rows_by_name(&done)
    );
    assert_eq!(done.state(), v1::JobState::Finished, "{done:?}");
    assert_eq!(rows_by_name(&done), vec![("small".to_string(), 48)]);
    assert!(fetch(&mut client, job_small).await == local_png(&small, &settings));

    assert!(
        child.try_wait().unwrap().is_none(),
        "the worker exited after the refusal"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let logged = std::fs::read_to_string(&log).unwrap();
    let _ = std::fs::remove_file(&log);
    println!("{}  worker log:\n{logged}", at());
    assert!(
        logged.contains(&format!("job {job_big} (\"teapot-12.nff\"): task failed"))
            && logged.contains("over this worker's --max-memory 150.0 MB"),
        "{logged}"
    );
    master.stop().await;
}
