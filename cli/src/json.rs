//! `--json` output of the farm commands: one JSON object a line, its schema documented in
//! `docs/json.md` (keep the two in step).
//!
//! Owns: the field names and shapes of those objects (`"kind": "job"` for a job as
//! `jobs`, `submit`, `watch` and the control commands print it; `"kind": "image"` for an
//! image `fetch` or `submit --wait -o` wrote; `"kind": "deleted"` for `rm`). Must not
//! touch: the wire (it reads `v1` messages only) or printing of the text forms.

use octofarm_master::client::state_name;
use octofarm_proto::v1;
use serde_json::{Value, json};
use std::path::Path;

/// A microsecond instant, `null` for 0 (not yet).
fn instant(us: u64) -> Value {
    if us == 0 { Value::Null } else { json!(us) }
}

/// A text field, `null` when empty.
fn text(s: &str) -> Value {
    if s.is_empty() { Value::Null } else { json!(s) }
}

/// A job as one JSON object.
pub fn job(j: &v1::Job) -> Value {
    let s = j.summary.clone().unwrap_or_default();
    let labels: serde_json::Map<String, Value> = j
        .labels
        .iter()
        .map(|(k, v)| (k.clone(), json!(v)))
        .collect();
    let counters: serde_json::Map<String, Value> = s
        .counters
        .iter()
        .map(|c| (c.name.clone(), json!(c.value)))
        .collect();
    json!({
        "kind": "job",
        "job_id": j.job_id,
        "name": text(&j.name),
        "labels": labels,
        "priority": j.priority,
        "state": state_name(j),
        "scene_name": j.scene_name,
        "scene_hash": j.scene_hash,
        "width": j.width,
        "height": j.height,
        "rows_done": j.rows_done,
        "rows_total": j.rows_total,
        "active_workers": j.active_workers,
        "policy": j.policy,
        "error": text(&j.error),
        "image_path": text(&j.image_path),
        "submitted_unix_us": instant(j.submitted_unix_us),
        "started_unix_us": instant(j.started_unix_us),
        "finished_unix_us": instant(j.finished_unix_us),
        "summary": {
            "queued_us": s.queued_us,
            "wall_us": s.wall_us,
            "rows_per_second": s.rows_per_second,
            "t1_estimate_us": s.t1_estimate_us,
            "effective_utilisation": s.effective_utilisation,
            "late_results": s.late_results,
            "expired_leases": s.expired_leases,
            "failed_tasks": s.failed_tasks,
            "workers": s.workers.iter().map(|w| json!({
                "worker_id": w.worker_id,
                "name": w.name,
                "rows": w.rows,
                "tasks": w.tasks,
                "pixels": w.pixels,
                "busy_us": w.busy_us,
                "share": w.share,
            })).collect::<Vec<_>>(),
            "counters": counters,
        },
    })
}

/// An image written on this machine.
pub fn image(job_id: u64, path: &Path, bytes: usize) -> Value {
    json!({
        "kind": "image",
        "job_id": job_id,
        "path": path.display().to_string(),
        "bytes": bytes,
    })
}

/// A job deleted (`rm`).
pub fn deleted(job_id: u64) -> Value {
    json!({ "kind": "deleted", "job_id": job_id })
}

/// Print one object as a line on stdout.
pub fn print(v: &Value) {
    println!("{v}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_has_every_documented_field_and_nulls_for_unset_ones() {
        let mut j = v1::Job {
            job_id: 7,
            name: "shot".into(),
            priority: -2,
            submitted_unix_us: 5,
            state: v1::JobState::Paused.into(),
            ..Default::default()
        };
        j.labels.insert("team".into(), "a".into());
        let v = job(&j);
        assert_eq!(v["kind"], "job");
        assert_eq!(v["job_id"], 7);
        assert_eq!(v["state"], "paused");
        assert_eq!(v["labels"]["team"], "a");
        assert_eq!(v["priority"], -2);
        assert_eq!(v["submitted_unix_us"], 5);
        assert!(v["started_unix_us"].is_null() && v["error"].is_null());
        assert!(v["summary"]["workers"].as_array().unwrap().is_empty());
        // One line each.
        assert!(!v.to_string().contains('\n'));
    }
}
