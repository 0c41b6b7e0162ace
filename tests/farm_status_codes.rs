//! Requests the master cannot read get the codes the proto documents, with messages that
//! name the cause: a request over the 256 MiB limit is RESOURCE_EXHAUSTED naming both
//! sizes (not OUT_OF_RANGE "decoded message length too large"), bytes that are no message
//! are INVALID_ARGUMENT (not INTERNAL); neither queues anything.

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
async fn a_request_over_the_limit_is_resource_exhausted_with_both_sizes() {
    // Proves: a SubmitJob whose gRPC frame declares 0x12345678 bytes (291.3 MiB, over the
    // 256 MiB limit; the client checks nothing) gets RESOURCE_EXHAUSTED with its size and
    // the master's limit, not OUT_OF_RANGE "decoded message length too large"; nothing is
    // queued. (The frame declares the size and the body stops there: sent whole, 291 MiB
    // outrun the HTTP/2 window and the client's own stack resets the stream before it
    // reads the answer, which is why `octofarm submit` checks the size before sending.)
    use tonic::codegen::Service as _;
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let mut channel = tonic::transport::Channel::from_shared(master.url.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    // Uncompressed, length 0x12345678 (big-endian), then a few bytes of the message.
    let frame = String::from("\0\x12\x34\x56\x78v 0 0 0");
    let req = tonic::codegen::http::Request::builder()
        .method("POST")
        .uri(format!("{}/octofarm.v1.JobService/SubmitJob", master.url))
        .header("content-type", "application/grpc")
        .header("te", "trailers")
        .body(tonic::body::Body::new(frame))
        .unwrap();
    std::future::poll_fn(|cx| channel.poll_ready(cx))
        .await
        .unwrap();
    let resp = channel.call(req).await.expect("an answer");
    let status = tonic::Status::from_header_map(resp.headers()).expect("a trailers-only status");
    assert_eq!(status.code(), tonic::Code::ResourceExhausted, "{status:?}");
    assert_eq!(
        status.message(),
        "the request is 305419896 bytes (291.3 MiB), over the master's limit of 268435456 bytes (256.0 MiB)"
    );
    let mut client = master.client().await;
    let jobs = client
        .list_jobs(v1::ListJobsRequest::default())
        .await
        .unwrap();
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
    let jobs = client
        .list_jobs(v1::ListJobsRequest::default())
        .await
        .unwrap();
    assert!(jobs.into_inner().jobs.is_empty());
    master.stop().await;
}
