//! `octofarm-worker`: parse flags, install the log, run the worker library until SIGTERM or
//! ctrl-c, exit with the status of `octofarm_worker::exit`.
//! Owns: flags, signals and the exit status only; the loop is `octofarm_worker::run`.

use clap::Parser;
use std::process::ExitCode;

/// What `--help` says after the flags: the exit codes (`octofarm_worker::exit`).
const AFTER_HELP: &str = "\
Logs go to stderr, one line an event (info by default; -v debug, -q warnings only;
RUST_LOG, e.g. RUST_LOG=octofarm_worker=debug, overrides both).

An unreachable master is retried with a backoff that doubles up to 2 s, each retry logged.

Exit status:
  0  stopped by ctrl-c or SIGTERM (the task in hand finished and handed in)
  1  any other failure (the thread pool or runtime could not start)
  2  a bad command line
  3  a configuration that cannot work: a malformed --master URL (it must start with
     http:// or https://), an https:// master without --ca, an unreadable --ca or --token-file
  4  the master refused the token (UNAUTHENTICATED: none given, or a wrong one)
  5  the master refused the token's role (PERMISSION_DENIED: a client's token, not a worker's)";

/// A render worker for an octofarm master: pulls scanline tasks and renders them.
#[derive(Parser, Debug)]
#[command(name = "octofarm-worker", version, after_help = AFTER_HELP)]
struct Args {
    /// The master's URL.
    #[arg(long, env = "OCTOFARM_MASTER", value_name = "URL")]
    master: String,
    /// Render threads (0 = every core).
    #[arg(long, env = "OCTOFARM_THREADS", default_value_t = 0, value_name = "N")]
    threads: usize,
    /// Name shown in job summaries (default: the host name).
    #[arg(long, env = "OCTOFARM_NAME", value_name = "NAME")]
    name: Option<String>,
    /// The workers' token of the master (its --worker-token, else its --token), sent as
    /// `authorization: Bearer` on every call. Visible to every user in `ps`: prefer
    /// --token-file.
    #[arg(
        long,
        env = "OCTOFARM_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    token: Option<String>,
    /// Read the token from this file (its first line; surrounding whitespace ignored).
    #[arg(
        long,
        env = "OCTOFARM_TOKEN_FILE",
        value_name = "FILE",
        conflicts_with = "token"
    )]
    token_file: Option<std::path::PathBuf>,
    /// Most rows to lease and render together as one run of consecutive tasks (each task
    /// keeps its own lease; fewer when rows are slow, so that a run renders in about 20 ms,
    /// and the master shortens runs near a job's end); 1 = one task a round trip.
    #[arg(long, env = "OCTOFARM_RUN_ROWS", value_name = "N", default_value_t = octofarm_worker::DEFAULT_RUN_ROWS, value_parser = clap::value_parser!(u32).range(1..))]
    run_rows: u32,
    /// Refuse a scene whose accelerators may take more than this to build (e.g. 512M, 2G,
    /// 1GiB): its task fails with both figures and the worker takes other work. Default:
    /// half of the machine's memory, or of the cgroup's limit when one is set.
    #[arg(long, env = "OCTOFARM_MAX_MEMORY", value_name = "BYTES", value_parser = octofarm_worker::memory::parse_bytes, default_value_t = octofarm_worker::memory::default_max_memory())]
    max_memory: u64,
    /// PEM of the CA that signed the master's TLS certificate (use an https:// --master).
    #[arg(long, env = "OCTOFARM_CA", value_name = "FILE")]
    ca: Option<std::path::PathBuf>,
    /// More log lines: -v debug, -vv trace (RUST_LOG overrides).
    #[arg(short, long, action = clap::ArgAction::Count, conflicts_with = "quiet")]
    verbose: u8,
    /// Fewer log lines: -q warnings and errors, -qq errors only.
    #[arg(short, long, action = clap::ArgAction::Count)]
    quiet: u8,
}

/// Resolves on ctrl-c or SIGTERM.
async fn signalled() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(t) => t,
                Err(_) => {
                    let _ = ctrl_c.await;
                    return;
                }
            };
        tokio::select! {
            _ = ctrl_c => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = ctrl_c.await;
}

/// The token from `--token`, or the first line of `--token-file`.
fn token(args: &Args) -> Result<Option<String>, String> {
    octofarm_proto::auth::token_from(args.token.as_deref(), args.token_file.as_deref())
}

fn main() -> ExitCode {
    use octofarm_worker::exit;
    let args = Args::parse();
    octofarm_proto::log::init(args.verbose, args.quiet);
    let token = match token(&args) {
        Ok(t) => t,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(exit::CONFIG);
        }
    };
    let mut config = octofarm_worker::WorkerConfig::new(&args.master);
    config.threads = args.threads;
    config.run_rows = args.run_rows;
    config.max_memory = args.max_memory;
    config.access = octofarm_proto::auth::Access { token, ca: args.ca };
    if let Some(name) = args.name {
        config.name = name;
    }
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            tracing::error!("tokio runtime: {e}");
            return ExitCode::from(exit::FAILURE);
        }
    };
    match rt.block_on(octofarm_worker::run(config, signalled())) {
        Ok(report) => {
            tracing::info!(
                "stopped after {} tasks ({} rows)",
                report.tasks_accepted,
                report.rows
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("exiting with status {}: {e}", e.exit_code());
            ExitCode::from(e.exit_code())
        }
    }
}
