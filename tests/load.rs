//! Load on loopback, bounded in count and time: 50 jobs submitted at once from 10 clients
//! to one master with 8 workers; every job finishes byte-identical to the local render.
//! Prints the client-side latency percentiles of SubmitJob and GetJob, the wall time and
//! the process' peak resident memory (master, workers and clients share this process, so
//! it bounds the master's). Figures are in docs/reliability.md.

mod common;
use common::*;
use octofarm_proto::v1;
use std::time::{Duration, Instant};

const CLIENTS: usize = 10;
const JOBS_PER_CLIENT: usize = 5;
const WORKERS: usize = 8;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Peak resident set of this process (Linux VmHWM), in KiB; 0 elsewhere.
fn peak_rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_jobs_from_ten_clients_on_eight_workers_in_memory() {
    // Proves: 50 concurrent jobs (tiny scenes) all finish correctly under contention,
    // within the test's bound, and reports latency and memory (no data dir).
    load(None).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_jobs_from_ten_clients_on_eight_workers_durable() {
    // Proves: the same with the durable store (every row fsynced before it is acknowledged).
    let dir = std::env::temp_dir().join(format!("octofarm-load-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    load(Some(dir.clone())).await;
    let _ = std::fs::remove_dir_all(&dir);
}

async fn load(data_dir: Option<std::path::PathBuf>) {
    let label = if data_dir.is_some() {
        "durable"
    } else {
        "memory"
    };
    let scenes = ["spd/balls-1.nff", "spd/tetra-3.nff", "thesis/image1.nff"];
    let settings = sized(24, 16);
    let expected: Vec<Vec<u8>> = scenes
        .iter()
        .map(|s| local_png(&scene(s), &settings))
        .collect();
    let master = Master::start(octofarm_master::MasterConfig {
        data_dir,
        ..test_config(Duration::from_secs(10))
    })
    .await;
    let workers: Vec<Worker> = (0..WORKERS)
        .map(|i| Worker::start(&master.url, &format!("w{i}"), 1))
        .collect();
    let start = Instant::now();
    let mut clients = Vec::new();
    for c in 0..CLIENTS {
        let url = master.url.clone();
        let settings = settings.clone();
        clients.push(tokio::spawn(async move {
            let mut client = octofarm_master::client::connect(&url).await.unwrap();
            let (mut submits, mut gets, mut jobs) = (Vec::new(), Vec::new(), Vec::new());
            for j in 0..JOBS_PER_CLIENT {
                let k = (c + j) % 3;
                let t = Instant::now();
                let id = submit(&mut client, &scene(scenes[k]), &settings).await;
                submits.push(t.elapsed());
                jobs.push((id, k));
            }
            // GetJob under load: once per job while the farm is busy, once when it is done
            // (the end itself is awaited on the watch stream, not polled).
            let mut get = async |client: &mut octofarm_master::client::JobClient, id| {
                let t = Instant::now();
                let job = client
                    .get_job(v1::GetJobRequest { job_id: id })
                    .await
                    .unwrap()
                    .into_inner();
                gets.push(t.elapsed());
                job
            };
            for &(id, _) in &jobs {
                get(&mut client, id).await;
            }
            for &(id, _) in &jobs {
                assert_eq!(
                    wait_final(&mut client, id).await.state(),
                    v1::JobState::Finished
                );
                assert_eq!(get(&mut client, id).await.state(), v1::JobState::Finished);
            }
            let mut pngs = Vec::new();
            for &(id, k) in &jobs {
                pngs.push((k, fetch(&mut client, id).await));
            }
            (submits, gets, pngs)
        }));
    }
    let (mut submits, mut gets) = (Vec::new(), Vec::new());
    let mut finished = 0;
    for c in clients {
        let (s, g, pngs) = tokio::time::timeout(TIMEOUT, c)
            .await
            .expect("in time")
            .unwrap();
        submits.extend(s);
        gets.extend(g);
        for (k, png) in pngs {
            assert!(
                png == expected[k],
                "job of scene {} byte-identical",
                scenes[k]
            );
            finished += 1;
        }
    }
    let wall = start.elapsed();
    assert_eq!(finished, CLIENTS * JOBS_PER_CLIENT);
    for w in workers {
        w.stop().await;
    }
    master.stop().await;
    submits.sort_unstable();
    gets.sort_unstable();
    for (name, v) in [("SubmitJob", &submits), ("GetJob", &gets)] {
        println!(
            "load ({label}): {name}: n={} p50={:?} p90={:?} p99={:?} max={:?}",
            v.len(),
            percentile(v, 0.5),
            percentile(v, 0.9),
            percentile(v, 0.99),
            v[v.len() - 1]
        );
    }
    println!(
        "load ({label}): {finished} jobs, {CLIENTS} clients, {WORKERS} workers, wall {wall:?}, peak RSS {} MiB",
        peak_rss_kib() / 1024
    );
}
