//! Requests the master cannot read get the codes the proto documents, with messages that
//! name the cause: a 300 MiB scene is RESOURCE_EXHAUSTED naming both sizes (not
//! OUT_OF_RANGE "decoded message length too large"), bytes that are no message are
//! INVALID_ARGUMENT (not INTERNAL); neither queues anything.

mod common;
use bytes::{Buf, BufMut};
use common::*;
use octofarm_proto::v1;
use std::time::Duration;
use tonic::codec::{Codec, DecodeBuf, Decoder, EncodeBuf, Encoder};
use tonic::codegen::http::uri::PathAndQuery;

/// Sends raw bytes as the request message and ignores the answer's bytes.
#[derive(Default)]
struct RawCodec;

struct RawEncoder;
struct RawDecoder;

impl Encoder for RawEncoder {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn encode(&mut self, item: Vec<u8>, dst: &mut EncodeBuf<'_>) -> Result<(), tonic::Status> {
        dst.put_slice(&item);
        Ok(())
    }
}

impl Decoder for RawDecoder {
    type Item = ();
    type Error = tonic::Status;
    fn decode(&mut self, src: &mut DecodeBuf<'_>) -> Result<Option<()>, tonic::Status> {
        src.advance(src.remaining());
        Ok(Some(()))
    }
}

impl Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = ();
    type Encoder = RawEncoder;
    type Decoder = RawDecoder;
    fn encoder(&mut self) -> RawEncoder {
        RawEncoder
    }
    fn decoder(&mut self) -> RawDecoder {
        RawDecoder
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_300_mib_scene_is_resource_exhausted_with_both_sizes() {
    // Proves: a SubmitJob of 300 MiB (a client that does not check the size first) gets
    // RESOURCE_EXHAUSTED and a message with its size and the master's 256 MiB limit.
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let mut client = master.client().await;
    let scene = vec![b'#'; 300 << 20];
    let refused = client
        .submit_job(v1::SubmitJobRequest {
            scene,
            scene_name: "big.nff".into(),
            settings: None,
            rows_per_task: 0,
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::ResourceExhausted, "{refused:?}");
    assert!(
        refused.message().starts_with("the request is 314572")
            && refused
                .message()
                .contains("(300.0 MiB), over the master's limit of 268435456 bytes (256.0 MiB)"),
        "{}",
        refused.message()
    );
    let jobs = client.list_jobs(v1::ListJobsRequest {}).await.unwrap();
    assert!(jobs.into_inner().jobs.is_empty());
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bytes_that_are_no_message_are_invalid_argument() {
    // Proves: a request body that does not decode as SubmitJobRequest (field 1 with the
    // wire type 7, which protobuf does not have) is INVALID_ARGUMENT, the decoder's reason
    // in the message; the job list stays empty.
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let channel = tonic::transport::Channel::from_shared(master.url.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut grpc = tonic::client::Grpc::new(channel);
    grpc.ready().await.unwrap();
    let refused = grpc
        .unary(
            tonic::Request::new(vec![0x0fu8, 0x01, 0x02]),
            PathAndQuery::from_static("/octofarm.v1.JobService/SubmitJob"),
            RawCodec,
        )
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::InvalidArgument, "{refused:?}");
    assert!(
        refused
            .message()
            .starts_with("the request does not decode as its message: "),
        "{}",
        refused.message()
    );
    let mut client = master.client().await;
    let jobs = client.list_jobs(v1::ListJobsRequest {}).await.unwrap();
    assert!(jobs.into_inner().jobs.is_empty());
    master.stop().await;
}
