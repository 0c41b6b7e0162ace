//! The master's door: every `JobService`, `WorkerService` and reflection call must carry
//! `authorization: Bearer <token>` when the master has a token (`serve --token` /
//! `OCTOFARM_TOKEN`). Health checks stay open, so container probes need no secret and
//! reveal nothing but "serving".
//!
//! Owns: [`RequireToken`], the tonic interceptor that checks the header before the request
//! body is decoded or any handler runs (a refused call changes nothing), comparing in
//! constant time. Must not touch: what a call does once let in, or TLS (that is the
//! transport's, set up in `server::run`).

use octofarm_proto::auth::{AUTHORIZATION, BEARER_PREFIX};
use std::sync::Arc;
use subtle::ConstantTimeEq;
use tonic::service::Interceptor;
use tonic::{Request, Status};

/// Refuses calls without the master's token with `UNAUTHENTICATED`; lets all in without one.
#[derive(Clone, Default)]
pub struct RequireToken(Option<Arc<[u8]>>);

impl std::fmt::Debug for RequireToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print the token itself.
        f.write_str(if self.0.is_some() {
            "RequireToken(set)"
        } else {
            "RequireToken(none)"
        })
    }
}

impl RequireToken {
    /// Require `token` (`None` or empty = no authentication).
    pub fn new(token: Option<&str>) -> RequireToken {
        RequireToken(
            token
                .filter(|t| !t.is_empty())
                .map(|t| Arc::from(t.as_bytes())),
        )
    }

    /// Whether a token is required.
    pub fn enabled(&self) -> bool {
        self.0.is_some()
    }

    /// Check an `authorization` header value (`None` = absent).
    pub fn check(&self, header: Option<&[u8]>) -> Result<(), Status> {
        let Some(want) = &self.0 else {
            return Ok(());
        };
        let Some(got) = header else {
            return Err(Status::unauthenticated(
                "this master wants a token: authorization: Bearer <token> (--token / OCTOFARM_TOKEN)",
            ));
        };
        let presented = got.strip_prefix(BEARER_PREFIX.as_bytes()).unwrap_or(&[]);
        // `ct_eq` on slices of unequal length is false at once: the length may leak, the
        // bytes do not.
        if bool::from(presented.ct_eq(want)) {
            Ok(())
        } else {
            Err(Status::unauthenticated("wrong token"))
        }
    }
}

impl Interceptor for RequireToken {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        let header = req.metadata().get(AUTHORIZATION).map(|v| v.as_bytes());
        self.check(header)?;
        Ok(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_token_everyone_is_let_in() {
        let t = RequireToken::new(None);
        assert!(t.check(None).is_ok());
        assert!(RequireToken::new(Some("")).check(None).is_ok());
    }

    #[test]
    fn with_a_token_only_the_exact_bearer_header_passes() {
        let t = RequireToken::new(Some("s3cret"));
        assert!(t.check(Some(b"Bearer s3cret")).is_ok());
        for bad in [
            &b""[..],
            b"s3cret",
            b"Bearer s3cre",
            b"Bearer s3cretX",
            b"bearer s3cret",
            b"Basic s3cret",
        ] {
            let e = t.check(Some(bad)).unwrap_err();
            assert_eq!(e.code(), tonic::Code::Unauthenticated, "{bad:?}");
        }
        assert_eq!(
            t.check(None).unwrap_err().code(),
            tonic::Code::Unauthenticated
        );
    }

    #[test]
    fn debug_does_not_print_the_token() {
        assert!(!format!("{:?}", RequireToken::new(Some("s3cret"))).contains("s3cret"));
    }
}
