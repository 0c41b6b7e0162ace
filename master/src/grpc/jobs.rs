//! `JobService`: the client face of the master. Converts and delegates to the farm;
//! follows the farm's change events for WatchJob streams.
//!
//! Owns: the JobService RPCs, WatchJob's coalescing (at most one message per
//! [`WATCH_INTERVAL`]), progress snapshots as wire messages. Must not touch: the scheduler
//! or the store except through [`Farm`].

use super::convert::{check_submit, list_query};
use super::{BoxStream, chunked};
use crate::error::FarmError;
use crate::farm::{Event, Farm};
use crate::job::JobId;
use octofarm_proto::v1;
use octofarm_proto::v1::job_service_server::JobService;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, mpsc};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

/// Shortest gap between two messages of one WatchJob stream (changes in between are merged).
pub const WATCH_INTERVAL: Duration = Duration::from_millis(50);

/// The client face.
pub(crate) struct Jobs(pub(crate) Arc<Farm>);

#[tonic::async_trait]
impl JobService for Jobs {
    async fn submit_job(
        &self,
        req: Request<v1::SubmitJobRequest>,
    ) -> Result<Response<v1::SubmitJobResponse>, Status> {
        if self.0.shutting_down() {
            return Err(FarmError::ShuttingDown.into());
        }
        let max = self.0.config.max_scene_bytes;
        let req = req.into_inner();
        let sub = tokio::task::spawn_blocking(move || check_submit(req, max))
            .await
            .map_err(|e| Status::internal(e.to_string()))??;
        let (id, view) = self.0.submit(sub)?;
        Ok(Response::new(v1::SubmitJobResponse {
            job_id: id,
            job: Some((&view).into()),
        }))
    }

    async fn get_job(&self, req: Request<v1::GetJobRequest>) -> Result<Response<v1::Job>, Status> {
        let view = self.0.sched().job(req.into_inner().job_id)?;
        Ok(Response::new((&view).into()))
    }

    async fn list_jobs(
        &self,
        req: Request<v1::ListJobsRequest>,
    ) -> Result<Response<v1::ListJobsResponse>, Status> {
        let query = list_query(req.into_inner())?;
        let (page, more) = self.0.sched().list(&query);
        let next_page_token = match (more, page.last()) {
            (true, Some(last)) => last.id.to_string(),
            _ => String::new(),
        };
        Ok(Response::new(v1::ListJobsResponse {
            jobs: page.iter().map(Into::into).collect(),
            next_page_token,
        }))
    }

    async fn set_job_priority(
        &self,
        req: Request<v1::SetJobPriorityRequest>,
    ) -> Result<Response<v1::Job>, Status> {
        let v1::SetJobPriorityRequest { job_id, priority } = req.into_inner();
        let view = self.0.set_priority(job_id, priority).await?;
        Ok(Response::new((&view).into()))
    }

    async fn pause_job(
        &self,
        req: Request<v1::PauseJobRequest>,
    ) -> Result<Response<v1::Job>, Status> {
        let view = self.0.pause(req.into_inner().job_id).await?;
        Ok(Response::new((&view).into()))
    }

    async fn resume_job(
        &self,
        req: Request<v1::ResumeJobRequest>,
    ) -> Result<Response<v1::Job>, Status> {
        let view = self.0.resume(req.into_inner().job_id).await?;
        Ok(Response::new((&view).into()))
    }

    async fn retry_job(
        &self,
        req: Request<v1::RetryJobRequest>,
    ) -> Result<Response<v1::Job>, Status> {
        let view = self.0.retry(req.into_inner().job_id).await?;
        Ok(Response::new((&view).into()))
    }

    async fn resubmit_job(
        &self,
        req: Request<v1::ResubmitJobRequest>,
    ) -> Result<Response<v1::SubmitJobResponse>, Status> {
        if self.0.shutting_down() {
            return Err(FarmError::ShuttingDown.into());
        }
        let (id, view) = self.0.resubmit(req.into_inner().job_id)?;
        Ok(Response::new(v1::SubmitJobResponse {
            job_id: id,
            job: Some((&view).into()),
        }))
    }

    type WatchJobStream = BoxStream<v1::JobProgress>;

    async fn watch_job(
        &self,
        req: Request<v1::WatchJobRequest>,
    ) -> Result<Response<Self::WatchJobStream>, Status> {
        let v1::WatchJobRequest {
            job_id,
            include_pixels,
        } = req.into_inner();
        // Subscribe before the snapshot so no change falls between them.
        let mut events = self.0.events.subscribe();
        let first = snapshot(&self.0, job_id, include_pixels)?;
        let (tx, rx) = mpsc::channel(16);
        let farm = self.0.clone();
        tokio::spawn(async move {
            use broadcast::error::{RecvError, TryRecvError};
            let mut shutdown = farm.shutdown.clone();
            let mut done = first.job.as_ref().is_some_and(is_final);
            if tx.send(Ok(first)).await.is_err() {
                return;
            }
            let mut last_sent = tokio::time::Instant::now();
            while !done {
                // Wait for a change to this job.
                let mut rows: Vec<(u32, u32)> = Vec::new();
                let mut resync = false;
                let stopping = tokio::select! {
                    ev = events.recv() => match ev {
                        Ok(Event { job, rows: r }) if job == job_id => {
                            rows.extend(r);
                            false
                        }
                        Ok(_) => continue,
                        Err(RecvError::Lagged(_)) => {
                            resync = true;
                            false
                        }
                        Err(RecvError::Closed) => true,
                    },
                    _ = shutdown.wait_for(|s| *s) => true,
                };
                if stopping {
                    let _ = tx.send(Err(FarmError::ShuttingDown.into())).await;
                    return;
                }
                // Coalesce: at most one message per WATCH_INTERVAL, carrying every change
                // since the last one (a snapshot is complete; rows are accumulated).
                // The final state goes out at once (a waiting client is done with it), even
                // if it comes while this coalescing wait is running.
                let deadline = last_sent + WATCH_INTERVAL;
                while !farm.sched().job_is_final(job_id) {
                    tokio::select! {
                        _ = tokio::time::sleep_until(deadline) => break,
                        _ = shutdown.wait_for(|s| *s) => break,
                        ev = events.recv() => match ev {
                            Ok(Event { job, rows: r }) if job == job_id => rows.extend(r),
                            Ok(_) => {}
                            Err(RecvError::Lagged(_)) => resync = true,
                            Err(RecvError::Closed) => break,
                        },
                    }
                }
                loop {
                    match events.try_recv() {
                        Ok(Event { job, rows: r }) if job == job_id => rows.extend(r),
                        Ok(_) => {}
                        Err(TryRecvError::Lagged(_)) => resync = true,
                        Err(TryRecvError::Empty | TryRecvError::Closed) => break,
                    }
                }
                let msg = if resync {
                    snapshot(&farm, job_id, include_pixels)
                } else {
                    progress(&farm, job_id, if include_pixels { &rows } else { &[] })
                };
                done = match &msg {
                    Ok(p) => p.job.as_ref().is_some_and(is_final),
                    Err(_) => true,
                };
                if tx.send(msg).await.is_err() {
                    return;
                }
                last_sent = tokio::time::Instant::now();
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn cancel_job(
        &self,
        req: Request<v1::CancelJobRequest>,
    ) -> Result<Response<v1::Job>, Status> {
        let id = req.into_inner().job_id;
        let view = self.0.cancel(id).await?;
        Ok(Response::new((&view).into()))
    }

    async fn delete_job(
        &self,
        req: Request<v1::DeleteJobRequest>,
    ) -> Result<Response<v1::DeleteJobResponse>, Status> {
        let id = req.into_inner().job_id;
        self.0.delete(id).await?;
        Ok(Response::new(v1::DeleteJobResponse {}))
    }

    type FetchImageStream = BoxStream<v1::ImageChunk>;

    async fn fetch_image(
        &self,
        req: Request<v1::FetchImageRequest>,
    ) -> Result<Response<Self::FetchImageStream>, Status> {
        let png = self.0.sched().image(req.into_inner().job_id)?;
        Ok(Response::new(chunked(png, |data, total_size| {
            v1::ImageChunk { data, total_size }
        })))
    }
}

fn is_final(j: &v1::Job) -> bool {
    j.state().is_final()
}

/// The job now, with every finished row if pixels are wanted.
fn snapshot(farm: &Farm, job: JobId, pixels: bool) -> Result<v1::JobProgress, Status> {
    let s = farm.sched();
    let view = s.job(job)?;
    let rows = if pixels {
        s.finished_rows(job)
            .into_iter()
            .map(|(y0, y1, px)| v1::RowBlock {
                y0,
                y1,
                rgb8: px.into_rgb8(),
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(v1::JobProgress {
        job: Some((&view).into()),
        rows,
    })
}

/// The job now, with the given row runs' pixels (merged where contiguous).
fn progress(farm: &Farm, job: JobId, rows: &[(u32, u32)]) -> Result<v1::JobProgress, Status> {
    let mut runs = rows.to_vec();
    runs.sort_unstable();
    let mut merged: Vec<(u32, u32)> = Vec::new();
    for (y0, y1) in runs {
        match merged.last_mut() {
            Some(last) if last.1 >= y0 => last.1 = last.1.max(y1),
            _ => merged.push((y0, y1)),
        }
    }
    let s = farm.sched();
    let view = s.job(job)?;
    let rows = merged
        .into_iter()
        .map(|(y0, y1)| v1::RowBlock {
            y0,
            y1,
            rgb8: s.rows(job, y0, y1).into_rgb8(),
        })
        .collect();
    Ok(v1::JobProgress {
        job: Some((&view).into()),
        rows,
    })
}
