//! `octofarm simulate`: a discrete-event simulation of the farm, driving **the master's own
//! scheduler** ([`Scheduler`] with a [`ManualClock`]) with simulated workers and a simulated
//! network, so a policy can be judged on farms far wider than this machine.
//!
//! Owns: the event loop, the worker and network models, per-row cost files ([`costs`]),
//! the real-farm validation runs ([`validate`]) and the EU-vs-workers plot ([`plot`]).
//! Must not touch: scheduling decisions (every lease and completion is a call into
//! `octofarm_master::scheduler`, exactly as the master's farm makes them), sockets, rendering.
//!
//! The model, per worker (mirrors `octofarm-worker`):
//! 1. at t = 0 every worker sends a LeaseTask; it reaches the master one `latency` later;
//! 2. a task reaches the worker one `latency` after the master leased it;
//! 3. the worker renders its tasks one after another; a task costs the sum of its rows'
//!    recorded costs (a row segment: its share of the row's pixels) divided by the
//!    worker's speed;
//! 4. it keeps `prefetch` tasks queued (the real worker: 1): when a render starts and the
//!    queue is short it sends a LeaseTask; when a render ends the result asks for the next
//!    task itself (`lease_next`) if the queue is short; each lease is a run of up to
//!    `run_rows` rows (`Scheduler::lease_run`), cut to what the worker's rows so far say
//!    renders in `octofarm_worker::runs::RUN_TARGET` (the same rule and estimate as the
//!    real worker's, read when the request reaches the master), rendered as one and
//!    handed in as one message (`Scheduler::complete_run`);
//! 5. a result travels `latency`, then crosses the master's link, shared by every worker,
//!    at `bandwidth` (one result at a time). Its size is what `octofarm-worker` sends for
//!    the master's `--results` encoding ([`result_bytes`]): 12 bytes a pixel as floats, 3 as
//!    8-bit RGB, or the row's measured LZ4 size (from the cost file), plus
//!    [`MESSAGE_BYTES`] of framing;
//! 6. the master serves messages (each LeaseTask, each result with its `lease_next`) on
//!    `master_cores` cores, `master_service` of CPU each (measured: see `docs/scaling.md`);
//!    the part of it spent in the scheduler's lock, [`SERIAL_SHARE`], is one at a time
//!    whatever the cores; 0 = at once.
//!
//! EU is the thesis' `T(1) / (T(N) * N)`, with `T(1)` = the sum of the row costs (one
//! speed-1 worker, no network) and `T(N)` = the scheduler's own wall time (first lease to
//! last row).

pub mod costs;
pub mod plot;
pub mod validate;

pub use costs::RowCosts;
use octofarm_master::job::{JobState, PixelFormat, Submission, TaskPolicy, WorkerId};
use octofarm_master::pixels::PixelSlice;
use octofarm_master::scheduler::{
    Assignment, Completion, ManualClock, Scheduler, SchedulerConfig, TaskReport,
};
use octofarm_proto::v1::PixelEncoding;
use octofarm_shared::{Counters, RenderSettings};
use octofarm_worker::runs::RunSizer;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, VecDeque};
use std::sync::Arc;
use std::time::Duration;

/// Bytes per pixel in a float result: three 32-bit floats (the wire's `repeated float`).
pub const BYTES_PER_PIXEL: u64 = 12;

/// Share of the master's per-message CPU spent holding the scheduler lock (one message at
/// a time): `Scheduler::complete_timed` + `lease` are ~8.5 k of the ~160 k instructions a
/// result message costs the master (callgrind of `octofarm serve`, docs/scaling.md).
pub const SERIAL_SHARE: f64 = 0.055;

/// Bytes of gRPC, HTTP/2 and TCP/IP framing and the other fields of one result message.
pub const MESSAGE_BYTES: u64 = 200;

/// Bytes on the wire for `a`'s pixels sent as `enc` (the master's `serve --results`):
/// 12 a pixel as floats, 3 as 8-bit RGB, the cost file's measured row sizes as 8-bit LZ4
/// (3 a pixel without them), plus [`MESSAGE_BYTES`].
fn result_bytes(enc: PixelEncoding, costs: &RowCosts, run: &[Assignment]) -> u64 {
    let bytes = |a: &Assignment| {
        let px = a.pixels() as u64;
        match (enc, &costs.lz4_bytes) {
            (PixelEncoding::F32, _) => px * BYTES_PER_PIXEL,
            (PixelEncoding::Rgb8Lz4, Some(rows)) => {
                let frac = f64::from(a.x1 - a.x0) / f64::from(costs.width);
                let b: f64 = (a.y0..a.y1).map(|y| rows[y as usize]).sum();
                (b * frac).ceil() as u64
            }
            (PixelEncoding::Rgb8 | PixelEncoding::Rgb8Lz4, _) => px * 3,
        }
    };
    MESSAGE_BYTES + run.iter().map(bytes).sum::<u64>()
}

/// A network between the workers and the master.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Network {
    /// One-way latency of every message.
    pub latency: Duration,
    /// The master's link, in bits per second (results queue for it); infinite = no cost.
    pub bandwidth_bps: f64,
}

impl Network {
    /// No latency, infinite bandwidth.
    pub const IDEAL: Network = Network {
        latency: Duration::ZERO,
        bandwidth_bps: f64::INFINITY,
    };
    /// A LAN: 0.2 ms, 1 Gbit/s.
    pub const LAN: Network = Network {
        latency: Duration::from_micros(200),
        bandwidth_bps: 1e9,
    };
    /// A WAN: 30 ms, 50 Mbit/s.
    pub const WAN: Network = Network {
        latency: Duration::from_millis(30),
        bandwidth_bps: 50e6,
    };
}

/// One simulated farm.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// Workers (1..=1024 in the docs; any number works).
    pub workers: u32,
    /// Worker speeds are spread uniformly over `1 ± spread` (0 = all equal).
    pub speed_spread: f64,
    /// Seed of the speed draw.
    pub seed: u64,
    /// The network.
    pub network: Network,
    /// The master's policy.
    pub policy: TaskPolicy,
    /// Tasks each worker keeps queued ahead of the one it renders (the real worker: 1).
    pub prefetch: usize,
    /// Worker time per task outside the render (encoding, the RPC stack), not overlapped
    /// with rendering and not reported as render time. 0 in the sweeps; `validate`
    /// calibrates it from a real 1-worker run.
    pub task_overhead: Duration,
    /// How results travel (their size on the link).
    pub results: PixelEncoding,
    /// Master CPU per message (decode, schedule, store, answer).
    pub master_service: Duration,
    /// Master cores serving messages in parallel (the scheduler lock is still one at a
    /// time).
    pub master_cores: usize,
    /// Rows a worker leases as one run (`octofarm-worker --run-rows`; 1 = one task a
    /// message).
    pub run_rows: u32,
}

impl SimConfig {
    /// `workers` equal workers on `network` under `policy`, prefetching like the real worker.
    pub fn new(workers: u32, policy: TaskPolicy, network: Network) -> Self {
        SimConfig {
            workers,
            speed_spread: 0.0,
            seed: 1,
            network,
            policy,
            prefetch: 1,
            task_overhead: Duration::ZERO,
            results: PixelEncoding::Rgb8Lz4,
            master_service: Duration::ZERO,
            master_cores: 1,
            run_rows: 1,
        }
    }
}

/// What one simulated job took.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// T(N): the scheduler's wall time (first lease to last row).
    pub wall: Duration,
    /// T(1): the sum of the row costs.
    pub t1: Duration,
    /// EU = T(1) / (T(N) * N).
    pub eu: f64,
    /// The master's own estimate (sum of reported busy / (wall * workers that rendered)).
    pub master_eu: f64,
    /// Tasks completed.
    pub tasks: usize,
    /// Workers that rendered at least one task.
    pub active_workers: usize,
}

#[derive(Debug)]
enum Event {
    /// A LeaseTask reaches the master (`served`: its service time is behind it).
    LeaseAtMaster(usize, bool),
    /// A leased run (one task or consecutive ones) reaches its worker.
    TaskAtWorker(usize, Vec<Assignment>),
    /// A worker finishes rendering its current task.
    RenderDone(usize),
    /// A result reaches the master (after the shared link; `served`: and after the
    /// master's service time).
    ResultAtMaster {
        worker: usize,
        task: Vec<Assignment>,
        report: TaskReport,
        lease_next: bool,
        served: bool,
    },
}

#[derive(Default)]
struct SimWorker {
    id: WorkerId,
    speed: f64,
    queue: VecDeque<(Vec<Assignment>, Duration)>,
    rendering: Option<(Vec<Assignment>, TaskReport)>,
    /// Lease requests in flight (sent, no answer yet).
    asking: usize,
    /// Its render time a row, as the real worker estimates it.
    runs: Option<RunSizer>,
}

impl SimWorker {
    /// Rows to ask for in a run.
    fn run_rows(&self) -> u32 {
        self.runs.as_ref().map_or(1, RunSizer::rows)
    }
}

/// Deterministic speeds in `1 ± spread` (splitmix64).
fn speeds(n: u32, spread: f64, seed: u64) -> Vec<f64> {
    let mut x = seed;
    (0..n)
        .map(|_| {
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            let u = (z >> 11) as f64 / (1u64 << 53) as f64; // [0, 1)
            (1.0 + spread * (2.0 * u - 1.0)).max(0.05)
        })
        .collect()
}

/// The event queue: earliest first; equal times in the order they were scheduled.
#[derive(Default)]
struct Agenda {
    heap: BinaryHeap<Reverse<(Duration, u64)>>,
    events: HashMap<u64, Event>,
    seq: u64,
}

impl Agenda {
    fn push(&mut self, at: Duration, ev: Event) {
        self.heap.push(Reverse((at, self.seq)));
        self.events.insert(self.seq, ev);
        self.seq += 1;
    }

    fn pop(&mut self) -> Option<(Duration, Event)> {
        let Reverse((at, seq)) = self.heap.pop()?;
        self.events.remove(&seq).map(|ev| (at, ev))
    }
}

/// Render time of a run at speed 1: its rows' costs, a segment its share of its row.
fn task_cost(costs: &RowCosts, run: &[Assignment]) -> f64 {
    run.iter()
        .map(|a| {
            let frac = f64::from(a.x1 - a.x0) / f64::from(costs.width);
            (a.y0..a.y1).map(|y| costs.rows[y as usize]).sum::<f64>() * frac
        })
        .sum()
}

/// Start the worker's next queued task; prefetch if its queue runs short.
fn start_render(
    w: &mut SimWorker,
    i: usize,
    now: Duration,
    costs: &RowCosts,
    cfg: &SimConfig,
    agenda: &mut Agenda,
) {
    let Some((task, arrived)) = w.queue.pop_front() else {
        return;
    };
    let render = Duration::from_secs_f64(task_cost(costs, &task) / w.speed);
    let report = TaskReport {
        render,
        worker_wait: now.saturating_sub(arrived),
    };
    w.rendering = Some((task, report));
    agenda.push(now + render + cfg.task_overhead, Event::RenderDone(i));
    if w.queue.len() + w.asking < cfg.prefetch {
        w.asking += 1;
        agenda.push(now + cfg.network.latency, Event::LeaseAtMaster(i, false));
    }
}

/// Simulate one job with row costs `costs` on the farm `cfg`.
pub fn simulate(costs: &RowCosts, cfg: &SimConfig) -> SimResult {
    let clock = ManualClock::default();
    let config = SchedulerConfig {
        policy: cfg.policy,
        // Nothing expires: simulated workers never go silent.
        lease_timeout: Duration::from_secs(1 << 30),
        ..SchedulerConfig::default()
    };
    let mut sched = Scheduler::new(config, Arc::new(clock.clone()));
    let mut workers: Vec<SimWorker> = speeds(cfg.workers.max(1), cfg.speed_spread, cfg.seed)
        .into_iter()
        .enumerate()
        .map(|(i, speed)| SimWorker {
            id: sched.register(&format!("sim-{}", i + 1)),
            speed,
            runs: Some(RunSizer::new(cfg.run_rows)),
            ..SimWorker::default()
        })
        .collect();
    let job = sched
        .submit(Submission {
            scene_name: costs.scene.clone(),
            scene: Arc::new(Vec::new()),
            scene_hash: String::new(),
            settings: RenderSettings::default(),
            width: costs.width,
            height: costs.height,
            rows_per_task: None,
            output: PixelFormat::Rgb8,
            meta: Default::default(),
        })
        .expect("a simulated job is valid");
    let latency = cfg.network.latency;
    let link = |bytes: u64| -> Duration {
        if cfg.network.bandwidth_bps.is_finite() {
            Duration::from_secs_f64(bytes as f64 * 8.0 / cfg.network.bandwidth_bps)
        } else {
            Duration::ZERO
        }
    };
    // What workers send by default: 8-bit pixels, which the master keeps as they come.
    let zeros = vec![0u8; costs.width as usize * costs.height as usize * 3];
    let counters = Counters::default();

    let mut agenda = Agenda::default();
    for (i, w) in workers.iter_mut().enumerate() {
        w.asking = 1;
        agenda.push(latency, Event::LeaseAtMaster(i, false));
    }
    let mut link_free = Duration::ZERO;
    // The master: `master_cores` cores, each message on the first free one; its locked
    // share then waits for the lock.
    let service = cfg.master_service;
    let locked = service.mul_f64(SERIAL_SHARE);
    let mut cores = vec![Duration::ZERO; cfg.master_cores.max(1)];
    let mut lock_free = Duration::ZERO;
    let mut serve = |now: Duration| -> Duration {
        let core = cores.iter_mut().min().expect("at least one master core");
        let start = (*core).max(now);
        let done = (start + service - locked).max(lock_free) + locked;
        lock_free = done;
        *core = done;
        done
    };
    let mut tasks = 0usize;
    while let Some((now, ev)) = agenda.pop() {
        clock.advance_to(now);
        match ev {
            Event::LeaseAtMaster(i, false) if !service.is_zero() => {
                agenda.push(serve(now), Event::LeaseAtMaster(i, true))
            }
            Event::LeaseAtMaster(i, _) => {
                let run = sched
                    .lease_run(workers[i].id, workers[i].run_rows())
                    .expect("registered");
                if run.is_empty() {
                    // One job and no expiry: nothing more will come for this worker.
                    workers[i].asking -= 1;
                } else {
                    agenda.push(now + latency, Event::TaskAtWorker(i, run));
                }
            }
            Event::TaskAtWorker(i, a) => {
                let w = &mut workers[i];
                w.asking -= 1;
                w.queue.push_back((a, now));
                if w.rendering.is_none() {
                    start_render(w, i, now, costs, cfg, &mut agenda);
                }
            }
            Event::RenderDone(i) => {
                let w = &mut workers[i];
                let (task, report) = w.rendering.take().expect("a render in progress");
                let rows: u32 = task.iter().map(|a| a.y1 - a.y0).sum();
                if let Some(r) = &w.runs {
                    r.record(report.render, u64::from(rows));
                }
                // Nothing renders now: hold one task to render plus `prefetch` queued.
                let lease_next = w.queue.len() + w.asking < cfg.prefetch + 1;
                if lease_next {
                    w.asking += 1;
                }
                let bytes = result_bytes(cfg.results, costs, &task);
                link_free = link_free.max(now + latency) + link(bytes);
                agenda.push(
                    link_free,
                    Event::ResultAtMaster {
                        worker: i,
                        task,
                        report,
                        lease_next,
                        served: false,
                    },
                );
                start_render(w, i, now, costs, cfg, &mut agenda);
            }
            Event::ResultAtMaster {
                worker,
                task,
                report,
                lease_next,
                served: false,
            } if !service.is_zero() => agenda.push(
                serve(now),
                Event::ResultAtMaster {
                    worker,
                    task,
                    report,
                    lease_next,
                    served: true,
                },
            ),
            Event::ResultAtMaster {
                worker,
                task,
                report,
                lease_next,
                ..
            } => {
                let id = workers[worker].id;
                let leases: Vec<_> = task.iter().map(|a| a.lease_id).collect();
                let px: usize = task.iter().map(Assignment::pixels).sum();
                let c = sched
                    .complete_run(
                        id,
                        &leases,
                        PixelSlice::Rgb8(&zeros[..px * 3]),
                        &counters,
                        report,
                    )
                    .expect("a valid result");
                tasks += task.len();
                if c.iter().any(|c| {
                    matches!(
                        c,
                        Completion::Accepted {
                            job_complete: true,
                            ..
                        }
                    )
                }) {
                    break;
                }
                if lease_next {
                    let run = sched
                        .lease_run(id, workers[worker].run_rows())
                        .expect("registered");
                    if run.is_empty() {
                        workers[worker].asking -= 1;
                    } else {
                        agenda.push(now + latency, Event::TaskAtWorker(worker, run));
                    }
                }
            }
        }
    }
    let view = sched.job(job).expect("the job exists");
    assert_eq!(view.state, JobState::Assembling, "every row came in");
    let t1 = Duration::from_secs_f64(costs.total());
    let wall = view.wall;
    let n = f64::from(cfg.workers.max(1));
    SimResult {
        wall,
        t1,
        eu: t1.as_secs_f64() / (wall.as_secs_f64() * n).max(1e-12),
        master_eu: view.effective_utilisation().unwrap_or(0.0),
        tasks,
        active_workers: view.shares.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use octofarm_master::scheduler::LeaseOutcome;

    fn flat(rows: u32, cost: f64) -> RowCosts {
        RowCosts {
            scene: "flat".into(),
            width: 8,
            height: rows,
            rows: vec![cost; rows as usize],
            lz4_bytes: None,
        }
    }

    #[test]
    fn equal_rows_zero_latency_match_the_hand_computation() {
        // Proves: equal row costs c, N workers, no network -> wall = ceil(rows / N) * c, for
        // one row per task, with and without prefetching.
        for (rows, n) in [(10, 4), (12, 3), (7, 7), (5, 8), (1, 1), (100, 1)] {
            for prefetch in [0, 1] {
                let cfg = SimConfig {
                    prefetch,
                    ..SimConfig::new(n, TaskPolicy::Rows(1), Network::IDEAL)
                };
                let r = simulate(&flat(rows, 0.010), &cfg);
                let want = f64::from(rows.div_ceil(n)) * 0.010;
                assert!(
                    (r.wall.as_secs_f64() - want).abs() < 1e-6,
                    "rows {rows}, N {n}, prefetch {prefetch}: {:?} vs {want}",
                    r.wall
                );
                assert_eq!(r.tasks, rows as usize);
            }
        }
    }

    #[test]
    fn runs_pay_one_round_trip_for_several_rows() {
        // Proves: one worker, no prefetch, 1 ms latency each way, rows of 2 ms (10 fit the
        // 20 ms run target): with runs of up to 4 rows a 128-row job pays 33 round trips
        // instead of 128 (1 row while the row time is unknown, then 4s: a lone worker's
        // runs are not cut near the end; wall = 128 renders + 2 ms a message), and still
        // completes one task per row. Rows of 30 ms (over the target) go one a run.
        let net = Network {
            latency: Duration::from_millis(1),
            bandwidth_bps: f64::INFINITY,
        };
        for (row, run_rows, messages) in [(0.002, 1, 128.0), (0.002, 4, 33.0), (0.030, 4, 128.0)] {
            let cfg = SimConfig {
                prefetch: 0,
                run_rows,
                ..SimConfig::new(1, TaskPolicy::Rows(1), net)
            };
            let r = simulate(&flat(128, row), &cfg);
            let want = 128.0 * row + messages * 0.002;
            assert!(
                (r.wall.as_secs_f64() - want).abs() < 1e-6,
                "rows of {row} s, runs of {run_rows}: {:?} vs {want}",
                r.wall
            );
            assert_eq!(r.tasks, 128);
        }
    }

    #[test]
    fn latency_and_bandwidth_add_what_the_model_says() {
        // Proves: one worker, no prefetch: each row costs render + 2 latencies + its bytes
        // over the link (lease at L, task back at 2L, result in at render + L + bytes/bw).
        let costs = flat(3, 0.010);
        let net = Network {
            latency: Duration::from_millis(1),
            // 96 bytes (8 px * 12) + the framing take 1 ms.
            bandwidth_bps: 8.0 * (96 + MESSAGE_BYTES) as f64 * 1000.0,
        };
        let cfg = SimConfig {
            prefetch: 0,
            results: PixelEncoding::F32,
            ..SimConfig::new(1, TaskPolicy::Rows(1), net)
        };
        let r = simulate(&costs, &cfg);
        // From the first lease (t = 1 ms): per row 1 (task) + 10 + 1 + 1 (result) ms, the
        // next lease rides on the result; the wall ends at the last result.
        let want = 3.0 * 0.013;
        assert!((r.wall.as_secs_f64() - want).abs() < 1e-6, "{:?}", r.wall);
    }

    #[test]
    fn result_sizes_and_master_service_cost_what_the_model_says() {
        // Proves: one worker, no prefetch, infinite bandwidth but a master serving each
        // message in 2 ms: per row 1 (task) + 10 (render) + 1 (result) + 2 (service) ms,
        // plus the first lease's own service; and the three encodings' sizes.
        let costs = RowCosts {
            lz4_bytes: Some(vec![5.0, 7.0, 9.0]),
            ..flat(3, 0.010)
        };
        let cfg = SimConfig {
            prefetch: 0,
            master_service: Duration::from_millis(2),
            ..SimConfig::new(
                1,
                TaskPolicy::Rows(1),
                Network {
                    latency: Duration::from_millis(1),
                    bandwidth_bps: f64::INFINITY,
                },
            )
        };
        let r = simulate(&costs, &cfg);
        // The wall starts at the first lease (served at 1 + 2 ms); then 3 rows of
        // 1 + 10 + 1 + 2 ms, the last minus nothing (the result's service ends the job).
        let want = 3.0 * 0.014;
        assert!((r.wall.as_secs_f64() - want).abs() < 1e-6, "{:?}", r.wall);
        // Two workers and a 30 ms service: one master core queues them (the second
        // worker's first lease waits for the first's), two cores serve them together but
        // for the locked share.
        let slow = |cores| SimConfig {
            master_service: Duration::from_millis(30),
            master_cores: cores,
            workers: 2,
            ..cfg.clone()
        };
        let one = simulate(&costs, &slow(1)).wall;
        let two = simulate(&costs, &slow(2)).wall;
        assert!(two < one, "{two:?} vs {one:?}");
        let mut sched =
            Scheduler::new(SchedulerConfig::default(), Arc::new(ManualClock::default()));
        let w = sched.register("w");
        sched
            .submit(Submission {
                scene_name: "s".into(),
                scene: Arc::new(Vec::new()),
                scene_hash: String::new(),
                settings: RenderSettings::default(),
                width: 8,
                height: 3,
                rows_per_task: Some(2),
                output: PixelFormat::Rgb8,
                meta: Default::default(),
            })
            .unwrap();
        let LeaseOutcome::Task(a) = sched.lease(w).unwrap() else {
            panic!("a task")
        };
        assert_eq!(
            result_bytes(PixelEncoding::F32, &costs, std::slice::from_ref(&a)),
            MESSAGE_BYTES + 2 * 8 * 12
        );
        assert_eq!(
            result_bytes(PixelEncoding::Rgb8, &costs, std::slice::from_ref(&a)),
            MESSAGE_BYTES + 2 * 8 * 3
        );
        assert_eq!(
            result_bytes(PixelEncoding::Rgb8Lz4, &costs, std::slice::from_ref(&a)),
            MESSAGE_BYTES + 12
        );
        assert_eq!(
            result_bytes(
                PixelEncoding::Rgb8Lz4,
                &flat(3, 0.01),
                std::slice::from_ref(&a)
            ),
            MESSAGE_BYTES + 2 * 8 * 3
        );
    }

    #[test]
    fn every_policy_completes_wide_and_narrow_farms() {
        // Proves: the simulator finishes a job under every policy, for farms narrower and
        // wider than the image, and EU never exceeds 1.
        let costs = RowCosts {
            scene: "ramp".into(),
            width: 16,
            height: 20,
            rows: (0..20).map(|y| 0.001 * f64::from(y + 1)).collect(),
            lz4_bytes: Some(vec![10.0; 20]),
        };
        for policy in [
            TaskPolicy::Rows(1),
            TaskPolicy::Rows(4),
            TaskPolicy::Guided { k: 2 },
            TaskPolicy::Segments,
            TaskPolicy::GuidedSegments { k: 2 },
        ] {
            for n in [1, 2, 7, 64] {
                let r = simulate(&costs, &SimConfig::new(n, policy, Network::LAN));
                assert!(r.eu > 0.0 && r.eu <= 1.0 + 1e-9, "{policy} N={n}: {}", r.eu);
            }
        }
    }
}
