//! `WorkerService`: the worker face of the master. Converts and delegates to the farm.
//!
//! Owns: the WorkerService RPCs, checking what a worker sends against [`crate::limits`],
//! decoding result pixels, wire tasks. Must not touch: the scheduler's decisions or the store
//! except through [`Farm`].

use super::convert::{task_to_wire, us};
use super::{BoxStream, chunked};
use crate::error::FarmError;
use crate::farm::{Farm, Leased};
use crate::limits;
use crate::pixels::Pixels;
use crate::scheduler::{Assignment, ReleaseReason, TaskReport};
use octofarm_proto::convert::{counters_from_wire, decode_pixels};
use octofarm_proto::v1;
use octofarm_proto::v1::worker_service_server::WorkerService;
use std::sync::Arc;
use std::time::Duration;
use tonic::{Request, Response, Status};

/// The worker face.
pub(crate) struct Workers(pub(crate) Arc<Farm>);

impl Workers {
    /// A leased run on the wire, in row order.
    fn tasks_to_wire(&self, run: &[Assignment]) -> Vec<v1::Task> {
        let timeout = self.0.config.scheduler.lease_timeout;
        let results = self.0.config.results;
        run.iter()
            .map(|a| task_to_wire(a, timeout, results))
            .collect()
    }
}

#[tonic::async_trait]
impl WorkerService for Workers {
    async fn register(
        &self,
        req: Request<v1::RegisterRequest>,
    ) -> Result<Response<v1::RegisterResponse>, Status> {
        if self.0.shutting_down() {
            return Err(FarmError::ShuttingDown.into());
        }
        let from = req.remote_addr();
        let req = req.into_inner();
        if req.threads == 0 {
            return Err(FarmError::InvalidSettings("threads must be at least 1".into()).into());
        }
        if req.threads > limits::MAX_WORKER_THREADS {
            return Err(FarmError::InvalidSettings(format!(
                "threads {} is over the limit of {}",
                req.threads,
                limits::MAX_WORKER_THREADS
            ))
            .into());
        }
        limits::check_name("worker name", &req.name)?;
        let mut s = self.0.sched();
        let worker_id = s.register_with(&req.name, req.pid);
        s.set_worker_threads(worker_id, req.threads);
        let timeout = s.config().lease_timeout;
        drop(s);
        tracing::info!(
            "worker {:?} joined as {worker_id} ({} thread{}, version {:?}) from {}",
            req.name,
            req.threads,
            if req.threads == 1 { "" } else { "s" },
            limits::clip(&req.version),
            from.map_or_else(|| "?".to_string(), |a| a.to_string())
        );
        Ok(Response::new(v1::RegisterResponse {
            worker_id,
            lease_timeout_us: us(timeout),
            heartbeat_interval_us: us(timeout / 3).max(1),
        }))
    }

    async fn lease_task(
        &self,
        req: Request<v1::LeaseTaskRequest>,
    ) -> Result<Response<v1::LeaseTaskResponse>, Status> {
        use v1::lease_task_response::Outcome;
        let req = req.into_inner();
        let wait = Duration::from_micros(req.wait_us);
        let outcome = match self.0.lease_wait(req.worker_id, req.max_rows, wait).await? {
            Leased::Run(run) => {
                if let (Some(first), Some(last)) = (run.first(), run.last()) {
                    tracing::debug!(
                        "worker {} leased job {} rows {}..{} ({} tasks)",
                        req.worker_id,
                        first.job_id,
                        first.y0,
                        last.y1,
                        run.len()
                    );
                }
                Outcome::Run(v1::Run {
                    tasks: self.tasks_to_wire(&run),
                })
            }
            Leased::NoTask { retry_after } => Outcome::NoTask(v1::NoTask {
                retry_after_us: us(retry_after),
            }),
            Leased::Stop => Outcome::Stop(v1::Stop {
                reason: "the master is shutting down".into(),
            }),
        };
        Ok(Response::new(v1::LeaseTaskResponse {
            outcome: Some(outcome),
        }))
    }

    async fn heartbeat(
        &self,
        req: Request<v1::HeartbeatRequest>,
    ) -> Result<Response<v1::HeartbeatResponse>, Status> {
        let req = req.into_inner();
        limits::check_heartbeat(req.lease_ids.len())?;
        let revoked = self.0.heartbeat(req.worker_id, &req.lease_ids)?;
        Ok(Response::new(v1::HeartbeatResponse { revoked }))
    }

    async fn complete_task(
        &self,
        req: Request<v1::CompleteTaskRequest>,
    ) -> Result<Response<v1::CompleteTaskResponse>, Status> {
        let req = req.into_inner();
        limits::check_run(req.lease_ids.len())?;
        let leases = req.lease_ids;
        // The leases' size bounds the packed decode; an unknown (or another worker's)
        // lease decodes to nothing and `complete_run` names the real problem.
        let expected = self.0.sched().run_pixels(req.worker_id, &leases);
        let pixels = match expected {
            Some(n) => decode_pixels(req.encoding, &req.pixels, &req.packed, n)
                .map_err(FarmError::from)?
                .into(),
            None => Pixels::Rgb8(Vec::new()),
        };
        let counters = counters_from_wire(&req.counters);
        let report = TaskReport {
            render: Duration::from_micros(req.render_us),
            worker_wait: Duration::from_micros(req.worker_wait_us),
        };
        let handed = self
            .0
            .complete_run(req.worker_id, &leases, &pixels, &counters, report)
            .await?;
        tracing::debug!(
            "worker {} handed in {} of {} tasks{}",
            req.worker_id,
            handed.accepted,
            leases.len(),
            if handed.reason.is_empty() {
                String::new()
            } else {
                format!(" ({})", handed.reason)
            }
        );
        let mut reply = v1::CompleteTaskResponse {
            tasks_accepted: handed.accepted,
            reason: handed.reason,
            ..v1::CompleteTaskResponse::default()
        };
        reply.accepted = reply.tasks_accepted as usize == leases.len();
        if req.lease_next && !self.0.shutting_down() {
            let run = self.0.lease_run(req.worker_id, req.lease_max_rows)?;
            reply.next = self.tasks_to_wire(&run);
        }
        Ok(Response::new(reply))
    }

    async fn release_task(
        &self,
        req: Request<v1::ReleaseTaskRequest>,
    ) -> Result<Response<v1::ReleaseTaskResponse>, Status> {
        let req = req.into_inner();
        let reason = match req.reason() {
            v1::ReleaseReason::Returned => ReleaseReason::Returned,
            _ => ReleaseReason::Failed,
        };
        self.0
            .release(
                req.worker_id,
                req.lease_id,
                reason,
                limits::clip(&req.message),
            )
            .await?;
        Ok(Response::new(v1::ReleaseTaskResponse {}))
    }

    type FetchSceneStream = BoxStream<v1::SceneChunk>;

    async fn fetch_scene(
        &self,
        req: Request<v1::FetchSceneRequest>,
    ) -> Result<Response<Self::FetchSceneStream>, Status> {
        let hash = req.into_inner().scene_hash;
        let scene = self
            .0
            .sched()
            .scene(&hash)
            .ok_or(FarmError::UnknownScene(hash))?;
        Ok(Response::new(chunked(scene, |data, total_size| {
            v1::SceneChunk { data, total_size }
        })))
    }
}
