//! Workers reconnect by themselves when their master restarts.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn workers_reconnect_to_a_restarted_master() {
    // Proves: a master that goes away and comes back on the same address gets its running
    // workers back (they re-register after backoff) and renders a new job correctly.
    let path = scene("spd/balls-2.nff");
    let settings = sized(64, 64);
    let expected = local_png(&path, &settings);
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let addr = master.addr;
    let ws = [
        Worker::start(&master.url, "w0", 1),
        Worker::start(&master.url, "w1", 1),
    ];
    let mut client = master.client().await;
    let job = submit(&mut client, &path, &settings).await;
    assert_eq!(
        wait_final(&mut client, job).await.state(),
        v1::JobState::Finished
    );
    drop(client);
    master.stop().await;

    let master = Master::start_on(addr, test_config(Duration::from_secs(10))).await;
    let mut client = master.client().await;
    let job = submit(&mut client, &path, &settings).await;
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    assert!(!rows_by_name(&done).is_empty());
    assert!(fetch(&mut client, job).await == expected);
    // Only the workers started before the restart exist, so they came back; one may still
    // be in backoff if the other finished the small job first.
    let mut sessions = Vec::new();
    for w in ws {
        sessions.push(w.stop().await.sessions);
    }
    assert!(
        sessions.iter().any(|&s| s >= 2),
        "a worker registered again: {sessions:?}"
    );
    master.stop().await;
}
