//! A crash-looping worker: each real `octofarm-worker` process is killed (SIGKILL) as soon
//! as it holds the lease of job A's one task, and a new one started, three times. The
//! master counts the three lost registrations against that task and fails job A with a
//! reason naming them; job B, queued behind it, then finishes on the fourth process,
//! identical to a local render; a master restarted on the same data dir still shows A
//! FAILED with the reason.

mod common;
use common::*;
use octofarm_proto::v1;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Start a real worker process called `name`, one render thread.
fn spawn_worker(url: &str, name: &str) -> Child {
    Command::new(worker_binary())
        .args(["--master", url, "--threads", "1", "--name", name])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn octofarm-worker")
}

/// The job as GetJob shows it.
async fn get(client: &mut JobClient, job_id: u64) -> v1::Job {
    client
        .get_job(v1::GetJobRequest { job_id })
        .await
        .expect("get job")
        .into_inner()
}

fn expired(job: &v1::Job) -> u32 {
    job.summary.as_ref().map_or(0, |s| s.expired_leases)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_task_that_keeps_losing_its_workers_fails_its_job_and_the_queue_moves_on() {
    // Proves: with the default --max-task-losses 3, three registrations lost while holding
    // the same task fail its job with "rows 0..24: 3 workers were lost while rendering it
    // (crashy[pid1], crashy[pid2], crashy[pid3])", counted in the summary as "crashy x3";
    // the job behind it finishes byte-identical to a local render on a fourth process,
    // which is alive afterwards; the reason survives a master restart.
    let started = Instant::now();
    let at = || format!("t = {:6.3} s", started.elapsed().as_secs_f64());
    let dir = std::env::temp_dir().join(format!("octofarm-poison-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut config = test_config(Duration::from_secs(1));
    config.data_dir = Some(dir.clone());
    let master = Master::start(config.clone()).await;
    let mut client = master.client().await;

    // Job A is one task of all its 24 rows, so every process is lost holding the same task.
    let a_scene = scene("spd/shells-1.nff");
    let a_settings = sized(32, 24);
    let a = client::submit(
        &mut client,
        std::fs::read(&a_scene).unwrap(),
        "shells-1.nff",
        &a_settings,
        24,
    )
    .await
    .expect("submit A")
    .job_id;
    let b_scene = scene("spd/balls-1.nff");
    let b_settings = sized(48, 32);
    let b = submit(&mut client, &b_scene, &b_settings).await;
    eprintln!("{}  submitted job {a} (A, one task) and job {b} (B)", at());

    let mut pids = Vec::new();
    for i in 1..=3u32 {
        // The last process's lease has expired (A's task is back in the queue, nobody
        // holds it): the next process leases it first.
        poll_until(&mut client, a, |j| {
            expired(j) >= i - 1 && j.active_workers == 0
        })
        .await;
        let mut worker = spawn_worker(&master.url, "crashy");
        pids.push(worker.id());
        let held = poll_until(&mut client, a, |j| j.active_workers == 1).await;
        assert_eq!(held.state(), v1::JobState::Running, "{held:?}");
        worker.kill().unwrap();
        worker.wait().unwrap();
        eprintln!(
            "{}  worker crashy[{}] killed holding job {a}'s task (registration {i} of 3)",
            at(),
            pids[i as usize - 1]
        );
    }

    let failed = wait_final(&mut client, a).await;
    eprintln!("{}  job {a}: {:?}: {}", at(), failed.state(), failed.error);
    let reason = format!(
        "rows 0..24: 3 workers were lost while rendering it (crashy[{}], crashy[{}], crashy[{}])",
        pids[0], pids[1], pids[2]
    );
    assert_eq!(failed.state(), v1::JobState::Failed, "{failed:?}");
    assert_eq!(failed.error, reason);
    assert_eq!(
        client::lost_workers(&failed).as_deref(),
        Some("workers lost: 3 (crashy x3)")
    );
    assert!(client::format_job_line(&failed).contains(&format!("error: {reason}")));

    let mut last = spawn_worker(&master.url, "steady");
    let done = wait_final(&mut client, b).await;
    eprintln!(
        "{}  job {b}: {:?}, rows by worker {:?}",
        at(),
        done.state(),
        rows_by_name(&done)
    );
    assert_eq!(done.state(), v1::JobState::Finished, "{done:?}");
    assert!(fetch(&mut client, b).await == local_png(&b_scene, &b_settings));
    assert!(
        last.try_wait().unwrap().is_none(),
        "the last worker is alive after the job it rendered"
    );
    last.kill().unwrap();
    last.wait().unwrap();

    // The failure and its reason are on disk.
    let addr = master.addr;
    master.stop().await;
    let master = Master::start_on(addr, config).await;
    let mut client = master.client().await;
    let again = get(&mut client, a).await;
    eprintln!(
        "{}  restarted master: job {a}: {:?}: {}",
        at(),
        again.state(),
        again.error
    );
    assert_eq!(again.state(), v1::JobState::Failed);
    assert_eq!(again.error, reason);
    assert_eq!(get(&mut client, b).await.state(), v1::JobState::Finished);
    master.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}
