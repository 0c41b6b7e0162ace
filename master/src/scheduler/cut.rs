//! Cutting a job into tasks by its [`TaskPolicy`], and putting a task back in the queue.
//!
//! Owns: the size of the next task (whole rows or a row segment) under each policy. Must not
//! touch: leases or workers (the scheduler decides who gets the task).

use super::{Job, Task, TaskState};
use crate::job::{JobState, LeaseId, MIN_SEGMENT_PIXELS, TaskPolicy};
use std::time::Duration;

/// Put a task back at the front of its job's queue, unless it is done or held by another
/// lease, or the job no longer runs (a paused job keeps it queued for its resume).
pub(super) fn requeue(job: &mut Job, task_ix: usize, lease_id: LeaseId, now: Duration) {
    let task = &mut job.tasks[task_ix];
    if task.state == TaskState::Leased(lease_id) {
        task.state = TaskState::Pending;
        task.ready_at = now;
        if matches!(
            job.state,
            JobState::Queued | JobState::Running | JobState::Paused
        ) {
            job.pending.push_front(task_ix);
        }
    }
}

/// Cut the next task from the part of `job` not yet handed out, by its policy, with
/// `workers` live workers; returns its index, or `None` when everything is cut.
pub(super) fn cut(job: &mut Job, workers: u32) -> Option<usize> {
    let (w, h) = (job.sub.width, job.sub.height);
    if job.cut_y >= h {
        return None;
    }
    let rows_left = h - job.cut_y;
    // Whole rows (`Ok(n)`) or a segment of `Err(px)` pixels of the current row.
    let size: Result<u32, u32> = if job.cut_x > 0 {
        // Finish the row in progress, in pieces as the policy would cut them now.
        Err(match job.policy {
            TaskPolicy::GuidedSegments { k } => guided_pixels(job, k, workers),
            _ => segment_width(w, h, workers),
        })
    } else {
        match job.policy {
            TaskPolicy::Rows(n) => Ok(n.max(1)),
            TaskPolicy::Guided { k } => Ok(rows_left.div_ceil(k.max(1) * workers).max(1)),
            TaskPolicy::Segments => match segment_width(w, h, workers) {
                px if px >= w => Ok(1),
                px => Err(px),
            },
            TaskPolicy::GuidedSegments { k } => match guided_pixels(job, k, workers) {
                px if px >= w => Ok(px / w),
                px => Err(px),
            },
        }
    };
    let (y0, y1, x0, x1) = match size {
        Ok(n) => (job.cut_y, (job.cut_y + n).min(h), 0, w),
        Err(px) => {
            let x1 = (job.cut_x + px.max(1)).min(w);
            (job.cut_y, job.cut_y + 1, job.cut_x, x1)
        }
    };
    if x1 == w {
        (job.cut_y, job.cut_x) = (y1, 0);
    } else {
        job.cut_x = x1;
    }
    job.tasks.push(Task {
        y0,
        y1,
        x0,
        x1,
        state: TaskState::Pending,
        failures: 0,
        ready_at: job.submitted_at,
        blame: Default::default(),
    });
    Some(job.tasks.len() - 1)
}

/// `Segments`: a whole row while rows >= workers, else `ceil(W / H)` pieces of a row.
pub(super) fn segment_width(w: u32, h: u32, workers: u32) -> u32 {
    if workers <= h {
        w
    } else {
        w.div_ceil(workers.div_ceil(h).min(w))
    }
}

/// `GuidedSegments`: `ceil(remaining pixels / (k * W))`, at least [`MIN_SEGMENT_PIXELS`].
pub(super) fn guided_pixels(job: &Job, k: u32, workers: u32) -> u32 {
    let (w, h) = (u64::from(job.sub.width), u64::from(job.sub.height));
    let left = (h - u64::from(job.cut_y)) * w - u64::from(job.cut_x);
    let chunk = left.div_ceil(u64::from(k.max(1)) * u64::from(workers));
    chunk.clamp(u64::from(MIN_SEGMENT_PIXELS), u64::from(u32::MAX)) as u32
}
