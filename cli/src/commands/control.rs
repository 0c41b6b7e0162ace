//! The job controls of `octofarm`: `priority JOB N`, `pause JOB`, `resume JOB`,
//! `retry JOB`, `resubmit JOB`.
//!
//! Owns: their flags and one-line answers (`job 3 paused`, or the job as JSON with
//! `--json`). Thin: one RPC each. Must not touch: the other farm commands (`farm.rs`) or
//! anything the master decides (what a state allows is the master's answer).

use super::farm::{JobArgs, MasterArg};
use crate::json;
use octofarm_master::FarmError;
use octofarm_master::client::state_name;
use octofarm_proto::v1;

/// Arguments of `octofarm priority`.
#[derive(clap::Args, Debug)]
pub struct PriorityArgs {
    /// The job id.
    pub job: u64,
    /// Its new priority: higher runs first, equal ones oldest first (default of a
    /// submit: 0). Tasks already leased finish; only new leases follow the new order.
    #[arg(allow_negative_numbers = true)]
    pub priority: i32,
    /// The master to talk to.
    #[command(flatten)]
    pub master: MasterArg,
    /// Print the job as one JSON object (docs/json.md).
    #[arg(long)]
    pub json: bool,
}

/// The job control that [`control`] runs.
#[derive(Debug, Clone, Copy)]
pub enum Control {
    /// `pause JOB`.
    Pause,
    /// `resume JOB`.
    Resume,
    /// `retry JOB`.
    Retry,
}

fn answer(job: &v1::Job, as_json: bool) {
    if as_json {
        json::print(&json::job(job));
    } else {
        println!("job {} {}", job.job_id, state_name(job));
    }
}

/// `priority JOB N`.
pub async fn priority(a: &PriorityArgs) -> Result<(), FarmError> {
    let mut client = a.master.connect().await?;
    let job = client
        .set_job_priority(v1::SetJobPriorityRequest {
            job_id: a.job,
            priority: a.priority,
        })
        .await?
        .into_inner();
    if a.json {
        json::print(&json::job(&job));
    } else {
        println!(
            "job {} {}, priority {}",
            job.job_id,
            state_name(&job),
            job.priority
        );
    }
    Ok(())
}

/// `pause JOB`, `resume JOB`, `retry JOB`: prints the job's state after it.
pub async fn control(what: Control, a: &JobArgs) -> Result<(), FarmError> {
    let mut client = a.master.connect().await?;
    let job_id = a.job;
    let job = match what {
        Control::Pause => client.pause_job(v1::PauseJobRequest { job_id }).await,
        Control::Resume => client.resume_job(v1::ResumeJobRequest { job_id }).await,
        Control::Retry => client.retry_job(v1::RetryJobRequest { job_id }).await,
    }?
    .into_inner();
    answer(&job, a.json);
    Ok(())
}

/// `resubmit JOB`: prints the new job's id (or the new job as JSON).
pub async fn resubmit(a: &JobArgs) -> Result<(), FarmError> {
    let mut client = a.master.connect().await?;
    let resp = client
        .resubmit_job(v1::ResubmitJobRequest { job_id: a.job })
        .await?
        .into_inner();
    match resp.job {
        Some(job) if a.json => json::print(&json::job(&job)),
        _ => println!("{}", resp.job_id),
    }
    Ok(())
}
