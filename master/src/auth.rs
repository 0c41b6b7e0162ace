//! The master's door: who may call what. Two roles, each with its own credential:
//!
//! | role | credential (`serve`) | may call |
//! |---|---|---|
//! | worker | `--worker-token`, else `--token` | `WorkerService` (register, lease, heartbeat, complete, release, fetch scene) |
//! | client | `--client-token`, else `--token` | `JobService` (submit, list, watch, fetch, cancel, delete) and the dashboard |
//! | either | | reflection |
//! | anyone | | health checks (container probes need no secret and learn nothing but "serving") |
//!
//! A call must carry `authorization: Bearer <token>` (the scheme in any case, RFC 6750)
//! when its role has a credential; a role without one is open to all. A missing or unknown
//! token is UNAUTHENTICATED; the other role's token is PERMISSION_DENIED (so a client
//! cannot pose as a worker and hand in pixels, and a worker cannot cancel or delete jobs).
//! With `--token` alone both roles share it, as before there were roles.
//!
//! Owns: [`Door`], the tonic interceptor that checks the header before the request body is
//! decoded or any handler runs (a refused call changes nothing), comparing in constant time
//! against every credential, and the log line of each refusal (never the secret). Must not
//! touch: what a call does once let in, or TLS (that is the transport's, set up in
//! `server::run`).

use octofarm_proto::auth::AUTHORIZATION;
use std::sync::Arc;
use subtle::ConstantTimeEq;
use tonic::service::Interceptor;
use tonic::{Request, Status};

/// Who a credential belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A render worker (`WorkerService`).
    Worker,
    /// A client: the CLI, a script, the dashboard (`JobService`).
    Client,
}

impl Role {
    fn service(self) -> &'static str {
        match self {
            Role::Worker => "WorkerService",
            Role::Client => "JobService",
        }
    }

    fn flag(self) -> &'static str {
        match self {
            Role::Worker => "the master's --worker-token, or its --token",
            Role::Client => "the master's --client-token, or its --token",
        }
    }

    fn name(self) -> &'static str {
        match self {
            Role::Worker => "worker",
            Role::Client => "client",
        }
    }
}

/// Which roles a service lets in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Admits {
    /// One role only.
    Only(Role),
    /// Either role (reflection).
    Either,
}

/// The master's credentials, one per role (`None` = that role is open).
#[derive(Clone, Default)]
pub struct Credentials {
    /// What workers must present.
    worker: Option<Arc<[u8]>>,
    /// What clients must present.
    client: Option<Arc<[u8]>>,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print a token itself.
        let set = |t: &Option<Arc<[u8]>>| if t.is_some() { "set" } else { "none" };
        write!(
            f,
            "Credentials(worker: {}, client: {})",
            set(&self.worker),
            set(&self.client)
        )
    }
}

impl Credentials {
    /// Credentials for the two roles (`None` or empty = that role is open).
    pub fn new(worker: Option<&str>, client: Option<&str>) -> Credentials {
        let own = |t: Option<&str>| t.filter(|t| !t.is_empty()).map(|t| Arc::from(t.as_bytes()));
        Credentials {
            worker: own(worker),
            client: own(client),
        }
    }

    /// Whether `role` must present a credential.
    pub fn required(&self, role: Role) -> bool {
        self.of(role).is_some()
    }

    fn of(&self, role: Role) -> &Option<Arc<[u8]>> {
        match role {
            Role::Worker => &self.worker,
            Role::Client => &self.client,
        }
    }

    /// Whether `presented` is `role`'s credential, compared in constant time (`ct_eq` on
    /// slices of unequal length is false at once: a length may leak, the bytes do not).
    fn is(&self, role: Role, presented: &[u8]) -> bool {
        self.of(role)
            .as_ref()
            .is_some_and(|t| bool::from(presented.ct_eq(t)))
    }

    /// The interceptor for a service that lets in `role` only.
    pub fn door(&self, role: Role) -> Door {
        Door {
            credentials: self.clone(),
            admits: Admits::Only(role),
        }
    }

    /// The interceptor for a service that lets in either role (reflection).
    pub fn door_for_either(&self) -> Door {
        Door {
            credentials: self.clone(),
            admits: Admits::Either,
        }
    }
}

/// The token of an `authorization` value `Bearer <token>`, the scheme in any case and
/// followed by one or more spaces (RFC 6750, 2.1); `None` for another scheme.
pub fn bearer_token(header: &[u8]) -> Option<&[u8]> {
    const SCHEME: &[u8] = b"bearer";
    let (scheme, rest) = header.split_at_checked(SCHEME.len())?;
    if !scheme.eq_ignore_ascii_case(SCHEME) || rest.first() != Some(&b' ') {
        return None;
    }
    let start = rest.iter().position(|&c| c != b' ')?;
    Some(&rest[start..])
}

/// Refuses calls that do not carry a credential of the roles a service admits:
/// UNAUTHENTICATED without one or with an unknown one, PERMISSION_DENIED with the other
/// role's. Lets all in when the roles it admits are open.
#[derive(Clone, Debug)]
pub struct Door {
    credentials: Credentials,
    admits: Admits,
}

impl Door {
    /// Check an `authorization` header value (`None` = absent).
    pub fn check(&self, header: Option<&[u8]>) -> Result<(), Status> {
        let c = &self.credentials;
        let wanted = match self.admits {
            Admits::Only(role) if !c.required(role) => return Ok(()),
            Admits::Either if !c.required(Role::Worker) || !c.required(Role::Client) => {
                return Ok(());
            }
            Admits::Only(role) => Some(role),
            Admits::Either => None,
        };
        let what = |r: Option<Role>| match r {
            Some(r) => format!("a {} token ({})", r.name(), r.flag()),
            None => "a worker or client token".to_string(),
        };
        let Some(header) = header else {
            return Err(Status::unauthenticated(format!(
                "this master wants {}: send it with --token-file or --token (authorization: Bearer <token>)",
                what(wanted)
            )));
        };
        let Some(presented) = bearer_token(header) else {
            return Err(Status::unauthenticated(
                "the authorization header must be Bearer <token>",
            ));
        };
        // Both compared always, so the time taken does not tell which one matched.
        let (worker, client) = (c.is(Role::Worker, presented), c.is(Role::Client, presented));
        let other = |r: Role| match r {
            Role::Worker => (client, Role::Client),
            Role::Client => (worker, Role::Worker),
        };
        match wanted {
            None if worker || client => Ok(()),
            Some(Role::Worker) if worker => Ok(()),
            Some(Role::Client) if client => Ok(()),
            Some(want) if other(want).0 => Err(Status::permission_denied(format!(
                "a {} credential may not call {}: it wants {}",
                other(want).1.name(),
                want.service(),
                what(Some(want))
            ))),
            _ => Err(Status::unauthenticated(format!(
                "wrong token: this master wants {}",
                what(wanted)
            ))),
        }
    }

    /// What this door guards, for the log.
    fn guards(&self) -> &'static str {
        match self.admits {
            Admits::Only(r) => r.service(),
            Admits::Either => "reflection",
        }
    }
}

impl Interceptor for Door {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        let header = req.metadata().get(AUTHORIZATION).map(|v| v.as_bytes());
        if let Err(refused) = self.check(header) {
            let from = req
                .remote_addr()
                .map_or_else(|| "an unknown address".to_string(), |a| a.to_string());
            tracing::warn!(
                "refused a {} call from {from}: {:?}, {}",
                self.guards(),
                refused.code(),
                refused.message()
            );
            return Err(refused);
        }
        Ok(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::Code;

    fn code(d: &Door, header: &[u8]) -> Code {
        match d.check(Some(header)) {
            Ok(()) => Code::Ok,
            Err(s) => s.code(),
        }
    }

    #[test]
    fn without_credentials_everyone_is_let_in() {
        let c = Credentials::new(None, Some(""));
        for d in [
            c.door(Role::Worker),
            c.door(Role::Client),
            c.door_for_either(),
        ] {
            assert!(d.check(None).is_ok());
        }
    }

    #[test]
    fn one_shared_token_lets_both_roles_in_with_the_exact_bearer_header() {
        let c = Credentials::new(Some("s3cret"), Some("s3cret"));
        for d in [
            c.door(Role::Worker),
            c.door(Role::Client),
            c.door_for_either(),
        ] {
            assert_eq!(code(&d, b"Bearer s3cret"), Code::Ok);
            for bad in [
                &b""[..],
                b"s3cret",
                b"Bearer s3cre",
                b"Bearer s3cretX",
                b"Bearers3cret",
                b"Basic s3cret",
            ] {
                assert_eq!(code(&d, bad), Code::Unauthenticated, "{bad:?}");
            }
            assert_eq!(d.check(None).unwrap_err().code(), Code::Unauthenticated);
        }
    }

    #[test]
    fn the_bearer_scheme_is_case_insensitive() {
        let d = Credentials::new(Some("t"), Some("t")).door(Role::Client);
        for ok in [&b"bearer t"[..], b"BEARER t", b"BeArEr t", b"Bearer   t"] {
            assert_eq!(code(&d, ok), Code::Ok, "{ok:?}");
        }
        assert_eq!(bearer_token(b"bearer"), None);
        assert_eq!(bearer_token(b"Bearer "), None);
    }

    #[test]
    fn each_role_gets_only_its_service_and_the_other_token_is_permission_denied() {
        let c = Credentials::new(Some("w"), Some("c"));
        let (workers, clients, either) = (
            c.door(Role::Worker),
            c.door(Role::Client),
            c.door_for_either(),
        );
        assert_eq!(code(&workers, b"Bearer w"), Code::Ok);
        assert_eq!(code(&clients, b"Bearer c"), Code::Ok);
        assert_eq!(code(&workers, b"Bearer c"), Code::PermissionDenied);
        assert_eq!(code(&clients, b"Bearer w"), Code::PermissionDenied);
        assert_eq!(code(&workers, b"Bearer x"), Code::Unauthenticated);
        assert_eq!(code(&either, b"Bearer w"), Code::Ok);
        assert_eq!(code(&either, b"Bearer c"), Code::Ok);
        assert_eq!(code(&either, b"Bearer x"), Code::Unauthenticated);
        let refused = workers.check(Some(b"Bearer c")).unwrap_err();
        assert!(
            refused
                .message()
                .contains("client credential may not call WorkerService"),
            "{}",
            refused.message()
        );
    }

    #[test]
    fn an_open_role_lets_anyone_in_while_the_other_is_guarded() {
        let c = Credentials::new(Some("w"), None);
        assert!(c.door(Role::Client).check(None).is_ok());
        assert!(c.door_for_either().check(None).is_ok());
        assert_eq!(
            c.door(Role::Worker).check(None).unwrap_err().code(),
            Code::Unauthenticated
        );
    }

    #[test]
    fn debug_does_not_print_a_token() {
        let c = Credentials::new(Some("s3cret"), Some("t0ken"));
        let text = format!("{:?} {:?}", c, c.door(Role::Worker));
        assert!(
            !text.contains("s3cret") && !text.contains("t0ken"),
            "{text}"
        );
    }
}
