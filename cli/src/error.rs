//! The `octofarm` command's one error enum: what a command reports before the binary
//! prints `error: ...` and exits 1.
//!
//! Owns: gathering the libraries' errors under one type, their messages unchanged, and
//! [`chain`], the one line `main.rs` prints. Must not touch: printing or exit codes
//! (`main.rs`).

/// Everything a command of `octofarm` can fail with.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The master library failed (serving, client calls, the local farm).
    #[error(transparent)]
    Farm(#[from] octofarm_master::FarmError),
    /// The renderer library failed (reading or parsing a scene, settings, image output).
    #[error(transparent)]
    Render(#[from] octofarm_shared::Error),
    /// A command's own check failed (flags that do not go together, bad values), explained.
    #[error("{0}")]
    Usage(String),
}

impl From<String> for CliError {
    fn from(s: String) -> Self {
        CliError::Usage(s)
    }
}

/// `e` and its causes as one line, `a: b: c`, each cause once (see
/// [`octofarm_proto::log::chain`], which the worker and the client helpers use too).
pub fn chain(e: &dyn std::error::Error) -> String {
    octofarm_proto::log::chain(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An error with a message and an optional cause.
    #[derive(Debug)]
    struct E(&'static str, Option<Box<E>>);

    impl std::fmt::Display for E {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(self.0)
        }
    }

    impl std::error::Error for E {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            self.1.as_deref().map(|e| e as _)
        }
    }

    #[test]
    fn each_cause_appears_once() {
        // As hyper's connect error: "tcp connect error" whose cause is the OS error, under
        // a transport error that says only "transport error".
        let os = E("Connection refused (os error 111)", None);
        let connect = E("tcp connect error", Some(Box::new(os)));
        let transport = E("transport error", Some(Box::new(connect)));
        assert_eq!(
            chain(&transport),
            "transport error: tcp connect error: Connection refused (os error 111)"
        );
        // A message that already formats its cause does not get it twice.
        let inner = E("scheme is missing", None);
        let outer = E("invalid URL, scheme is missing", Some(Box::new(inner)));
        assert_eq!(chain(&outer), "invalid URL, scheme is missing");
    }
}
