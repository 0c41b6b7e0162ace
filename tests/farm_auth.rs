//! Token authentication on every RPC: without or with a wrong token, every method of the
//! proto answers UNAUTHENTICATED and nothing changes; with the token every method is let in;
//! health stays open; a worker with the token renders, one without stops, refused.

mod common;
use common::*;
use octofarm_master::MasterConfig;
use octofarm_proto::auth::Access;
use octofarm_proto::v1;
use prost::Message as _;
use std::time::Duration;
use tonic::codegen::http::uri::PathAndQuery;
use tonic::metadata::MetadataValue;
use tonic::transport::Channel;

const TOKEN: &str = "correct-horse-battery-staple";

fn config_with_token() -> MasterConfig {
    MasterConfig {
        token: Some(TOKEN.to_string()),
        ..test_config(Duration::from_secs(10))
    }
}

/// Every (path, server-streaming) of the octofarm services, from the descriptor set, so a
/// new RPC is covered without touching this test.
fn every_rpc() -> Vec<(String, bool)> {
    let set = prost_types::FileDescriptorSet::decode(octofarm_proto::FILE_DESCRIPTOR_SET)
        .expect("descriptor set decodes");
    let mut rpcs = Vec::new();
    for file in &set.file {
        for svc in &file.service {
            for m in &svc.method {
                rpcs.push((
                    format!("/{}.{}/{}", file.package(), svc.name(), m.name()),
                    m.server_streaming(),
                ));
            }
        }
    }
    assert!(rpcs.len() >= 12, "both services found: {rpcs:?}");
    rpcs
}

/// Call `path` with an empty message (valid for every request type) and `auth` as the
/// authorization header; returns the status code (Ok for a success).
async fn call_raw(
    channel: &Channel,
    path: &str,
    streaming: bool,
    auth: Option<&str>,
) -> tonic::Code {
    let mut grpc = tonic::client::Grpc::new(channel.clone());
    grpc.ready().await.expect("channel ready");
    let mut req = tonic::Request::new(());
    if let Some(a) = auth {
        req.metadata_mut()
            .insert("authorization", MetadataValue::try_from(a).unwrap());
    }
    let path = PathAndQuery::try_from(path).unwrap();
    let codec = tonic_prost::ProstCodec::<(), ()>::default();
    let result = if streaming {
        grpc.server_streaming(req, path, codec).await.map(|_| ())
    } else {
        grpc.unary(req, path, codec).await.map(|_| ())
    };
    match result {
        Ok(()) => tonic::Code::Ok,
        Err(s) => s.code(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_rpc_refuses_a_missing_or_wrong_token_and_changes_nothing() {
    // Proves: with --token set, each RPC of JobService and WorkerService (and reflection)
    // answers UNAUTHENTICATED to no header, a wrong token, a token without "Bearer ", and
    // the job list is untouched afterwards; with the token none is refused.
    let master = Master::start(config_with_token()).await;
    let channel = Channel::from_shared(master.url.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let good = format!("Bearer {TOKEN}");
    let rpcs = every_rpc();
    for (path, streaming) in &rpcs {
        for bad in [
            None,
            Some("Bearer wrong"),
            Some(TOKEN),
            Some("Bearer "),
            Some(&good[..good.len() - 1]),
        ] {
            let code = call_raw(&channel, path, *streaming, bad).await;
            assert_eq!(code, tonic::Code::Unauthenticated, "{path} with {bad:?}");
        }
    }
    // Reflection is behind the door too.
    let code = call_raw(
        &channel,
        "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
        true,
        None,
    )
    .await;
    assert_eq!(code, tonic::Code::Unauthenticated, "reflection");

    // Nothing was created by the refused calls.
    let access = Access {
        token: Some(TOKEN.into()),
        ca: None,
    };
    let mut client = octofarm_master::client::connect_with(&master.url, &access)
        .await
        .unwrap();
    let jobs = client
        .list_jobs(v1::ListJobsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert!(
        jobs.jobs.is_empty(),
        "refused calls queued nothing: {jobs:?}"
    );

    // With the token, no RPC is refused for authentication (empty messages may be invalid).
    for (path, streaming) in &rpcs {
        let code = call_raw(&channel, path, *streaming, Some(&good)).await;
        assert_ne!(code, tonic::Code::Unauthenticated, "{path} with the token");
    }

    // Health checks stay open.
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let status = health
        .check(tonic_health::pb::HealthCheckRequest::default())
        .await
        .expect("health needs no token")
        .into_inner();
    assert_eq!(
        status.status(),
        tonic_health::pb::health_check_response::ServingStatus::Serving
    );
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_with_the_token_renders_and_one_without_gets_nothing() {
    // Proves: the worker and client send the token end to end (the image matches the local
    // render), and a worker without it stops at its first call with UNAUTHENTICATED,
    // having completed no task.
    let path = scene("spd/balls-2.nff");
    let settings = sized(32, 24);
    let expected = local_png(&path, &settings);
    let master = Master::start(config_with_token()).await;
    let access = Access {
        token: Some(TOKEN.into()),
        ca: None,
    };
    let intruder = tokio::spawn(octofarm_worker::run(
        Worker::config(&master.url, "intruder", 1),
        std::future::pending(),
    ));
    // A client without the token cannot submit.
    let mut anon = master.client().await;
    let refused = octofarm_master::client::submit(
        &mut anon,
        std::fs::read(&path).unwrap(),
        "x.nff",
        &settings,
        0,
    )
    .await
    .unwrap_err();
    assert!(refused.to_string().contains("token"), "{refused}");

    let mut client = octofarm_master::client::connect_with(&master.url, &access)
        .await
        .unwrap();
    let job = submit(&mut client, &path, &settings).await;
    let good = Worker::start_with(&master.url, "good", 1, access.clone());
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    assert_eq!(rows_by_name(&done), vec![("good".to_string(), 24)]);
    assert!(fetch(&mut client, job).await == expected);
    assert_eq!(good.stop().await.tasks_accepted, 24);
    let intruder = tokio::time::timeout(TIMEOUT, intruder)
        .await
        .expect("the intruder stops by itself")
        .unwrap();
    assert!(
        matches!(
            intruder,
            Err(octofarm_worker::WorkerError::Refused {
                code: tonic::Code::Unauthenticated,
                ..
            })
        ),
        "{intruder:?}"
    );
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_tls_with_a_token_a_job_renders_and_plain_text_is_refused() {
    // Proves: serve with a certificate (tests/certs) and a token: a worker and a client
    // that trust the CA render a job byte-identical; a plain-text client cannot talk to it.
    let certs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/certs");
    let path = scene("spd/balls-2.nff");
    let settings = sized(16, 8);
    let master = Master::start(MasterConfig {
        tls: Some(octofarm_master::TlsIdentity {
            cert_pem: std::fs::read(certs.join("master.pem")).unwrap(),
            key_pem: std::fs::read(certs.join("master-key.pem")).unwrap(),
        }),
        ..config_with_token()
    })
    .await;
    let url = format!("https://localhost:{}", master.addr.port());
    let access = Access {
        token: Some(TOKEN.into()),
        ca: Some(certs.join("ca.pem")),
    };
    let no_tls = Access {
        token: Some(TOKEN.into()),
        ca: None,
    };
    let plain = octofarm_master::client::connect_with(&master.url, &no_tls)
        .await
        .map(|mut c| async move { c.list_jobs(v1::ListJobsRequest::default()).await });
    match plain {
        Err(_) => {}
        Ok(call) => assert!(call.await.is_err(), "plain text refused by a TLS master"),
    }
    let mut client = octofarm_master::client::connect_with(&url, &access)
        .await
        .expect("TLS client connects");
    let w = Worker::start_with(&url, "tls", 1, access.clone());
    let job = submit(&mut client, &path, &settings).await;
    assert_eq!(
        wait_final(&mut client, job).await.state(),
        v1::JobState::Finished
    );
    assert!(fetch(&mut client, job).await == local_png(&path, &settings));
    assert_eq!(w.stop().await.rows, 8);
    master.stop().await;
}
