//! Job ids are never given twice on one data directory: not after `rm` of the newest jobs,
//! not after the real master is SIGKILLed and restarted on the same directory.

mod common;
use common::process::{Served, free_port, tmp_dir};
use common::*;
use octofarm_proto::v1;

async fn cancel_and_rm(client: &mut JobClient, job_id: u64) {
    client
        .cancel_job(v1::CancelJobRequest { job_id })
        .await
        .unwrap();
    client
        .delete_job(v1::DeleteJobRequest { job_id })
        .await
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ids_go_on_across_rm_and_a_sigkilled_restart() {
    // Proves: with jobs 1 and 2 (no worker: they stay queued), `rm 2; rm 1`, the next
    // submit gets 3; cancel and rm it, SIGKILL the master, restart it on the same data
    // dir: the next job gets 4, and ListJobs shows only it.
    let path = scene("spd/balls-2.nff");
    let settings = sized(8, 8);
    let dir = tmp_dir("ids");
    let port = free_port();
    let master = Served::start(port, &dir);
    let mut client = master.client().await;
    let first = submit(&mut client, &path, &settings).await;
    let second = submit(&mut client, &path, &settings).await;
    assert_eq!((first, second), (1, 2));
    cancel_and_rm(&mut client, second).await;
    cancel_and_rm(&mut client, first).await;
    let third = submit(&mut client, &path, &settings).await;
    assert_eq!(third, 3, "the ids of deleted jobs are not given again");
    cancel_and_rm(&mut client, third).await;
    drop(client);
    master.kill9();

    let master = Served::start(port, &dir);
    let mut client = master.client().await;
    let fourth = submit(&mut client, &path, &settings).await;
    assert_eq!(fourth, 4, "nor after a restart on the same directory");
    let list = client
        .list_jobs(v1::ListJobsRequest::default())
        .await
        .unwrap()
        .into_inner();
    let ids: Vec<u64> = list.jobs.iter().map(|j| j.job_id).collect();
    assert_eq!(ids, vec![4]);
    drop(master);
    let _ = std::fs::remove_dir_all(&dir);
}
