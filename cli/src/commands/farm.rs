//! The farm commands of `octofarm`: `serve`, `submit`, `jobs`, `watch`, `fetch`, `cancel`,
//! `rm`, the job controls (in [`super::control`]), and the farm path of `render`
//! ([`render_on_local_farm`]).
//!
//! Owns: their flags, progress bars and printing. Thin: every call goes to the
//! `octofarm_master` library (`run`, `client`) and [`crate::local_farm`]. Must not
//! touch: the local render path (`commands::render`) or scheduling.

use super::control::{self, Control, PriorityArgs};
use crate::error::CliError;
use crate::image_format::ImageFormat;
use crate::json;
use crate::local_farm::{self, LocalFarm};
use crate::render_opts::RenderOpts;
use crate::scene_upload;
use indicatif::{ProgressBar, ProgressStyle};
use octofarm_master::client::{self, DEFAULT_MASTER};
use octofarm_master::job::{DEFAULT_POLICY, TaskPolicy};
use octofarm_master::scheduler::{DEFAULT_MAX_TASK_LOSSES, SchedulerConfig};
use octofarm_master::{FarmError, MasterConfig};
use octofarm_proto::v1;
use octofarm_shared::RenderSettings;
use std::future::Future;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The farm subcommands (flatten into the top-level `Command` enum).
#[derive(clap::Subcommand, Debug)]
pub enum FarmCommand {
    /// Run a master: serve the farm's gRPC API until ctrl-c / SIGTERM.
    Serve(ServeArgs),
    /// Submit a scene to a master; prints the job id (or waits with --wait).
    Submit(SubmitArgs),
    /// List the master's jobs, oldest first.
    Jobs(JobsArgs),
    /// Follow a job with a progress bar until it ends; prints its summary.
    Watch(JobArgs),
    /// Download a finished job's image.
    Fetch(FetchArgs),
    /// Cancel a job.
    Cancel(JobArgs),
    /// Delete a finished, cancelled or failed job and its stored data from the master.
    Rm(JobArgs),
    /// Set a job's priority (higher first); leased tasks finish, new leases follow it.
    Priority(PriorityArgs),
    /// Pause a job: no new leases; tasks already leased finish.
    Pause(JobArgs),
    /// Resume a paused job.
    Resume(JobArgs),
    /// Queue again the unfinished rows of a failed or cancelled job (finished rows kept).
    Retry(JobArgs),
    /// Submit a job again as a new job (same scene and settings); prints the new id.
    Resubmit(JobArgs),
}

/// Where the master is.
#[derive(clap::Args, Debug, Clone)]
pub struct MasterArg {
    /// The master's URL.
    #[arg(long, env = "OCTOFARM_MASTER", default_value = DEFAULT_MASTER, value_name = "URL")]
    pub master: String,
    /// The clients' token of the master (its --client-token, else its --token), sent as
    /// `authorization: Bearer` on every call. Visible to every user in `ps`: prefer
    /// --token-file.
    #[arg(
        long,
        env = "OCTOFARM_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
    /// Read the token from this file (its first line; surrounding whitespace ignored).
    #[arg(
        long,
        env = "OCTOFARM_TOKEN_FILE",
        value_name = "FILE",
        conflicts_with = "token"
    )]
    pub token_file: Option<PathBuf>,
    /// PEM of the CA that signed the master's TLS certificate (use an https:// --master).
    #[arg(long, env = "OCTOFARM_CA", value_name = "FILE")]
    pub ca: Option<PathBuf>,
}

impl MasterArg {
    /// Connect to the master's client face with this token and CA.
    pub async fn connect(&self) -> Result<client::JobClient, FarmError> {
        let access = octofarm_proto::auth::Access {
            token: token(&self.token, &self.token_file)?,
            ca: self.ca.clone(),
        };
        client::connect_with(&self.master, &access).await
    }
}

/// Arguments of `octofarm serve`.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on (use 0.0.0.0:50051 to accept workers from other hosts).
    #[arg(
        long,
        env = "OCTOFARM_LISTEN",
        default_value = "127.0.0.1:50051",
        value_name = "ADDR"
    )]
    pub listen: SocketAddr,
    /// Where the master keeps its jobs: scenes, finished rows and images (job-<id>.png).
    /// A master started on a directory resumes every job stored there. Default:
    /// $XDG_STATE_HOME/octofarm, else $HOME/.local/state/octofarm; with neither set,
    /// --data-dir is required.
    #[arg(long, env = "OCTOFARM_DATA_DIR", value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
    /// Scanlines per task, for every job that does not say (shorthand for --policy rows:N;
    /// the thesis used one).
    #[arg(long, env = "OCTOFARM_ROWS_PER_TASK", value_name = "N", conflicts_with = "policy", value_parser = clap::value_parser!(u32).range(1..))]
    pub rows_per_task: Option<u32>,
    /// How jobs are cut into tasks when a submit does not say: rows:N (N scanlines a task),
    /// guided:K (guided self-scheduling: remaining rows / (K x workers), shrinking to one
    /// row as the job ends), segments (row pieces when workers outnumber rows),
    /// guided-segments:K. docs/scaling.md measures them.
    #[arg(long, env = "OCTOFARM_POLICY", value_name = "POLICY", default_value_t = DEFAULT_POLICY,
          value_parser = TaskPolicy::parse)]
    pub policy: TaskPolicy,
    /// How workers send pixels back: lz4 (8-bit, LZ4-compressed: 11-17x smaller than
    /// float), rgb8 (8-bit), float (12 bytes a pixel). The PNG is byte-identical for all.
    #[arg(long, env = "OCTOFARM_RESULTS", value_enum, default_value_t = Results::Lz4)]
    pub results: Results,
    /// Seconds without a heartbeat after which a lease expires and its task is requeued.
    #[arg(
        long,
        env = "OCTOFARM_LEASE_TIMEOUT",
        default_value_t = 10.0,
        value_name = "SECS",
        allow_negative_numbers = true
    )]
    pub lease_timeout: f64,
    /// Fail a job when one of its tasks has cost this many distinct worker registrations:
    /// lost while rendering it (silent past --lease-timeout: crashed, killed, cut off) or
    /// failed on it (e.g. refused under --max-memory). The job's error names the rows and
    /// the workers; the queue moves on.
    #[arg(long, env = "OCTOFARM_MAX_TASK_LOSSES", value_name = "K", default_value_t = DEFAULT_MAX_TASK_LOSSES, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_task_losses: u32,
    /// Remove finished, cancelled and failed jobs, with their stored rows and images, this
    /// long after they ended: a number and a unit, s, m, h or d (e.g. 7d, 12h, 90m; a bare
    /// number is seconds). Each removal is logged on stderr. Default: keep them until `rm`.
    #[arg(long, env = "OCTOFARM_KEEP_FINISHED", value_name = "DURATION", value_parser = parse_duration)]
    pub keep_finished: Option<Duration>,
    /// Also serve the web dashboard and Prometheus /metrics over HTTP here
    /// (e.g. 127.0.0.1:8080; 0.0.0.0:8080 for other hosts). With --token the pages want
    /// it too: open http://ADDR/?token=TOKEN once, or send Authorization: Bearer.
    #[arg(long, env = "OCTOFARM_HTTP", value_name = "ADDR")]
    pub http: Option<SocketAddr>,
    /// Token of both roles, workers and clients (`authorization: Bearer`, on every RPC but
    /// health), unless --worker-token or --client-token gives one its own; without any,
    /// anyone who reaches --listen may submit, cancel or work. Visible to every user in
    /// `ps`: prefer --token-file.
    #[arg(
        long,
        env = "OCTOFARM_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
    /// Read --token from this file (its first line; surrounding whitespace ignored).
    #[arg(
        long,
        env = "OCTOFARM_TOKEN_FILE",
        value_name = "FILE",
        conflicts_with = "token"
    )]
    pub token_file: Option<PathBuf>,
    /// TLS certificate chain (PEM) to serve with; needs --tls-key.
    #[arg(
        long,
        env = "OCTOFARM_TLS_CERT",
        value_name = "FILE",
        requires = "tls_key"
    )]
    pub tls_cert: Option<PathBuf>,
    /// TLS private key (PEM) of --tls-cert.
    #[arg(
        long,
        env = "OCTOFARM_TLS_KEY",
        value_name = "FILE",
        requires = "tls_cert"
    )]
    pub tls_key: Option<PathBuf>,
    /// The workers' own token: WorkerService (register, lease, complete...) wants it and
    /// refuses a client's token with PERMISSION_DENIED. Default: --token. Prefer
    /// --worker-token-file.
    #[arg(
        long,
        env = "OCTOFARM_WORKER_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    pub worker_token: Option<String>,
    /// Read --worker-token from this file (its first line).
    #[arg(
        long,
        env = "OCTOFARM_WORKER_TOKEN_FILE",
        value_name = "FILE",
        conflicts_with = "worker_token"
    )]
    pub worker_token_file: Option<PathBuf>,
    /// The clients' own token: JobService (submit, jobs, watch, fetch, cancel, rm) and the
    /// dashboard want it and refuse a worker's token with PERMISSION_DENIED; only clients
    /// may cancel or delete jobs. Default: --token. Prefer --client-token-file.
    #[arg(
        long,
        env = "OCTOFARM_CLIENT_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    pub client_token: Option<String>,
    /// Read --client-token from this file (its first line).
    #[arg(
        long,
        env = "OCTOFARM_CLIENT_TOKEN_FILE",
        value_name = "FILE",
        conflicts_with = "client_token"
    )]
    pub client_token_file: Option<PathBuf>,
    /// More log lines on stderr: -v debug (every lease and hand-in), -vv trace. The
    /// default logs start, restored jobs, joins, submits, expired leases, failed tasks,
    /// finished jobs and refused credentials; RUST_LOG (e.g. octofarm_master=debug)
    /// overrides -v and -q.
    #[arg(short, long, action = clap::ArgAction::Count, conflicts_with = "quiet")]
    pub verbose: u8,
    /// Fewer log lines: -q warnings and errors only, -qq errors only.
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub quiet: u8,
}

/// `serve --results`: the pixel encoding workers are asked for.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Results {
    /// 8-bit RGB, LZ4-compressed.
    Lz4,
    /// 8-bit RGB.
    Rgb8,
    /// 32-bit float RGB.
    Float,
}

impl From<Results> for v1::PixelEncoding {
    fn from(r: Results) -> Self {
        use v1::PixelEncoding as E;
        match r {
            Results::Lz4 => E::Rgb8Lz4,
            Results::Rgb8 => E::Rgb8,
            Results::Float => E::F32,
        }
    }
}

/// Arguments of `octofarm submit`.
#[derive(clap::Args, Debug)]
pub struct SubmitArgs {
    /// The NFF scene file.
    pub scene: PathBuf,
    /// The master to talk to.
    #[command(flatten)]
    pub master: MasterArg,
    /// The render settings of the job.
    #[command(flatten)]
    pub opts: RenderOpts,
    /// Scanlines per task (default: the master's).
    #[arg(long, value_name = "N")]
    pub rows_per_task: Option<u32>,
    /// A name for the job (listings, `jobs --name`); at most 128 bytes.
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,
    /// A label KEY=VALUE (repeatable, at most 16; keys of letters, digits and ._/-, up to
    /// 64 bytes; values up to 128 bytes); `jobs --label KEY=VALUE` selects by it.
    #[arg(long = "label", value_name = "KEY=VALUE", value_parser = parse_label)]
    pub labels: Vec<(String, String)>,
    /// Priority: higher runs first, equal priorities oldest first.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 0,
        allow_negative_numbers = true
    )]
    pub priority: i32,
    /// Print JSON (docs/json.md) instead of text: the queued job; with --wait one object
    /// a line as `watch --json`, then the image written.
    #[arg(long)]
    pub json: bool,
    /// Wait for the job to end, with a progress bar.
    #[arg(long)]
    pub wait: bool,
    /// With --wait: where to write the image (PNG).
    #[arg(short, long, value_name = "OUT.png")]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Arguments of `octofarm jobs`.
#[derive(clap::Args, Debug)]
pub struct JobsArgs {
    /// The master to talk to.
    #[command(flatten)]
    pub master: MasterArg,
    /// Only jobs in this state: queued, running, paused, assembling, finished, cancelled,
    /// failed.
    #[arg(long, value_name = "STATE", value_parser = parse_state)]
    pub state: Option<v1::JobState>,
    /// Only jobs with this label (repeatable: all must match).
    #[arg(long = "label", value_name = "KEY=VALUE", value_parser = parse_label)]
    pub labels: Vec<(String, String)>,
    /// Only jobs with exactly this name.
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,
    /// One JSON object a line (docs/json.md) instead of text.
    #[arg(long)]
    pub json: bool,
}

/// A job on a master (`watch`, `cancel`, `rm`, `pause`, `resume`, `retry`, `resubmit`).
#[derive(clap::Args, Debug)]
pub struct JobArgs {
    /// The job id (as `submit` printed it).
    pub job: u64,
    /// The master to talk to.
    #[command(flatten)]
    pub master: MasterArg,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print JSON (docs/json.md) instead of text (`watch`: one object a line, each
    /// progress message, the last one final).
    #[arg(long)]
    pub json: bool,
}

/// A duration of `--keep-finished`: `N` seconds, or `Ns`, `Nm`, `Nh`, `Nd`.
fn parse_duration(s: &str) -> Result<Duration, String> {
    let (num, unit) = match s.find(|c: char| !c.is_ascii_digit()) {
        Some(i) => s.split_at(i),
        None => (s, "s"),
    };
    let n: u64 = num
        .parse()
        .map_err(|_| format!("{s:?} is not a duration such as 90s, 30m, 12h or 7d"))?;
    let secs = match unit {
        "s" => 1,
        "m" => 60,
        "h" => 3600,
        "d" => 86_400,
        _ => return Err(format!("{s:?}: the unit must be s, m, h or d")),
    };
    n.checked_mul(secs)
        .map(Duration::from_secs)
        .ok_or_else(|| format!("{s:?} is too long"))
}

/// `KEY=VALUE` of `--label`.
fn parse_label(s: &str) -> Result<(String, String), String> {
    match s.split_once('=') {
        Some((k, v)) if !k.is_empty() => Ok((k.to_string(), v.to_string())),
        _ => Err(format!("{s:?} is not KEY=VALUE")),
    }
}

/// A state name of `jobs --state`.
fn parse_state(s: &str) -> Result<v1::JobState, String> {
    let all = [
        v1::JobState::Queued,
        v1::JobState::Running,
        v1::JobState::Paused,
        v1::JobState::Assembling,
        v1::JobState::Finished,
        v1::JobState::Cancelled,
        v1::JobState::Failed,
    ];
    all.into_iter()
        .find(|st| {
            client::state_name(&v1::Job {
                state: (*st).into(),
                ..Default::default()
            }) == s
        })
        .ok_or_else(|| {
            format!(
                "unknown state {s:?} (queued, running, paused, assembling, finished, cancelled, failed)"
            )
        })
}

/// Arguments of `octofarm fetch`.
#[derive(clap::Args, Debug)]
pub struct FetchArgs {
    /// The job id.
    pub job: u64,
    /// Where to write the image (PNG).
    #[arg(short, long, value_name = "OUT.png")]
    pub out: PathBuf,
    /// Wait for the job to finish first (otherwise an unfinished job is an error).
    #[arg(long)]
    pub wait: bool,
    /// The master to talk to.
    #[command(flatten)]
    pub master: MasterArg,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the image written as one JSON object (docs/json.md).
    #[arg(long)]
    pub json: bool,
}

fn block_on<T>(f: impl Future<Output = Result<T, FarmError>>) -> Result<T, FarmError> {
    block_on_with(f, None)
}

/// [`block_on`] on a runtime of `threads` worker threads (`None`: one per core).
fn block_on_with<T>(
    f: impl Future<Output = Result<T, FarmError>>,
    threads: Option<usize>,
) -> Result<T, FarmError> {
    let mut rt = tokio::runtime::Builder::new_multi_thread();
    if let Some(n) = threads {
        rt.worker_threads(n.max(1));
    }
    rt.enable_all()
        .build()
        .map_err(|e| FarmError::Other(format!("tokio runtime: {e}")))?
        .block_on(f)
}

/// Run one farm subcommand. Errors are for `main` to print (exit code 1).
pub fn run(cmd: &FarmCommand) -> Result<(), CliError> {
    check(cmd)?;
    let data_dir = match cmd {
        FarmCommand::Serve(a) => Some(data_dir(a)?),
        _ => None,
    };
    Ok(block_on(async {
        match cmd {
            FarmCommand::Serve(a) => serve(a, data_dir.unwrap_or_default()).await,
            FarmCommand::Submit(a) => submit(a).await,
            FarmCommand::Jobs(a) => jobs(a).await,
            FarmCommand::Watch(a) => watch(a).await,
            FarmCommand::Fetch(a) => fetch(a).await,
            FarmCommand::Cancel(a) => cancel(a).await,
            FarmCommand::Rm(a) => rm(a).await,
            FarmCommand::Priority(a) => control::priority(a).await,
            FarmCommand::Pause(a) => control::control(Control::Pause, a).await,
            FarmCommand::Resume(a) => control::control(Control::Resume, a).await,
            FarmCommand::Retry(a) => control::control(Control::Retry, a).await,
            FarmCommand::Resubmit(a) => control::resubmit(a).await,
        }
    })?)
}

/// Flag combinations clap cannot check, refused before anything is read or sent.
fn check(cmd: &FarmCommand) -> Result<(), CliError> {
    match cmd {
        FarmCommand::Submit(a) => match &a.out {
            Some(out) if !a.wait => Err(CliError::Usage(format!(
                "-o {} needs --wait: without it submit prints the job id and returns at once \
                 (fetch the image later: octofarm fetch JOB -o {})",
                out.display(),
                out.display()
            ))),
            Some(out) => Ok(ImageFormat::require_png(out, "submit")?),
            None => Ok(()),
        },
        FarmCommand::Fetch(a) => Ok(ImageFormat::require_png(&a.out, "fetch")?),
        _ => Ok(()),
    }
}

/// `serve`'s data directory: --data-dir / OCTOFARM_DATA_DIR, else the user's state
/// directory (XDG base directories: $XDG_STATE_HOME, default $HOME/.local/state).
fn data_dir(a: &ServeArgs) -> Result<PathBuf, CliError> {
    if let Some(dir) = &a.data_dir {
        return Ok(dir.clone());
    }
    let env = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    // The spec ignores a relative XDG_STATE_HOME.
    let state = env("XDG_STATE_HOME")
        .filter(|p| p.is_absolute())
        .or_else(|| env("HOME").map(|h| h.join(".local/state")));
    state.map(|s| s.join("octofarm")).ok_or_else(|| {
        CliError::Usage(
            "serve needs --data-dir DIR (or OCTOFARM_DATA_DIR): neither XDG_STATE_HOME nor \
             HOME is set to put the default, $XDG_STATE_HOME/octofarm, in"
                .into(),
        )
    })
}

/// `octofarm render SCENE -o OUT.png [--workers N]`: a master on 127.0.0.1:0 and
/// `farm.workers` in-process workers (0 = one per core) of `farm.threads_per_worker` render
/// threads, over real gRPC; writes the PNG and prints the job summary on stdout.
pub fn render_on_local_farm(
    scene: &Path,
    settings: &RenderSettings,
    farm: LocalFarm,
    out: &Path,
    quiet: bool,
) -> Result<(), FarmError> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let farm = LocalFarm {
        workers: if farm.workers == 0 {
            cores
        } else {
            farm.workers
        },
        ..farm
    };
    // The gRPC side (master, workers' RPCs, this client) gets the cores the render threads
    // leave, at least one thread: a runtime of one thread per core would put its threads
    // beside busy render threads, which then lose time slices and caches to them (a 1-worker
    // farm on 2 cores: the render thread ran 3-4 % slower with a 2-thread runtime).
    let rpc_threads = cores
        .saturating_sub(farm.workers * farm.threads_per_worker)
        .max(1);
    let bar = progress_bar(quiet);
    let (job, png) = block_on_with(
        local_farm::render(&farm, scene, settings, |p| show(&bar, p)),
        Some(rpc_threads),
    )?;
    bar.finish_and_clear();
    write_file(out, &png)?;
    print!("{}", summary(&job, Some((out, png.len()))));
    Ok(())
}

async fn serve(a: &ServeArgs, data_dir: PathBuf) -> Result<(), FarmError> {
    octofarm_proto::log::init(a.verbose, a.quiet);
    let listener = tokio::net::TcpListener::bind(a.listen)
        .await
        .map_err(|source| FarmError::Io {
            path: a.listen.to_string().into(),
            source,
        })?;
    if !(a.lease_timeout.is_finite() && a.lease_timeout > 0.0) {
        return Err(FarmError::InvalidSettings(
            "--lease-timeout must be a positive number of seconds".into(),
        ));
    }
    let http = match a.http {
        Some(addr) => {
            // Bound here, so a busy port fails before the master starts.
            let l = std::net::TcpListener::bind(addr).map_err(|source| FarmError::Io {
                path: addr.to_string().into(),
                source,
            })?;
            Some(octofarm_master::HttpConfig {
                listen: octofarm_master::HttpListen::Bound(std::sync::Arc::new(l)),
                // None: the dashboard wants the clients' token, when there is one.
                token: None,
            })
        }
        None => None,
    };
    let config = MasterConfig {
        http,
        data_dir: Some(data_dir),
        scheduler: SchedulerConfig {
            lease_timeout: Duration::from_secs_f64(a.lease_timeout),
            rows_per_task: a.rows_per_task.unwrap_or(0),
            policy: a.policy,
            max_task_losses: a.max_task_losses,
            ..SchedulerConfig::default()
        },
        results: a.results.into(),
        keep_finished: a.keep_finished,
        token: token(&a.token, &a.token_file)?,
        worker_token: role_token(&a.worker_token, &a.worker_token_file, "--worker-token-file")?,
        client_token: role_token(&a.client_token, &a.client_token_file, "--client-token-file")?,
        tls: match (&a.tls_cert, &a.tls_key) {
            (Some(cert), Some(key)) => Some(octofarm_master::TlsIdentity {
                cert_pem: read_file(cert)?,
                key_pem: read_file(key)?,
            }),
            _ => None,
        },
        ..MasterConfig::default()
    };
    // The master logs its start line (address, data, limits, credentials) itself.
    octofarm_master::run(config, listener, signalled()).await
}

/// The token from `--token` or the first line of `--token-file`.
fn token(flag: &Option<String>, file: &Option<PathBuf>) -> Result<Option<String>, FarmError> {
    octofarm_proto::auth::token_from(flag.as_deref(), file.as_deref())
        .map_err(FarmError::InvalidSettings)
}

/// A role's own token from its flag or the first line of its file flag `file_flag`.
fn role_token(
    flag: &Option<String>,
    file: &Option<PathBuf>,
    file_flag: &str,
) -> Result<Option<String>, FarmError> {
    octofarm_proto::auth::token_from_flags(flag.as_deref(), file.as_deref(), file_flag)
        .map_err(FarmError::InvalidSettings)
}

fn read_file(path: &Path) -> Result<Vec<u8>, FarmError> {
    std::fs::read(path).map_err(|source| FarmError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Resolves on ctrl-c or SIGTERM.
async fn signalled() {
    #[cfg(unix)]
    if let Ok(mut term) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
    {
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
        return;
    }
    let _ = tokio::signal::ctrl_c().await;
}

async fn submit(a: &SubmitArgs) -> Result<(), FarmError> {
    let scene = scene_upload::read(&a.scene)?;
    let size = scene.len();
    let mut client = a.master.connect().await?;
    let name = a.scene.display().to_string();
    let job = client::submit_request(
        &mut client,
        v1::SubmitJobRequest {
            scene,
            scene_name: name,
            settings: Some((&a.opts.to_settings()).into()),
            rows_per_task: a.rows_per_task.unwrap_or(0),
            name: a.name.clone().unwrap_or_default(),
            labels: a.labels.iter().cloned().collect(),
            priority: a.priority,
        },
    )
    .await
    .map_err(|e| scene_upload::explain(e, &a.scene, size))?;
    if !a.wait {
        if a.json {
            json::print(&json::job(&job));
        } else {
            println!("{}", job.job_id);
        }
        return Ok(());
    }
    if !a.json {
        eprintln!("job {}", job.job_id);
    }
    let job = follow(&a.master, &mut client, job.job_id, a.quiet, a.json).await?;
    let written = match &a.out {
        Some(out) if job.state() == v1::JobState::Finished => {
            let png = client::fetch_image(&mut client, job.job_id).await?;
            write_file(out, &png)?;
            Some((out.as_path(), png.len()))
        }
        _ => None,
    };
    match (a.json, written) {
        (true, Some((path, bytes))) => json::print(&json::image(job.job_id, path, bytes)),
        (true, None) => {}
        (false, written) => print!("{}", summary(&job, written)),
    }
    finished(&job)
}

async fn jobs(a: &JobsArgs) -> Result<(), FarmError> {
    let mut client = a.master.connect().await?;
    let list = client::list_all(
        &mut client,
        v1::ListJobsRequest {
            state: a.state.map_or(0, Into::into),
            labels: a.labels.iter().cloned().collect(),
            name: a.name.clone().unwrap_or_default(),
            ..Default::default()
        },
    )
    .await?;
    if list.is_empty() && !a.json {
        eprintln!("no jobs");
    }
    for job in &list {
        if a.json {
            json::print(&json::job(job));
        } else {
            println!("{}", client::format_job_line(job));
        }
    }
    Ok(())
}

async fn watch(a: &JobArgs) -> Result<(), FarmError> {
    let mut client = a.master.connect().await?;
    let job = follow(&a.master, &mut client, a.job, a.quiet, a.json).await?;
    if !a.json {
        print!("{}", summary(&job, None));
    }
    finished(&job)
}

async fn fetch(a: &FetchArgs) -> Result<(), FarmError> {
    let mut client = a.master.connect().await?;
    if a.wait {
        let job = follow(&a.master, &mut client, a.job, a.quiet, false).await?;
        if job.state() != v1::JobState::Finished {
            if a.json {
                json::print(&json::job(&job));
            } else {
                print!("{}", summary(&job, None));
            }
            return finished(&job);
        }
    }
    let png = client::fetch_image(&mut client, a.job).await?;
    write_file(&a.out, &png)?;
    if a.json {
        json::print(&json::image(a.job, &a.out, png.len()));
    } else {
        println!("{}", wrote_line(&a.out, png.len()));
    }
    Ok(())
}

async fn cancel(a: &JobArgs) -> Result<(), FarmError> {
    let mut client = a.master.connect().await?;
    let job = client
        .cancel_job(v1::CancelJobRequest { job_id: a.job })
        .await?
        .into_inner();
    if a.json {
        json::print(&json::job(&job));
    } else {
        println!("job {} {}", job.job_id, client::state_name(&job));
    }
    Ok(())
}

async fn rm(a: &JobArgs) -> Result<(), FarmError> {
    let mut client = a.master.connect().await?;
    client
        .delete_job(v1::DeleteJobRequest { job_id: a.job })
        .await?;
    if a.json {
        json::print(&json::deleted(a.job));
    } else {
        println!("job {} deleted", a.job);
    }
    Ok(())
}

/// Longest a follower keeps trying to reach a master it lost before it gives up.
const RECONNECT_FOR: Duration = Duration::from_secs(300);

/// First wait between reconnection attempts; it doubles up to [`RECONNECT_MAX_WAIT`].
const RECONNECT_FIRST_WAIT: Duration = Duration::from_millis(250);

/// Longest wait between reconnection attempts.
const RECONNECT_MAX_WAIT: Duration = Duration::from_secs(5);

/// Watch a job with a progress bar until it ends (finished or not); with `as_json`, no
/// bar but every progress message's job as a JSON line on stdout. A master that goes
/// away meanwhile (restarted, its connection cut) is reconnected with backoff for up to
/// [`RECONNECT_FOR`], saying so once on stderr; the watch resumes from the job's state
/// then, and `client` is the new connection.
async fn follow(
    master: &MasterArg,
    client: &mut client::JobClient,
    job_id: u64,
    quiet: bool,
    as_json: bool,
) -> Result<v1::Job, FarmError> {
    let bar = progress_bar(quiet || as_json);
    let on_progress = |p: &v1::JobProgress| {
        if as_json {
            if let Some(job) = &p.job {
                json::print(&json::job(job));
            }
        } else {
            show(&bar, p);
        }
    };
    let job = loop {
        let lost = match client::wait(client, job_id, &on_progress).await {
            Ok(job) if job.state().is_final() => break job,
            // The stream ended before the job did: the master is shutting down.
            Ok(_) => "the master closed the watch".to_string(),
            Err(FarmError::Rpc {
                code,
                message,
                transport,
            }) if connection_lost(code, transport) => message,
            Err(e) => return Err(e),
        };
        bar.suspend(|| {
            eprintln!(
                "lost the master at {} ({lost}); reconnecting to follow job {job_id}",
                master.master
            )
        });
        *client = reconnect(master).await?;
    };
    bar.finish_and_clear();
    Ok(job)
}

/// A status the transport made because the connection failed (not one the master sent).
fn connection_lost(code: tonic::Code, transport: bool) -> bool {
    use tonic::Code;
    match code {
        Code::Unavailable | Code::Cancelled => true,
        // h2 and hyper failures arrive as UNKNOWN / INTERNAL with the transport's error as
        // their source; a master's own INTERNAL comes over the wire without one.
        Code::Unknown | Code::Internal => transport,
        _ => false,
    }
}

/// Connect again, waiting longer after each failure, for up to [`RECONNECT_FOR`].
async fn reconnect(master: &MasterArg) -> Result<client::JobClient, FarmError> {
    let give_up = tokio::time::Instant::now() + RECONNECT_FOR;
    let mut wait = RECONNECT_FIRST_WAIT;
    loop {
        tokio::time::sleep(wait).await;
        match master.connect().await {
            Ok(c) => return Ok(c),
            Err(e) if tokio::time::Instant::now() >= give_up => {
                return Err(FarmError::Other(format!(
                    "gave up after {} s without the master: {e}",
                    RECONNECT_FOR.as_secs()
                )));
            }
            Err(_) => wait = (wait * 2).min(RECONNECT_MAX_WAIT),
        }
    }
}

/// A job's summary for this machine: the image line says where the image was written here
/// (`written`: the file and its bytes), or where it stays on the master and how to fetch it.
fn summary(job: &v1::Job, written: Option<(&Path, usize)>) -> String {
    let on_master = job.image_path.clone();
    let mut text = client::format_summary(&v1::Job {
        image_path: String::new(),
        ..job.clone()
    });
    match written {
        Some((path, bytes)) => {
            text.push_str(&wrote_line(path, bytes));
            text.push('\n');
        }
        None if !on_master.is_empty() => text.push_str(&format!(
            "image on the master: {on_master} (download: octofarm fetch {} -o OUT.png)\n",
            job.job_id
        )),
        None => {}
    }
    text
}

fn wrote_line(path: &Path, bytes: usize) -> String {
    format!("wrote {} ({bytes} bytes)", path.display())
}

/// Ok if the job finished; else why not, as an error.
fn finished(job: &v1::Job) -> Result<(), FarmError> {
    if job.state() != v1::JobState::Finished {
        return Err(FarmError::Other(format!(
            "job {} ended {}{}",
            job.job_id,
            client::state_name(job),
            if job.error.is_empty() {
                String::new()
            } else {
                format!(": {}", job.error)
            }
        )));
    }
    Ok(())
}

/// A bar on stderr (hidden when stderr is not a terminal, or with --quiet).
fn progress_bar(quiet: bool) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{bar:40}] {pos}/{len} rows  {msg}  {elapsed} elapsed, ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar
}

fn show(bar: &ProgressBar, p: &v1::JobProgress) {
    let Some(job) = &p.job else { return };
    bar.set_length(u64::from(job.rows_total));
    bar.set_position(u64::from(job.rows_done));
    let rate = job.summary.as_ref().map_or(0.0, |s| s.rows_per_second);
    bar.set_message(format!(
        "{} workers, {rate:.1} rows/s, {}",
        job.active_workers,
        client::state_name(job)
    ));
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), FarmError> {
    octofarm_shared::image_out::write_atomic(path, bytes).map_err(FarmError::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keep_finished_durations_parse_with_units() {
        assert_eq!(parse_duration("90"), Ok(Duration::from_secs(90)));
        assert_eq!(parse_duration("90s"), Ok(Duration::from_secs(90)));
        assert_eq!(parse_duration("30m"), Ok(Duration::from_secs(1800)));
        assert_eq!(parse_duration("12h"), Ok(Duration::from_secs(43_200)));
        assert_eq!(parse_duration("7d"), Ok(Duration::from_secs(604_800)));
        for bad in ["", "d", "7w", "1.5h", "-3s", "99999999999999999999d"] {
            assert!(parse_duration(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn labels_and_states_parse() {
        assert_eq!(parse_label("a=b=c"), Ok(("a".into(), "b=c".into())));
        assert!(parse_label("=b").is_err() && parse_label("ab").is_err());
        assert_eq!(parse_state("paused"), Ok(v1::JobState::Paused));
        assert!(parse_state("done").is_err());
    }
}
