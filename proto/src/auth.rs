//! How a client or worker reaches a master: the shared token it sends and the CA it trusts.
//!
//! Owns: [`Access`] (token + CA, from `--token`/`OCTOFARM_TOKEN` and `--ca`), the
//! [`Bearer`] interceptor that puts `authorization: Bearer <token>` on every call, and
//! [`Access::endpoint`] (a tonic endpoint with TLS when the URL is `https://` or a CA is
//! given), and [`token_from`] (`--token` or the first line of `--token-file`). Must not touch: the master's check of the token (`octofarm-master`'s `auth`
//! module) or any retry policy.

use std::path::PathBuf;
use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::Interceptor;
use tonic::transport::{Certificate, ClientTlsConfig, Endpoint};

/// The metadata key the token travels in (gRPC metadata keys are lowercase).
pub const AUTHORIZATION: &str = "authorization";

/// The scheme before the token in [`AUTHORIZATION`].
pub const BEARER_PREFIX: &str = "Bearer ";

/// Longest token file read, in bytes (a token is a line of a few dozen characters).
pub const MAX_TOKEN_FILE_BYTES: u64 = 4096;

/// The token from `--token`, or the first line of `--token-file` (an empty flag = none
/// given; an empty first line, an unreadable or oversized file = an error naming it).
pub fn token_from(
    flag: Option<&str>,
    file: Option<&std::path::Path>,
) -> Result<Option<String>, String> {
    token_from_flags(flag, file, "--token-file")
}

/// [`token_from`] for a file flag of another name (`serve --worker-token-file`), which
/// its errors name.
pub fn token_from_flags(
    flag: Option<&str>,
    file: Option<&std::path::Path>,
    file_flag: &str,
) -> Result<Option<String>, String> {
    let Some(path) = file else {
        return Ok(flag.filter(|t| !t.is_empty()).map(str::to_string));
    };
    let at = |e: std::io::Error| format!("{file_flag} {}: {e}", path.display());
    let size = std::fs::metadata(path).map_err(at)?.len();
    if size > MAX_TOKEN_FILE_BYTES {
        return Err(format!(
            "{file_flag} {}: {size} bytes, over the {MAX_TOKEN_FILE_BYTES}-byte limit for a token",
            path.display()
        ));
    }
    let text = std::fs::read_to_string(path).map_err(at)?;
    match text.lines().next().map(str::trim) {
        Some(t) if !t.is_empty() => Ok(Some(t.to_string())),
        _ => Err(format!(
            "{file_flag} {}: the first line is empty",
            path.display()
        )),
    }
}

/// What a client or worker needs to be let in: the token and the CA to trust.
#[derive(Debug, Clone, Default)]
pub struct Access {
    /// The shared token (`None` = send none: a master with a token refuses every call).
    pub token: Option<String>,
    /// PEM file of the CA that signed the master's certificate (implies TLS).
    pub ca: Option<PathBuf>,
}

impl Access {
    /// The interceptor sending this access' token.
    pub fn bearer(&self) -> Result<Bearer, String> {
        Bearer::new(self.token.as_deref())
    }

    /// An endpoint for `url`: TLS with the CA when one is given (or the URL is
    /// `https://`, then the system's roots are not used: give `--ca`).
    /// A URL without `http://` or `https://` (`127.0.0.1:50051`) is refused here, with the
    /// URL it probably meant, rather than failing every connect later.
    pub fn endpoint(&self, url: &str) -> Result<Endpoint, String> {
        let scheme = url.split_once("://").map(|(s, _)| s.to_ascii_lowercase());
        if !matches!(scheme.as_deref(), Some("http" | "https")) {
            return Err(format!(
                "bad master URL {url:?}: it must start with http:// or https:// (e.g. http://{})",
                url.split_once("://").map_or(url, |(_, rest)| rest)
            ));
        }
        let mut ep = Endpoint::from_shared(url.to_string())
            .map_err(|e| format!("bad master URL {url:?}: {e}"))?;
        if let Some(ca) = &self.ca {
            let pem = std::fs::read(ca).map_err(|e| format!("{}: {e}", ca.display()))?;
            let tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem));
            ep = ep
                .tls_config(tls)
                .map_err(|e| format!("TLS with {}: {e}", ca.display()))?;
        } else if scheme.as_deref() == Some("https") {
            return Err(format!(
                "{url}: an https:// master needs --ca (the PEM of the CA that signed its certificate)"
            ));
        }
        Ok(ep)
    }
}

/// Adds `authorization: Bearer <token>` to every request (nothing when there is no token).
#[derive(Debug, Clone, Default)]
pub struct Bearer(Option<MetadataValue<Ascii>>);

impl Bearer {
    /// The interceptor for `token`; a token that cannot travel as metadata is an error.
    pub fn new(token: Option<&str>) -> Result<Bearer, String> {
        match token {
            None => Ok(Bearer(None)),
            Some(t) => format!("{BEARER_PREFIX}{t}")
                .parse()
                .map(|v| Bearer(Some(v)))
                .map_err(|_| "the token must be printable ASCII".to_string()),
        }
    }
}

impl Interceptor for Bearer {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(v) = &self.0 {
            req.metadata_mut().insert(AUTHORIZATION, v.clone());
        }
        Ok(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearer_sets_the_header_only_with_a_token() {
        let mut none = Bearer::new(None).unwrap();
        let req = none.call(tonic::Request::new(())).unwrap();
        assert!(req.metadata().get(AUTHORIZATION).is_none());
        let mut some = Bearer::new(Some("s3cret")).unwrap();
        let req = some.call(tonic::Request::new(())).unwrap();
        assert_eq!(req.metadata().get(AUTHORIZATION).unwrap(), "Bearer s3cret");
    }

    #[test]
    fn a_token_with_a_newline_is_refused() {
        assert!(Bearer::new(Some("a\nb")).is_err());
    }

    #[test]
    fn a_url_without_http_or_https_is_refused_with_the_url_it_probably_meant() {
        let e = Access::default().endpoint("127.0.0.1:50051").unwrap_err();
        assert_eq!(
            e,
            "bad master URL \"127.0.0.1:50051\": it must start with http:// or https:// (e.g. http://127.0.0.1:50051)"
        );
        assert!(Access::default().endpoint("ftp://x:1").is_err());
        assert!(Access::default().endpoint("HTTP://x:1").is_ok());
    }

    #[test]
    fn https_without_a_ca_is_refused() {
        assert!(Access::default().endpoint("https://x:1").is_err());
        assert!(Access::default().endpoint("http://x:1").is_ok());
    }
}
