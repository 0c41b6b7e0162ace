//! How the farm's long-running binaries log: `octofarm serve` and `octofarm-worker` both
//! install [`init`], so an operator reads one line per event on stderr, in the same form
//! from both:
//!
//! ```text
//! 2026-12-21T16:20:01.031Z  INFO listening on 127.0.0.1:50051 (plain TCP), data in /var/lib/octofarm; ...
//! 2026-12-21T16:20:03.512Z  WARN master http://m:50051 unreachable (...); retry 3 in 0.4 s
//! ```
//!
//! Owns: the subscriber (format, filter from `-v`/`-q` or `RUST_LOG`) and [`chain`], the
//! one-line text of an error with its causes that the binaries print. Must not touch: what
//! is logged (the `tracing` calls live with the code that knows the event) or a library's
//! own output: without [`init`] (tests, `octofarm render`'s in-process farm) nothing prints.

use tracing_subscriber::EnvFilter;

/// The crates whose events an operator wants; every other crate (h2, hyper, tonic) logs
/// warnings and errors only, whatever `-v` says (their debug output is per frame).
const OURS: [&str; 4] = [
    "octofarm_master",
    "octofarm_worker",
    "octofarm_cli",
    "octofarm_proto",
];

/// The filter for `verbose` `-v`s and `quiet` `-q`s: info by default, debug with `-v`,
/// trace with `-vv`; warnings only with `-q`, errors only with `-qq`.
pub fn directives(verbose: u8, quiet: u8) -> String {
    let level = match i16::from(verbose) - i16::from(quiet) {
        i16::MIN..=-2 => "error",
        -1 => "warn",
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let theirs = if quiet >= 2 { "error" } else { "warn" };
    let mut d = theirs.to_string();
    for c in OURS {
        d.push_str(&format!(",{c}={level}"));
    }
    d
}

/// Log to stderr, filtered by `RUST_LOG` when it is set (its syntax: `info`,
/// `octofarm_master=debug,h2=trace`...), else by [`directives`]. A second call (tests that
/// run a binary's main twice) keeps the first subscriber.
pub fn init(verbose: u8, quiet: u8) {
    let filter = match std::env::var("RUST_LOG") {
        Ok(v) if !v.trim().is_empty() => EnvFilter::try_new(&v).unwrap_or_else(|e| {
            eprintln!("RUST_LOG={v:?} ignored: {e}");
            EnvFilter::new(directives(verbose, quiet))
        }),
        _ => EnvFilter::new(directives(verbose, quiet)),
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        // A closed stderr (a supervisor or a test that read the first line and went away)
        // loses the log, never the process: without this, a failed write is reported with
        // eprint!, which panics.
        .log_internal_errors(false)
        .try_init();
}

/// `e` and its causes as one line, `a: b: c`, each cause once: a cause whose text the line
/// already holds (a message that formats its own source, as tonic's connect error does) is
/// not repeated.
pub fn chain(e: &dyn std::error::Error) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !text.is_empty() && !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = c.source();
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn v_and_q_move_our_level_only() {
        assert!(directives(0, 0).starts_with("warn,octofarm_master=info"));
        assert!(directives(1, 0).contains("octofarm_worker=debug"));
        assert!(directives(3, 0).contains("octofarm_cli=trace"));
        assert!(directives(0, 1).contains("octofarm_master=warn"));
        assert!(directives(0, 2).starts_with("error,octofarm_master=error"));
        for d in [directives(0, 0), directives(2, 0)] {
            assert!(EnvFilter::try_new(&d).is_ok(), "{d}");
        }
    }
}
