//! Separate credentials for workers and clients (`serve --worker-token/--client-token`): a
//! client's token cannot call a WorkerService RPC and a worker's cannot call a JobService
//! one (PERMISSION_DENIED, nothing changes); the Bearer scheme is case-insensitive; with
//! each side on its own token a job renders byte-identical.

mod common;
use common::*;
use octofarm_proto::auth::Access;
use octofarm_proto::v1;
use octofarm_proto::v1::job_service_client::JobServiceClient;
use octofarm_proto::v1::worker_service_client::WorkerServiceClient;
use std::time::Duration;
use tonic::metadata::MetadataValue;
use tonic::transport::Channel;

const WORKER_TOKEN: &str = "worker-s3cret";
const CLIENT_TOKEN: &str = "client-s3cret";

/// A master with one token per role.
async fn master() -> Master {
    Master::start(octofarm_master::MasterConfig {
        worker_token: Some(WORKER_TOKEN.into()),
        client_token: Some(CLIENT_TOKEN.into()),
        ..test_config(Duration::from_secs(10))
    })
    .await
}

async fn channel(master: &Master) -> Channel {
    Channel::from_shared(master.url.clone())
        .unwrap()
        .connect()
        .await
        .unwrap()
}

/// An interceptor sending `authorization: <value>` exactly as given.
fn header(value: &str) -> impl tonic::service::Interceptor + Clone + use<> {
    let v: MetadataValue<tonic::metadata::Ascii> = value.parse().unwrap();
    move |mut req: tonic::Request<()>| {
        req.metadata_mut().insert("authorization", v.clone());
        Ok::<_, tonic::Status>(req)
    }
}

fn access(token: &str) -> Access {
    Access {
        token: Some(token.into()),
        ca: None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_credential_calling_lease_task_is_refused() {
    // Proves: with the clients' token, Register and LeaseTask answer PERMISSION_DENIED
    // (the token is known, the role is wrong) and the message names both roles.
    let master = master().await;
    let mut w = WorkerServiceClient::with_interceptor(
        channel(&master).await,
        header(&format!("Bearer {CLIENT_TOKEN}")),
    );
    let refused = w
        .lease_task(v1::LeaseTaskRequest {
            worker_id: 1,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::PermissionDenied, "{refused:?}");
    assert!(
        refused
            .message()
            .contains("a client credential may not call WorkerService"),
        "{}",
        refused.message()
    );
    let refused = w
        .register(v1::RegisterRequest {
            name: "posing".into(),
            threads: 1,
            version: "test".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::PermissionDenied);
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_credential_calling_submit_job_is_refused_and_queues_nothing() {
    // Proves: with the workers' token, SubmitJob and CancelJob answer PERMISSION_DENIED,
    // and the job list (read with the clients' token) stays empty.
    let master = master().await;
    let mut as_worker = JobServiceClient::with_interceptor(
        channel(&master).await,
        header(&format!("Bearer {WORKER_TOKEN}")),
    );
    let refused = as_worker
        .submit_job(v1::SubmitJobRequest {
            scene: std::fs::read(scene("spd/balls-2.nff")).unwrap(),
            scene_name: "balls-2.nff".into(),
            settings: Some((&sized(8, 8)).into()),
            rows_per_task: 0,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::PermissionDenied, "{refused:?}");
    assert!(
        refused
            .message()
            .contains("a worker credential may not call JobService"),
        "{}",
        refused.message()
    );
    let refused = as_worker
        .cancel_job(v1::CancelJobRequest { job_id: 1 })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::PermissionDenied);
    let mut client = octofarm_master::client::connect_with(&master.url, &access(CLIENT_TOKEN))
        .await
        .unwrap();
    let jobs = client
        .list_jobs(v1::ListJobsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert!(jobs.jobs.is_empty(), "{jobs:?}");
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lowercase_bearer_scheme_is_accepted() {
    // Proves: RFC 6750's scheme is case-insensitive: "bearer" and "BEARER" are let in,
    // a wrong token under either is still UNAUTHENTICATED.
    let master = master().await;
    let channel = channel(&master).await;
    for scheme in ["bearer", "BEARER"] {
        let mut c = JobServiceClient::with_interceptor(
            channel.clone(),
            header(&format!("{scheme} {CLIENT_TOKEN}")),
        );
        c.list_jobs(v1::ListJobsRequest::default())
            .await
            .unwrap_or_else(|e| panic!("{scheme}: {e:?}"));
        let mut bad =
            JobServiceClient::with_interceptor(channel.clone(), header(&format!("{scheme} nope")));
        let refused = bad
            .list_jobs(v1::ListJobsRequest::default())
            .await
            .unwrap_err();
        assert_eq!(refused.code(), tonic::Code::Unauthenticated);
    }
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_role_on_its_own_token_renders_and_a_worker_with_a_client_token_stops() {
    // Proves: a worker with the workers' token and a client with the clients' token render
    // a job byte-identical to the local render; a worker given the clients' token stops at
    // once with PERMISSION_DENIED (rather than retrying forever) and renders nothing.
    let path = scene("spd/balls-2.nff");
    let settings = sized(32, 16);
    let master = master().await;
    let posing = octofarm_worker::run(
        octofarm_worker::WorkerConfig {
            access: access(CLIENT_TOKEN),
            ..Worker::config(&master.url, "posing", 1)
        },
        std::future::pending(),
    );
    let posing = tokio::time::timeout(TIMEOUT, posing)
        .await
        .expect("the worker stops by itself");
    assert!(
        matches!(
            posing,
            Err(octofarm_worker::WorkerError::Refused {
                code: tonic::Code::PermissionDenied,
                ..
            })
        ),
        "{posing:?}"
    );
    let mut client = octofarm_master::client::connect_with(&master.url, &access(CLIENT_TOKEN))
        .await
        .unwrap();
    let job = submit(&mut client, &path, &settings).await;
    let good = Worker::start_with(&master.url, "good", 1, access(WORKER_TOKEN));
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    assert_eq!(rows_by_name(&done), vec![("good".to_string(), 16)]);
    assert!(fetch(&mut client, job).await == local_png(&path, &settings));
    good.stop().await;
    master.stop().await;
}
