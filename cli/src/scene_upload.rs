//! A scene on its way to a master: read it only if the master would accept its size, and
//! name the cause when the master refuses it as too large anyway.
//!
//! Owns: the client-side size check against the master's limit and the wording of both
//! refusals. Must not touch: the master's own check (`octofarm-master`) or the submit call.

use octofarm_master::{FarmError, MasterConfig};
use std::path::Path;

/// The largest scene an `octofarm serve` accepts, in bytes (its default; serve has no flag
/// to change it).
pub fn master_limit() -> usize {
    MasterConfig::default().max_scene_bytes
}

/// `bytes` in MiB: whole when it is, else with one decimal.
pub fn mib(bytes: u64) -> String {
    if bytes.is_multiple_of(1 << 20) {
        format!("{} MiB", bytes >> 20)
    } else {
        format!("{:.1} MiB", bytes as f64 / f64::from(1 << 20))
    }
}

/// Read the scene at `path`, refusing before reading it when it is over [`master_limit`].
pub fn read(path: &Path) -> Result<Vec<u8>, FarmError> {
    let io = |source| FarmError::Io {
        path: path.to_path_buf(),
        source,
    };
    let size = std::fs::metadata(path).map_err(io)?.len();
    let limit = master_limit() as u64;
    if size > limit {
        return Err(FarmError::Other(format!(
            "the scene {} is {}, over the master's {} limit",
            path.display(),
            mib(size),
            mib(limit)
        )));
    }
    std::fs::read(path).map_err(io)
}

/// A submit's error, with the cause named when the master refused the message as too large
/// (RESOURCE_EXHAUSTED, or OUT_OF_RANGE from a transport's decode limit).
pub fn explain(e: FarmError, path: &Path, size: usize) -> FarmError {
    match e {
        FarmError::Rpc {
            code: tonic::Code::ResourceExhausted | tonic::Code::OutOfRange,
            message,
            ..
        } => FarmError::Other(format!(
            "the master refused the scene {} ({}) as too large: {}",
            path.display(),
            mib(size as u64),
            message
        )),
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_in_mib() {
        assert_eq!(mib(256 << 20), "256 MiB");
        assert_eq!(mib(3 << 19), "1.5 MiB");
    }

    #[test]
    fn a_too_large_refusal_names_the_scene_and_its_size() {
        let e = explain(
            FarmError::from(tonic::Status::out_of_range(
                "decoded message length too large",
            )),
            Path::new("big.nff"),
            300 << 20,
        );
        let text = e.to_string();
        assert!(text.contains("big.nff (300 MiB) as too large"), "{text}");
        let other = explain(
            FarmError::from(tonic::Status::not_found("x")),
            Path::new("a"),
            1,
        );
        assert!(matches!(other, FarmError::Rpc { .. }));
    }
}
