//! The commands of `octofarm`, one file each, and the flag tree that names them.
//!
//! Owns: the top-level [`Cli`] and [`Command`] and dispatching each command to its file.
//! Must not touch: printing errors or exit codes (`main.rs`).

pub mod bench;
pub mod control;
pub mod farm;
pub mod health;
pub mod render;
pub mod report;
pub mod simulate;

use crate::error::CliError;
use clap::{Parser, Subcommand};

/// octofarm: a network render farm for a Whitted-style ray tracer with
/// threaded octrees. Renders NFF scenes (Eric Haines' Standard Procedural
/// Databases) locally or across many machines.
#[derive(Parser, Debug)]
#[command(name = "octofarm", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Every command of `octofarm`.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene to PNG (in-process with --local).
    Render(render::RenderArgs),
    /// Primary-ray benchmark: Mrays/s, hits and checksum, as JSON with --json.
    Bench(bench::BenchArgs),
    /// Error against run time: a reference, a sweep of AA and ray-tree settings, CSV / Markdown / plot.
    Report(report::ReportArgs),
    /// The farm commands: serve, submit, jobs, watch, fetch, cancel, rm, priority, pause,
    /// resume, retry, resubmit.
    #[command(flatten)]
    Farm(farm::FarmCommand),
    /// Simulate the farm over the master's own scheduler: costs, run, sweep, validate.
    Simulate(simulate::SimulateArgs),
    /// Ask a master whether it serves (gRPC health): exit 0 if so, 1 if not (for health checks).
    Health(health::HealthArgs),
}

/// Run one parsed command line.
pub fn run(cli: &Cli) -> Result<(), CliError> {
    match &cli.command {
        Command::Render(a) if a.local => render::run(a),
        Command::Render(a) => render::run_on_farm(a),
        Command::Bench(a) => bench::run(a).map_err(Into::into),
        Command::Report(a) => report::run(a).map_err(Into::into),
        Command::Farm(c) => farm::run(c),
        Command::Health(a) => health::run(a).map_err(Into::into),
        Command::Simulate(a) => simulate::run(a).map_err(Into::into),
    }
}
