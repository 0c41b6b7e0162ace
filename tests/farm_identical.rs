//! A farm render is byte-identical to the local render, with 1, 2 and 3 workers, with
//! workers leasing runs of rows (the default) and one task at a time; the master also
//! serves health checking and reflection.

mod common;
use common::*;

async fn farm_render(workers: usize) {
    farm_render_runs(workers, octofarm_worker::DEFAULT_RUN_ROWS).await;
}

async fn farm_render_runs(workers: usize, run_rows: u32) {
    let path = scene("spd/balls-2.nff");
    let settings = sized(64, 64);
    let expected = local_png(&path, &settings);
    let (done, png) = farm_job_runs(&path, &settings, workers, run_rows).await;
    assert_eq!(done.rows_done, 64);
    let summary = done.summary.clone().unwrap();
    assert_eq!(summary.workers.iter().map(|w| w.rows).sum::<u32>(), 64);
    // Runs or not, a task is one scanline (each its own lease and result).
    assert_eq!(summary.workers.iter().map(|w| w.tasks).sum::<u32>(), 64);
    assert!(summary.workers.len() <= workers);
    assert!(
        summary.counters.iter().any(|c| c.value > 0),
        "counters carried back"
    );
    assert!(
        png == expected,
        "farm PNG with {workers} workers differs from the local render"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_worker_matches_local_render() {
    // Proves: one worker over gRPC renders exactly the local image.
    farm_render(1).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_workers_match_local_render() {
    // Proves: rows from two workers assemble into exactly the local image.
    farm_render(2).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_workers_match_local_render() {
    // Proves: rows from three workers assemble into exactly the local image.
    farm_render(3).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_workers_one_task_a_call_match_local_render() {
    // Proves: without runs (one task leased and handed in per call, as the thesis) the
    // image is the same.
    farm_render_runs(2, 1).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_are_served() {
    // Proves: grpc.health.v1 reports SERVING for both services, and reflection lists them.
    use tokio_stream::StreamExt;
    use tonic_health::pb::health_client::HealthClient;
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;

    let master = Master::start(test_config(std::time::Duration::from_secs(10))).await;
    let channel = tonic::transport::Channel::from_shared(master.url.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = HealthClient::new(channel.clone());
    for service in ["octofarm.v1.JobService", "octofarm.v1.WorkerService"] {
        let resp = health
            .check(tonic_health::pb::HealthCheckRequest {
                service: service.into(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(
            resp.status(),
            tonic_health::pb::health_check_response::ServingStatus::Serving
        );
    }
    let mut reflection = ServerReflectionClient::new(channel);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = reflection
        .server_reflection_info(tokio_stream::iter([req]))
        .await
        .unwrap()
        .into_inner();
    let resp = stream.next().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = resp.message_response else {
        panic!("unexpected reflection answer {resp:?}");
    };
    let names: Vec<_> = list.service.iter().map(|s| s.name.as_str()).collect();
    assert!(names.contains(&"octofarm.v1.JobService"), "{names:?}");
    assert!(names.contains(&"octofarm.v1.WorkerService"), "{names:?}");
    master.stop().await;
}
