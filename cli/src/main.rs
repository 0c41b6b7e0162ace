//! The `octofarm` command: render locally or on a farm, serve as a master,
//! submit and watch jobs, benchmark, simulate. Thin: parses flags, calls
//! [`octofarm_cli::run`], prints an error's causes once and exits 1.

use clap::Parser;
use octofarm_cli::Cli;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match octofarm_cli::run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", octofarm_cli::error::chain(&e));
            ExitCode::FAILURE
        }
    }
}
