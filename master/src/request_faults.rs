//! Requests the master cannot read, answered with the codes the proto documents: tonic's
//! codec refuses a message over the size limit with OUT_OF_RANGE ("decoded message length
//! too large") and one that does not decode with INTERNAL, though both are the caller's
//! fault. This tower layer, in front of every service, rewrites those answers:
//!
//! | tonic says | the caller gets |
//! |---|---|
//! | OUT_OF_RANGE "Error, decoded message length too large: found N bytes, the limit is: L bytes" | RESOURCE_EXHAUSTED "the request is N bytes (X MiB), over the master's limit of L bytes (256 MiB)" |
//! | INTERNAL "failed to decode Protobuf message: ..." | INVALID_ARGUMENT "the request does not decode as its message: ..." |
//! | INTERNAL "Missing request message." | INVALID_ARGUMENT "the request holds no message" |
//!
//! Owns: [`FaultLayer`] and that table. Must not touch: any other answer (a handler's status,
//! a success, a stream's body): it reads only the headers of a trailers-only answer, which
//! is how tonic refuses a request it could not decode.

use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};
use tonic::{Code, Status};

/// What tonic's codec writes before the sizes of a message over the limit.
const TOO_LARGE: &str = "Error, decoded message length too large: found ";
/// What tonic-prost writes before a decode error.
const UNDECODABLE: &str = "failed to decode Protobuf message: ";
/// tonic's answer to a unary call whose body holds no message.
const MISSING: &str = "Missing request message.";

/// The status the caller should get instead of `status`, if it is one of the codec's.
pub fn rewrite(status: &Status) -> Option<Status> {
    let msg = status.message();
    match status.code() {
        Code::OutOfRange => {
            let sizes = msg.strip_prefix(TOO_LARGE)?;
            // "N bytes, the limit is: L bytes"
            let mut numbers = sizes
                .split(|c: char| !c.is_ascii_digit())
                .filter(|s| !s.is_empty())
                .filter_map(|s| s.parse::<u64>().ok());
            let (found, limit) = (numbers.next()?, numbers.next()?);
            Some(Status::resource_exhausted(format!(
                "the request is {found} bytes ({}), over the master's limit of {limit} bytes ({})",
                mib(found),
                mib(limit)
            )))
        }
        Code::Internal if msg.starts_with(UNDECODABLE) => Some(Status::invalid_argument(format!(
            "the request does not decode as its message: {}",
            &msg[UNDECODABLE.len()..]
        ))),
        Code::Internal if msg == MISSING => {
            Some(Status::invalid_argument("the request holds no message"))
        }
        _ => None,
    }
}

/// `bytes` in MiB, one decimal.
fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / f64::from(1 << 20))
}

/// Rewrite the headers of a trailers-only answer carrying one of the codec's statuses.
fn fix_headers(headers: &mut http::HeaderMap) {
    // Only the two codes the codec uses are looked at (no copy of the headers otherwise).
    let suspect = headers
        .get(Status::GRPC_STATUS)
        .is_some_and(|v| v.as_bytes() == b"11" || v.as_bytes() == b"13");
    if !suspect {
        return;
    }
    let Some(better) = Status::from_header_map(headers).as_ref().and_then(rewrite) else {
        return;
    };
    headers.remove(Status::GRPC_MESSAGE);
    headers.remove(Status::GRPC_STATUS_DETAILS);
    if better.add_header(headers).is_err() {
        // add_header fails only on a message that cannot be a header; ours can.
        tracing::debug!("could not rewrite a codec status");
    }
}

/// The tower layer for the tonic server that applies [`rewrite`] to every answer.
#[derive(Debug, Clone, Copy, Default)]
pub struct FaultLayer;

impl<S> tower::Layer<S> for FaultLayer {
    type Service = Faults<S>;

    fn layer(&self, inner: S) -> Faults<S> {
        Faults { inner }
    }
}

/// The service [`FaultLayer`] wraps around the tonic routes.
#[derive(Debug, Clone)]
pub struct Faults<S> {
    inner: S,
}

impl<S, B, RB> tower::Service<http::Request<B>> for Faults<S>
where
    S: tower::Service<http::Request<B>, Response = http::Response<RB>>,
    S::Future: Send + 'static,
{
    type Response = S::Response;
    type Error = S::Error;
    type Future = Pin<Box<dyn Future<Output = Result<S::Response, S::Error>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<B>) -> Self::Future {
        let fut = self.inner.call(req);
        Box::pin(async move {
            let mut res = fut.await?;
            fix_headers(res.headers_mut());
            Ok(res)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_over_the_limit_becomes_resource_exhausted_with_both_sizes() {
        let s = Status::out_of_range(
            "Error, decoded message length too large: found 314572800 bytes, the limit is: 268435456 bytes",
        );
        let r = rewrite(&s).unwrap();
        assert_eq!(r.code(), Code::ResourceExhausted);
        assert_eq!(
            r.message(),
            "the request is 314572800 bytes (300.0 MiB), over the master's limit of 268435456 bytes (256.0 MiB)"
        );
    }

    #[test]
    fn an_undecodable_or_empty_request_becomes_invalid_argument() {
        let s = Status::internal("failed to decode Protobuf message: invalid wire type value: 7");
        let r = rewrite(&s).unwrap();
        assert_eq!(r.code(), Code::InvalidArgument);
        assert!(r.message().ends_with("invalid wire type value: 7"));
        assert_eq!(
            rewrite(&Status::internal(MISSING)).unwrap().code(),
            Code::InvalidArgument
        );
    }

    #[test]
    fn every_other_status_is_left_alone() {
        for s in [
            Status::internal("storing the job failed"),
            Status::out_of_range("row 9 is past the image"),
            Status::not_found("job 3"),
        ] {
            assert!(rewrite(&s).is_none(), "{s:?}");
        }
    }

    #[test]
    fn headers_are_rewritten_in_place() {
        let mut h = http::HeaderMap::new();
        Status::internal("failed to decode Protobuf message: x")
            .add_header(&mut h)
            .unwrap();
        fix_headers(&mut h);
        let s = Status::from_header_map(&h).unwrap();
        assert_eq!(s.code(), Code::InvalidArgument);
        let mut ok = http::HeaderMap::new();
        ok.insert(
            "content-type",
            http::HeaderValue::from_static("application/grpc"),
        );
        fix_headers(&mut ok);
        assert_eq!(ok.len(), 1);
    }
}
