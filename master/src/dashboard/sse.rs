//! Server-sent event streams for the dashboard: pushed, not polled.
//!
//! Owns: following the farm's change events ([`Farm`]'s broadcast, the same one WatchJob
//! follows) and turning them into at most a few messages a second per page. Must not touch:
//! the scheduler's state (snapshots only) or the event bus itself.
//!
//! | stream | events |
//! |---|---|
//! | `/events/jobs/{id}` | `progress`: `{job, rows: [{y0, y1, rgb}]}`, the first with every finished row, then the rows finished since; ends after the message showing a final state |
//! | `/events/jobs` | `jobs`: the job list, on every change (at most every [`LIST_INTERVAL`]) |
//! | `/events/farm` | `farm`: every worker, every [`FARM_INTERVAL`] |
//!
//! Every stream ends when the master shuts down. A browser that reconnects gets a full
//! snapshot again, so a dropped connection loses nothing.

use super::{App, error, views};
use crate::farm::{Event as FarmEvent, Farm};
use crate::job::JobId;
use axum::extract::{Path, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, mpsc};
use tokio_stream::wrappers::ReceiverStream;

/// Shortest gap between two `progress` messages of one job page (rows in between merge):
/// ten frames a second is smooth enough for a preview and cheap for the master.
pub const PREVIEW_INTERVAL: Duration = Duration::from_millis(100);

/// Shortest gap between two `jobs` messages.
pub const LIST_INTERVAL: Duration = Duration::from_millis(500);

/// Period of the `farm` messages (the workers' "last seen" moves on by itself).
pub const FARM_INTERVAL: Duration = Duration::from_secs(1);

type Tx = mpsc::Sender<Result<Event, Infallible>>;

/// An SSE response fed by a task writing into `tx`.
fn stream(run: impl FnOnce(Tx) -> tokio::task::JoinHandle<()>) -> Response {
    let (tx, rx) = mpsc::channel(8);
    run(tx);
    Sse::new(ReceiverStream::new(rx))
        .keep_alive(KeepAlive::default())
        .into_response()
}

fn event(name: &str, data: &Value) -> Result<Event, Infallible> {
    Ok(Event::default().event(name).data(data.to_string()))
}

/// Wait for the next event (any job), or `None` when the farm stops. `Some(None)` = missed
/// events (lagged): re-read everything.
async fn next_event(
    farm: &Farm,
    events: &mut broadcast::Receiver<FarmEvent>,
) -> Option<Option<FarmEvent>> {
    let mut stop = farm.shutdown.clone();
    if *stop.borrow() {
        return None;
    }
    tokio::select! {
        ev = events.recv() => match ev {
            Ok(e) => Some(Some(e)),
            Err(broadcast::error::RecvError::Lagged(_)) => Some(None),
            Err(broadcast::error::RecvError::Closed) => None,
        },
        _ = stop.wait_for(|s| *s) => None,
    }
}

/// The job page's message: the job and the pixels of `runs` (sorted, merged).
fn progress(farm: &Farm, id: JobId, runs: Option<&[(u32, u32)]>) -> Option<(Value, bool)> {
    let s = farm.sched();
    let view = s.job(id).ok()?;
    let rows: Vec<Value> = match runs {
        None => s
            .finished_rows(id)
            .into_iter()
            .map(|(y0, y1, px)| views::rows_rgb8(y0, y1, &px))
            .collect(),
        Some(runs) => {
            let mut sorted = runs.to_vec();
            sorted.sort_unstable();
            let mut merged: Vec<(u32, u32)> = Vec::new();
            for (y0, y1) in sorted.into_iter().filter(|(a, b)| a < b) {
                match merged.last_mut() {
                    Some(last) if last.1 >= y0 => last.1 = last.1.max(y1),
                    _ => merged.push((y0, y1)),
                }
            }
            merged
                .into_iter()
                .map(|(y0, y1)| views::rows_rgb8(y0, y1, &s.rows(id, y0, y1)))
                .collect()
        }
    };
    let done = view.state.is_final();
    Some((json!({ "job": views::job(&view), "rows": rows }), done))
}

/// `/events/jobs/{id}`.
pub(super) async fn job(State(app): State<App>, Path(id): Path<JobId>) -> Response {
    if let Err(e) = app.farm.sched().job(id) {
        return error(e);
    }
    let farm = app.farm.clone();
    stream(move |tx| {
        tokio::spawn(async move {
            // Subscribe before the snapshot so no change falls between them.
            let mut events = farm.events.subscribe();
            let Some((first, mut done)) = progress(&farm, id, None) else {
                return;
            };
            if tx.send(event("progress", &first)).await.is_err() {
                return;
            }
            while !done {
                let mut runs = Vec::new();
                let mut resync = false;
                // Wait for a change to this job, then gather what else comes in the interval.
                loop {
                    match next_event(&farm, &mut events).await {
                        None => return,
                        Some(None) => resync = true,
                        Some(Some(e)) if e.job == id => runs.extend(e.rows),
                        Some(Some(_)) => continue,
                    }
                    break;
                }
                tokio::time::sleep(PREVIEW_INTERVAL).await;
                loop {
                    match events.try_recv() {
                        Ok(e) if e.job == id => runs.extend(e.rows),
                        Ok(_) => {}
                        Err(broadcast::error::TryRecvError::Lagged(_)) => resync = true,
                        Err(_) => break,
                    }
                }
                let Some((msg, d)) = progress(&farm, id, (!resync).then_some(&runs[..])) else {
                    return;
                };
                done = d;
                if tx.send(event("progress", &msg)).await.is_err() {
                    return;
                }
            }
        })
    })
}

/// `/events/jobs`.
pub(super) async fn jobs(State(app): State<App>) -> Response {
    let farm: Arc<Farm> = app.farm.clone();
    stream(move |tx| {
        tokio::spawn(async move {
            let mut events = farm.events.subscribe();
            loop {
                let list = views::jobs(&farm.sched().jobs());
                if tx.send(event("jobs", &list)).await.is_err() {
                    return;
                }
                if next_event(&farm, &mut events).await.is_none() {
                    return;
                }
                tokio::time::sleep(LIST_INTERVAL).await;
                while let Ok(_) | Err(broadcast::error::TryRecvError::Lagged(_)) = events.try_recv()
                {
                }
            }
        })
    })
}

/// `/events/farm`.
pub(super) async fn farm(State(app): State<App>) -> Response {
    let farm: Arc<Farm> = app.farm.clone();
    stream(move |tx| {
        tokio::spawn(async move {
            let mut stop = farm.shutdown.clone();
            let mut tick = tokio::time::interval(FARM_INTERVAL);
            loop {
                tokio::select! {
                    _ = tick.tick() => {}
                    _ = stop.wait_for(|s| *s) => return,
                }
                let msg = {
                    let s = farm.sched();
                    views::farm(
                        &s.workers(),
                        &s.lost_registrations(),
                        s.config().lease_timeout,
                    )
                };
                if tx.send(event("farm", &msg)).await.is_err() {
                    return;
                }
            }
        })
    })
}
