//! Wire <-> domain for the master (its half of the conversions; the settings/counters/pixels
//! half is in `octofarm_proto::convert`).
//!
//! Owns: `JobView` -> `v1::Job`, states, assignments -> `v1::Task`, a submit request ->
//! a checked [`Submission`] (the scene parsed, the settings, sizes, name and labels within
//! [`crate::limits`]), and a list request -> a [`JobQuery`] and its page token. Must not touch: scheduling decisions.

use crate::error::FarmError;
use crate::job::{
    JobId, JobMeta, JobQuery, JobState, JobView, PixelFormat, Submission, TaskTiming,
};
use crate::limits;
use crate::pixels::Pixels;
use crate::scheduler::Assignment;
use octofarm_proto::convert::{ResultPixels, counters_to_wire};
use octofarm_proto::{scene_hash, v1};
use octofarm_shared::{RenderSettings, nff};
use std::sync::Arc;
use std::time::Duration;

impl From<JobState> for v1::JobState {
    fn from(s: JobState) -> Self {
        match s {
            JobState::Queued => v1::JobState::Queued,
            JobState::Running => v1::JobState::Running,
            JobState::Assembling => v1::JobState::Assembling,
            JobState::Finished => v1::JobState::Finished,
            JobState::Cancelled => v1::JobState::Cancelled,
            JobState::Failed => v1::JobState::Failed,
            JobState::Paused => v1::JobState::Paused,
        }
    }
}

/// A wire state as a filter: `None` for UNSPECIFIED (any state).
fn state_filter(s: v1::JobState) -> Option<JobState> {
    match s {
        v1::JobState::Unspecified => None,
        v1::JobState::Queued => Some(JobState::Queued),
        v1::JobState::Running => Some(JobState::Running),
        v1::JobState::Assembling => Some(JobState::Assembling),
        v1::JobState::Finished => Some(JobState::Finished),
        v1::JobState::Cancelled => Some(JobState::Cancelled),
        v1::JobState::Failed => Some(JobState::Failed),
        v1::JobState::Paused => Some(JobState::Paused),
    }
}

/// A ListJobs request as a query (page size defaulted and capped, the page token parsed).
pub(crate) fn list_query(req: v1::ListJobsRequest) -> Result<JobQuery, FarmError> {
    let state = v1::JobState::try_from(req.state)
        .map_err(|_| FarmError::InvalidSettings(format!("unknown job state {}", req.state)))?;
    let after: JobId = if req.page_token.is_empty() {
        0
    } else {
        req.page_token.parse().map_err(|_| {
            FarmError::InvalidSettings(format!(
                "page_token {:?} was not issued by this master",
                limits::clip(&req.page_token)
            ))
        })?
    };
    limits::check_labels(&req.labels)?;
    limits::check_job_name(&req.name)?;
    Ok(JobQuery {
        state: state_filter(state),
        name: (!req.name.is_empty()).then_some(req.name),
        labels: req.labels.into_iter().collect(),
        after,
        limit: match req.page_size {
            0 => limits::DEFAULT_PAGE_SIZE,
            n => (n as usize).min(limits::MAX_PAGE_SIZE),
        },
    })
}

/// A duration on the wire: whole microseconds (every `_us` field).
pub(crate) fn us(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

impl From<&TaskTiming> for v1::TaskTiming {
    fn from(t: &TaskTiming) -> Self {
        v1::TaskTiming {
            worker_id: t.worker_id,
            y0: t.y0,
            y1: t.y1,
            x0: t.x0,
            x1: t.x1,
            leased_at_us: us(t.leased_at),
            queue_wait_us: us(t.queue_wait),
            render_us: us(t.render),
            worker_wait_us: us(t.worker_wait),
            transfer_us: us(t.transfer),
        }
    }
}

impl From<&JobView> for v1::Job {
    fn from(v: &JobView) -> Self {
        let workers = v
            .shares
            .iter()
            .map(|s| v1::WorkerShare {
                worker_id: s.worker_id,
                name: s.name.clone(),
                rows: s.rows,
                tasks: s.tasks,
                busy_us: us(s.busy),
                share: f64::from(s.rows) / f64::from(v.height.max(1)),
                pixels: s.pixels,
            })
            .collect();
        v1::Job {
            job_id: v.id,
            scene_name: v.scene_name.clone(),
            scene_hash: v.scene_hash.clone(),
            settings: Some((&v.settings).into()),
            width: v.width,
            height: v.height,
            state: v1::JobState::from(v.state).into(),
            rows_done: v.rows_done,
            rows_total: v.height,
            rows_per_task: v.rows_per_task,
            active_workers: v.active_workers,
            error: v.error.clone().unwrap_or_default(),
            image_path: v
                .image_path
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            summary: Some(v1::JobSummary {
                queued_us: us(v.queued_for),
                wall_us: us(v.wall),
                rows_per_second: v.rows_per_second(),
                workers,
                counters: counters_to_wire(&v.counters),
                t1_estimate_us: us(v.t1_estimate()),
                effective_utilisation: v.effective_utilisation().unwrap_or(0.0),
                late_results: v.late_results,
                expired_leases: v.expired_leases,
                failed_tasks: v.failed_tasks,
                tasks: v.timings.iter().map(Into::into).collect(),
                lost_workers: v
                    .lost_workers
                    .iter()
                    .map(|(name, n)| v1::LostWorkers {
                        name: name.clone(),
                        registrations: *n,
                    })
                    .collect(),
            }),
            policy: v.policy.to_string(),
            name: v.meta.name.clone(),
            labels: v
                .meta
                .labels
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
            priority: v.meta.priority,
            submitted_unix_us: v.submitted_unix_us,
            started_unix_us: v.started_unix_us.unwrap_or(0),
            finished_unix_us: v.finished_unix_us.unwrap_or(0),
        }
    }
}

impl From<ResultPixels> for Pixels {
    fn from(p: ResultPixels) -> Self {
        match p {
            ResultPixels::Rgb8(b) => Pixels::Rgb8(b),
            ResultPixels::F32(p) => Pixels::F32(p),
        }
    }
}

/// A leased task on the wire. Its pixels are asked for in `results` (`serve --results`),
/// or as floats when its job keeps floats.
pub fn task_to_wire(
    a: &Assignment,
    lease_timeout: Duration,
    results: v1::PixelEncoding,
) -> v1::Task {
    let results = match a.output {
        PixelFormat::Rgb8 => results,
        PixelFormat::F32 => v1::PixelEncoding::F32,
    };
    v1::Task {
        lease_id: a.lease_id,
        job_id: a.job_id,
        scene_hash: a.scene_hash.clone(),
        scene_name: a.scene_name.clone(),
        settings: Some((&a.settings).into()),
        width: a.width,
        height: a.height,
        y0: a.y0,
        y1: a.y1,
        lease_timeout_us: us(lease_timeout),
        x0: a.x0,
        x1: a.x1,
        result_encoding: results as i32,
    }
}

/// The parsed, checked form of a submit.
pub(crate) fn check_submit(req: v1::SubmitJobRequest, max: usize) -> Result<Submission, FarmError> {
    if req.scene.is_empty() {
        return Err(FarmError::InvalidSettings("the scene is empty".into()));
    }
    if req.scene.len() > max {
        return Err(FarmError::SceneTooLarge {
            size: req.scene.len(),
            limit: max,
        });
    }
    limits::check_name("scene name", &req.scene_name)?;
    limits::check_job_name(&req.name)?;
    limits::check_labels(&req.labels)?;
    let meta = JobMeta {
        name: req.name,
        labels: req.labels.into_iter().collect(),
        priority: req.priority,
    };
    let name = if req.scene_name.is_empty() {
        "scene.nff".to_string()
    } else {
        req.scene_name
    };
    let scene =
        nff::parse_bytes(&req.scene, &name).map_err(|e| FarmError::InvalidScene(e.to_string()))?;
    let mut settings = RenderSettings::try_from(&req.settings.unwrap_or_default())?;
    settings
        .validate()
        .map_err(|e| FarmError::InvalidSettings(e.to_string()))?;
    let (width, height) = settings.output_size(scene.view.resolution);
    limits::check_image_size(width, height)?;
    settings.width = Some(width);
    settings.height = Some(height);
    Ok(Submission {
        scene_hash: scene_hash(&req.scene),
        scene: Arc::new(req.scene),
        scene_name: name,
        settings,
        width,
        height,
        rows_per_task: (req.rows_per_task > 0).then_some(req.rows_per_task),
        // No submit asks for a float output yet: the PNG is the output.
        output: PixelFormat::Rgb8,
        meta,
    })
}
