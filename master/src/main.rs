//! The `octofarm` command: render locally or on a farm, serve as a master,
//! submit and watch jobs, benchmark. Thin: parses flags, calls libraries,
//! maps errors to exit code 1.

mod cmd_bench;
mod cmd_farm;
mod cmd_health;
mod cmd_local;
mod cmd_report;
mod cmd_simulate;
mod render_opts;
mod stats;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// octofarm: a network render farm for a Whitted-style ray tracer with
/// threaded octrees. Renders NFF scenes (Eric Haines' Standard Procedural
/// Databases) locally or across many machines.
#[derive(Parser, Debug)]
#[command(name = "octofarm", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene to PNG (in-process with --local).
    Render(cmd_local::RenderArgs),
    /// Primary-ray benchmark: Mrays/s, hits and checksum, as JSON with --json.
    Bench(cmd_bench::BenchArgs),
    /// Error against run time: a reference, a sweep of AA and ray-tree settings, CSV / Markdown / plot.
    Report(cmd_report::ReportArgs),
    #[command(flatten)]
    Farm(cmd_farm::FarmCommand),
    /// Simulate the farm over the master's own scheduler: costs, run, sweep, validate.
    Simulate(cmd_simulate::SimulateArgs),
    /// Ask a master whether it serves (gRPC health): exit 0 if so, 1 if not (for health checks).
    Health(cmd_health::HealthArgs),
}

/// `octofarm render` without `--local`: a master and local workers over
/// real gRPC on loopback (the one-command farm).
fn render_on_farm(a: &cmd_local::RenderArgs) -> Result<(), Box<dyn std::error::Error>> {
    for (set, flag) in [
        (a.threads.is_some(), "--threads"),
        (a.pfm_out.is_some(), "--pfm-out"),
        (a.depth_out.is_some(), "--depth-out"),
        (a.stats_json.is_some(), "--stats-json"),
    ] {
        if set {
            return Err(format!("{flag} needs --local (a farm render takes --workers N; its summary has the counters)").into());
        }
    }
    let settings = a.opts.to_settings();
    settings.validate()?;
    let farm = octofarm_master::farm_local::LocalFarm {
        workers: a.workers.unwrap_or(0),
        threads_per_worker: 1,
        rows_per_task: a.rows_per_task.unwrap_or(0),
        run_rows: a.run_rows,
    };
    cmd_farm::render_on_local_farm(&a.scene, &settings, farm, &a.out, a.quiet)?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: Result<(), Box<dyn std::error::Error>> = match &cli.command {
        Command::Render(a) if a.local => cmd_local::run(a).map_err(Into::into),
        Command::Render(a) => render_on_farm(a),
        Command::Bench(a) => cmd_bench::run(a).map_err(Into::into),
        Command::Report(a) => cmd_report::run(a).map_err(Into::into),
        Command::Farm(c) => cmd_farm::run(c).map_err(Into::into),
        Command::Health(a) => cmd_health::run(a).map_err(Into::into),
        Command::Simulate(a) => cmd_simulate::run(a).map_err(Into::into),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
