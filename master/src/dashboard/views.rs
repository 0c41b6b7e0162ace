//! The JSON the dashboard pages read: scheduler snapshots flattened for display.
//!
//! Owns: the field names the script (`assets/dashboard/app.js`) relies on, and the
//! row-to-RGB8 conversion of the live preview (the PNG's own quantisation, so the finished
//! preview equals the image). Must not touch: the scheduler's state (it only reads views).

use crate::job::{JobState, JobView, WorkerView};
use crate::pixels::Pixels;
use crate::scheduler::poison::{CRASH_LOOP_LOSSES, CRASH_LOOP_WINDOW};
use base64::Engine as _;
use serde_json::{Value, json};
use std::time::Duration;

fn ms(d: Duration) -> u64 {
    d.as_millis() as u64
}

/// One job for the list and the job page.
pub fn job(j: &JobView) -> Value {
    let rate = j.rows_per_second();
    let left = j.height.saturating_sub(j.rows_done);
    let eta_s = (j.state == JobState::Running && rate > 0.0).then(|| f64::from(left) / rate);
    let rays: u64 = j.counters.rays();
    json!({
        "id": j.id,
        "scene": j.scene_name,
        "width": j.width,
        "height": j.height,
        "state": j.state.name(),
        "final": j.state.is_final(),
        "rows_done": j.rows_done,
        "rows_total": j.height,
        "active_workers": j.active_workers,
        "error": j.error,
        "age_ms": ms(j.queued_for),
        "wall_ms": ms(j.wall),
        "rows_per_second": rate,
        "eta_s": eta_s,
        "rays": rays,
        "effective_utilisation": j.effective_utilisation(),
        "expired_leases": j.expired_leases,
        "lost_workers": j.lost_workers.iter().map(|(name, n)| json!({"name": name, "registrations": n})).collect::<Vec<_>>(),
        "image": (j.state == JobState::Finished).then(|| format!("/jobs/{}/image.png", j.id)),
        "workers": j.shares.iter().map(|s| json!({
            "id": s.worker_id,
            "name": s.name,
            "rows": s.rows,
            "tasks": s.tasks,
            "busy_ms": ms(s.busy),
        })).collect::<Vec<_>>(),
    })
}

/// Every job, newest first.
pub fn jobs(jobs: &[JobView]) -> Value {
    Value::Array(jobs.iter().rev().map(job).collect())
}

/// A worker's state word: rendering (holds a lease), idle (live, no lease), lost.
fn worker_state(w: &WorkerView) -> &'static str {
    match (w.live, w.leases.is_empty()) {
        (true, false) => "rendering",
        (true, true) => "idle",
        (false, _) => "lost",
    }
}

/// The farm page: every worker, with its busy share since it registered, and the names
/// that lost registrations lately (`lost`, `(name, how many)` in the crash-loop window;
/// [`CRASH_LOOP_LOSSES`] or more is flagged as crash-looping).
pub fn farm(workers: &[WorkerView], lost: &[(String, u32)], lease_timeout: Duration) -> Value {
    let list: Vec<Value> = workers
        .iter()
        .map(|w| {
            let up = w.registered_for.as_secs_f64();
            let busy = if up > 0.0 {
                (w.busy.as_secs_f64() / up).clamp(0.0, 1.0)
            } else {
                0.0
            };
            json!({
                "id": w.id,
                "name": w.name,
                "pid": w.pid,
                "threads": w.threads,
                "state": worker_state(w),
                "tasks": w.leases.iter().map(|(job, y0, y1)| json!({"job": job, "y0": y0, "y1": y1})).collect::<Vec<_>>(),
                "rows": w.rows,
                "busy_ms": ms(w.busy),
                "busy_share": busy,
                "up_ms": ms(w.registered_for),
                "last_seen_ms": ms(w.last_seen_ago),
            })
        })
        .collect();
    json!({
        "lease_timeout_ms": ms(lease_timeout),
        "workers": list,
        "lost_window_ms": ms(CRASH_LOOP_WINDOW),
        "lost": lost.iter().map(|(name, n)| json!({
            "name": name,
            "registrations": n,
            "crash_looping": *n >= CRASH_LOOP_LOSSES,
        })).collect::<Vec<_>>(),
    })
}

/// Rows `y0..y1` of an image as base64 RGB8, the bytes the PNG holds.
pub fn rows_rgb8(y0: u32, y1: u32, pixels: &Pixels) -> Value {
    let rgb = pixels.rgb8();
    json!({
        "y0": y0,
        "y1": y1,
        "rgb": base64::engine::general_purpose::STANDARD.encode(rgb),
    })
}
