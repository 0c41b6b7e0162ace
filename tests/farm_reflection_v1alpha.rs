//! Server reflection answers in its v1alpha version too (what Python's grpcio-reflection
//! and older grpcurl speak), behind the same door as v1: it lists both services and
//! serves the file that defines them.

mod common;
use common::*;
use std::time::Duration;
use tokio_stream::StreamExt;
use tonic_reflection::pb::v1alpha::ServerReflectionRequest;
use tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient;
use tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest;
use tonic_reflection::pb::v1alpha::server_reflection_response::MessageResponse;

/// One v1alpha request on `channel` with `auth` as the authorization header; its answer.
async fn ask(
    channel: tonic::transport::Channel,
    auth: Option<&str>,
    message: MessageRequest,
) -> Result<MessageResponse, tonic::Status> {
    let mut reflection = ServerReflectionClient::new(channel);
    let mut req = tonic::Request::new(tokio_stream::iter([ServerReflectionRequest {
        host: String::new(),
        message_request: Some(message),
    }]));
    if let Some(a) = auth {
        req.metadata_mut()
            .insert("authorization", a.parse().unwrap());
    }
    let mut stream = reflection.server_reflection_info(req).await?.into_inner();
    let resp = stream.next().await.expect("one answer")?;
    Ok(resp.message_response.expect("an answer body"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reflection_v1alpha_lists_the_services_and_serves_their_file() {
    // Proves: a v1alpha client of a master with a token is refused without it, and with it
    // lists JobService and WorkerService and gets the descriptor of the file declaring
    // JobService.
    let master = Master::start(octofarm_master::MasterConfig {
        token: Some("t0ken".into()),
        ..test_config(Duration::from_secs(10))
    })
    .await;
    let channel = tonic::transport::Channel::from_shared(master.url.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();

    let refused = ask(
        channel.clone(),
        None,
        MessageRequest::ListServices(String::new()),
    )
    .await
    .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::Unauthenticated);

    let MessageResponse::ListServicesResponse(list) = ask(
        channel.clone(),
        Some("Bearer t0ken"),
        MessageRequest::ListServices(String::new()),
    )
    .await
    .unwrap() else {
        panic!("not a service list");
    };
    let names: Vec<_> = list.service.iter().map(|s| s.name.as_str()).collect();
    for want in [
        "octofarm.v1.JobService",
        "octofarm.v1.WorkerService",
        "grpc.reflection.v1alpha.ServerReflection",
    ] {
        assert!(names.contains(&want), "{want} in {names:?}");
    }

    let MessageResponse::FileDescriptorResponse(files) = ask(
        channel,
        Some("Bearer t0ken"),
        MessageRequest::FileContainingSymbol("octofarm.v1.JobService".into()),
    )
    .await
    .unwrap() else {
        panic!("not a file descriptor");
    };
    assert!(!files.file_descriptor_proto.is_empty());
    master.stop().await;
}
