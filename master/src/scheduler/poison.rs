//! Poison: recognising a task that takes its workers down or that no worker can render, so
//! that its job fails with a reason instead of holding the queue forever, and remembering
//! which worker names keep losing registrations (crash loops).
//!
//! Owns: a task's record of the registrations lost while holding it or that failed it
//! ([`Blame`]), the words of the reasons a job fails with, and the bounded log of lost
//! registrations by name ([`LossLog`]). Must not touch: leases, queues or job states (the
//! scheduler decides when a job fails and uses these to say why).
//!
//! The rules, with K = `SchedulerConfig::max_task_losses` (default 3):
//!
//! | what happened to one task                                   | the job fails with           |
//! |-------------------------------------------------------------|------------------------------|
//! | its lease expired on K distinct silent registrations         | `row 12: 3 workers were lost while rendering it (a[101], a[102], a[103])` |
//! | K distinct registrations released it as failed (refused it) | `row 0: failed on 3 workers (a[1]: why; b[2]: why; c[3]: why)` |
//! | it failed `max_task_failures` times in all                   | `row 0: failed 5 times on 2 workers (a[1]: why; b[2]: why)` |
//! | every live worker is kept off its job by failures           | `row 0: no live worker can render it (a[1]: 3 failures, last: why)` |

use crate::job::WorkerId;
use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

/// How far back the loss log looks when it calls a name crash-looping.
pub const CRASH_LOOP_WINDOW: Duration = Duration::from_secs(600);

/// Lost registrations of one name within [`CRASH_LOOP_WINDOW`] from which it is shown as
/// crash-looping.
pub const CRASH_LOOP_LOSSES: u32 = 3;

/// Most losses the log keeps (older ones are forgotten first): bounds what a client that
/// registers, leases and vanishes in a loop can make the master hold.
pub const MAX_LOSS_LOG: usize = 1024;

/// Most worker names one job counts lost registrations for; the rest are counted under
/// [`OTHER_NAMES`].
pub const MAX_LOSS_NAMES: usize = 32;

/// The name the losses of names past [`MAX_LOSS_NAMES`] are counted under.
pub const OTHER_NAMES: &str = "(other names)";

/// A registration as reasons name it: `name[pid]`, or the name alone when the worker did
/// not say its process id.
pub fn label(name: &str, pid: u32) -> String {
    if pid > 0 {
        format!("{name}[{pid}]")
    } else {
        name.to_string()
    }
}

/// A task's pixels as reasons name them: `row 12`, `rows 8..16` (the last one excluded, as
/// everywhere in the farm) or `row 3 (pixels 0..32)` for a row segment.
pub fn rows(y0: u32, y1: u32, x0: u32, x1: u32, width: u32) -> String {
    match (y1 - y0, (x0, x1) == (0, width)) {
        (1, true) => format!("row {y0}"),
        (1, false) => format!("row {y0} (pixels {x0}..{x1})"),
        _ => format!("rows {y0}..{y1}"),
    }
}

/// The registrations one task has cost, each counted once however often it happened.
/// Each list stops growing at the job's failure (K entries), so it stays small.
#[derive(Debug, Default, Clone)]
pub struct Blame {
    /// Registrations lost (silent past the lease timeout) while holding it: id and label.
    lost_on: Vec<(WorkerId, String)>,
    /// Registrations that released it as failed: id, label and their last message.
    failed_on: Vec<(WorkerId, String, String)>,
}

impl Blame {
    /// Count `worker` as lost while holding the task; returns the distinct registrations
    /// lost on it so far.
    pub fn lost(&mut self, worker: WorkerId, label: String) -> usize {
        if !self.lost_on.iter().any(|(id, _)| *id == worker) {
            self.lost_on.push((worker, label));
        }
        self.lost_on.len()
    }

    /// Count `worker` as having failed the task with `message`; returns the distinct
    /// registrations that failed it so far.
    pub fn failed(&mut self, worker: WorkerId, label: String, message: &str) -> usize {
        match self.failed_on.iter_mut().find(|(id, _, _)| *id == worker) {
            Some(entry) => entry.2 = message.to_string(),
            None => self.failed_on.push((worker, label, message.to_string())),
        }
        self.failed_on.len()
    }

    /// Distinct registrations lost while holding the task.
    pub fn losses(&self) -> usize {
        self.lost_on.len()
    }

    /// `row 12: 3 workers were lost while rendering it (a[1], a[2], a[3])`.
    pub fn lost_reason(&self, rows: &str) -> String {
        let names: Vec<&str> = self.lost_on.iter().map(|(_, l)| l.as_str()).collect();
        format!(
            "{rows}: {} workers were lost while rendering it ({})",
            names.len(),
            names.join(", ")
        )
    }

    /// `row 0: failed on 3 workers (a[1]: why; ...)`; with `times`, `failed 5 times on ...`.
    pub fn failed_reason(&self, rows: &str, times: Option<u32>) -> String {
        let n = self.failed_on.len();
        let each: Vec<String> = self
            .failed_on
            .iter()
            .map(|(_, l, m)| format!("{l}: {m}"))
            .collect();
        let times = times.map(|t| format!(" {t} times")).unwrap_or_default();
        let workers = if n == 1 { "worker" } else { "workers" };
        format!(
            "{rows}: failed{times} on {n} {workers} ({})",
            each.join("; ")
        )
    }
}

/// One worker's failures on one job: how many, and the last one.
#[derive(Debug, Clone)]
pub struct WorkerFailures {
    /// Tasks of the job it released as failed.
    pub count: u32,
    /// Its label ([`label`]).
    pub label: String,
    /// The rows of its last failed task ([`rows`]).
    pub rows: String,
    /// Its last message.
    pub message: String,
}

/// `row 0: no live worker can render it (a[1]: 3 failures, last: why; ...)`, the rows of
/// the most recent failure first named.
pub fn unservable_reason<'a>(banned: impl Iterator<Item = &'a WorkerFailures>) -> String {
    let banned: Vec<&WorkerFailures> = banned.collect();
    let rows = banned.last().map_or("the job", |f| f.rows.as_str());
    let each: Vec<String> = banned
        .iter()
        .map(|f| format!("{}: {} failures, last: {}", f.label, f.count, f.message))
        .collect();
    format!("{rows}: no live worker can render it ({})", each.join("; "))
}

/// Lost registrations by name, for telling a crash-looping worker from a one-off loss.
/// Bounded: at most [`MAX_LOSS_LOG`] entries, none older than [`CRASH_LOOP_WINDOW`] once
/// one is added.
#[derive(Debug, Default)]
pub struct LossLog {
    /// (name, when it was lost), oldest first.
    losses: VecDeque<(String, Duration)>,
}

impl LossLog {
    /// A registration called `name` was lost at `now`.
    pub fn record(&mut self, name: &str, now: Duration) {
        self.prune(now);
        if self.losses.len() == MAX_LOSS_LOG {
            self.losses.pop_front();
        }
        self.losses.push_back((name.to_string(), now));
    }

    fn prune(&mut self, now: Duration) {
        while self
            .losses
            .front()
            .is_some_and(|(_, at)| now.saturating_sub(*at) > CRASH_LOOP_WINDOW)
        {
            self.losses.pop_front();
        }
    }

    /// Names with lost registrations in the last [`CRASH_LOOP_WINDOW`], with how many, by
    /// name.
    pub fn recent(&self, now: Duration) -> Vec<(String, u32)> {
        let mut by_name: BTreeMap<&str, u32> = BTreeMap::new();
        for (name, _) in self
            .losses
            .iter()
            .filter(|(_, at)| now.saturating_sub(*at) <= CRASH_LOOP_WINDOW)
        {
            *by_name.entry(name).or_insert(0) += 1;
        }
        by_name
            .into_iter()
            .map(|(n, c)| (n.to_string(), c))
            .collect()
    }
}

/// Count one lost registration called `name` in a job's tally (bounded by
/// [`MAX_LOSS_NAMES`]).
pub fn tally(lost: &mut BTreeMap<String, u32>, name: &str) {
    let key = if lost.contains_key(name) || lost.len() < MAX_LOSS_NAMES {
        name
    } else {
        OTHER_NAMES
    };
    *lost.entry(key.to_string()).or_insert(0) += 1;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::{JobState, Submission};
    use crate::limits::MAX_REGISTRATIONS;
    use crate::scheduler::{
        Assignment, KEEP_LOST_PER_NAME, LeaseOutcome, ManualClock, ReleaseReason, Scheduler,
        SchedulerConfig,
    };
    use octofarm_shared::{Counters, RenderSettings};
    use std::sync::Arc;

    const TIMEOUT: Duration = Duration::from_secs(4);

    fn farm() -> (Scheduler, ManualClock) {
        let clock = ManualClock::default();
        let config = SchedulerConfig {
            lease_timeout: TIMEOUT,
            ..SchedulerConfig::default()
        };
        (Scheduler::new(config, Arc::new(clock.clone())), clock)
    }

    fn job(s: &mut Scheduler, height: u32) -> u64 {
        s.submit(Submission {
            scene_name: "t.nff".into(),
            scene: Arc::new(b"scene".to_vec()),
            scene_hash: "h".into(),
            settings: RenderSettings::default(),
            width: 4,
            height,
            rows_per_task: None,
            output: crate::job::PixelFormat::Rgb8,
            meta: Default::default(),
        })
        .unwrap()
    }

    fn lease(s: &mut Scheduler, w: u64) -> Assignment {
        match s.lease(w).unwrap() {
            LeaseOutcome::Task(a) => a,
            LeaseOutcome::NoTask => panic!("expected a task"),
        }
    }

    /// Let every live lease expire with its worker silent.
    fn go_silent(s: &mut Scheduler, clock: &ManualClock) -> Vec<u64> {
        clock.advance(TIMEOUT + Duration::from_millis(1));
        s.expire_due()
    }

    #[test]
    fn a_task_lost_on_k_distinct_registrations_fails_its_job_and_the_next_job_runs() {
        // Proves: a task whose lease expires on 3 distinct silent registrations fails its
        // job with a reason naming the row and the 3; the same registration lost twice
        // counts once; the job's tally counts every loss by name; the next job is leased.
        let (mut s, clock) = farm();
        let a = job(&mut s, 2);
        let b = job(&mut s, 1);
        let w1 = s.register_with("host", 101);
        for _ in 0..2 {
            assert_eq!(lease(&mut s, w1).y0, 0);
            go_silent(&mut s, &clock);
        }
        assert_eq!(
            s.jobs[&a].tasks[0].blame.losses(),
            1,
            "w1 twice counts once"
        );
        for pid in [102, 103] {
            let w = s.register_with("host", pid);
            assert_eq!(lease(&mut s, w).y0, 0, "the lost row goes first");
            assert_eq!(s.job(a).unwrap().state, JobState::Running);
            go_silent(&mut s, &clock);
        }
        let v = s.job(a).unwrap();
        assert_eq!(v.state, JobState::Failed);
        assert_eq!(
            v.error.as_deref(),
            Some("row 0: 3 workers were lost while rendering it (host[101], host[102], host[103])")
        );
        assert_eq!(v.lost_workers, vec![("host".to_string(), 4)]);
        assert_eq!(s.take_failed(), vec![a]);
        assert!(s.take_failed().is_empty());
        let w = s.register_with("host", 104);
        assert_eq!(lease(&mut s, w).job_id, b);
        assert_eq!(s.lost_registrations(), vec![("host".to_string(), 4)]);
    }

    #[test]
    fn only_the_run_a_lost_worker_had_not_handed_in_first_is_blamed() {
        // Proves: of a lost worker's leases only its oldest run counts the loss (it renders
        // runs in lease order); the tasks it had merely queued go back without blame.
        let (mut s, clock) = farm();
        let a = job(&mut s, 8);
        let w = s.register("w");
        let first = s.lease_run(w, 2).unwrap();
        let queued = lease(&mut s, w);
        assert_eq!((first.len(), queued.y0), (2, 2));
        go_silent(&mut s, &clock);
        let blamed: Vec<usize> = s.jobs[&a].tasks.iter().map(|t| t.blame.losses()).collect();
        assert_eq!(blamed, vec![1, 1, 0]);
    }

    #[test]
    fn a_lease_of_a_worker_still_calling_expires_without_blame() {
        // Proves: a lease that expires while its worker keeps calling (the reply was lost)
        // goes back to the queue but counts no loss, however often it happens.
        let (mut s, clock) = farm();
        let a = job(&mut s, 1);
        let ws: Vec<u64> = (0..4).map(|i| s.register(&format!("w{i}"))).collect();
        for &w in &ws {
            let l = lease(&mut s, w);
            for _ in 0..5 {
                clock.advance(TIMEOUT / 5);
                s.heartbeat(w, &[]).unwrap();
            }
            assert!(s.heartbeat(w, &[l.lease_id]).unwrap().contains(&l.lease_id));
        }
        let v = s.job(a).unwrap();
        assert_eq!((v.state, v.expired_leases), (JobState::Running, 4));
        assert!(v.lost_workers.is_empty());
        assert!(s.lost_registrations().is_empty());
    }

    #[test]
    fn a_job_every_live_worker_refuses_fails_with_their_messages() {
        // Proves: with one worker that refuses every task (defaults: kept off the job after
        // 3 failures, a task fails its job after 5), the job does not wait forever: it
        // fails once every live worker is kept off it, with the worker's message; the job
        // behind it is leased to the same worker.
        let (mut s, _) = farm();
        let a = job(&mut s, 4);
        let b = job(&mut s, 1);
        let w = s.register_with("small", 7);
        for _ in 0..3 {
            let l = lease(&mut s, w);
            assert_eq!(l.job_id, a);
            s.release(
                w,
                l.lease_id,
                ReleaseReason::Failed,
                "scene needs 3.1 GiB, limit 1 GiB",
            )
            .unwrap();
        }
        let v = s.job(a).unwrap();
        assert_eq!(v.state, JobState::Failed);
        assert_eq!(
            v.error.as_deref(),
            Some(
                "row 0: no live worker can render it (small[7]: 3 failures, last: scene needs 3.1 GiB, limit 1 GiB)"
            )
        );
        assert_eq!(s.take_failed(), vec![a]);
        assert_eq!(lease(&mut s, w).job_id, b);
    }

    #[test]
    fn a_task_refused_by_k_distinct_workers_fails_its_job() {
        // Proves: 3 registrations failing the same task fail the job at once, each named
        // with its own message, while a fourth live worker is still allowed on the job.
        let (mut s, _) = farm();
        let a = job(&mut s, 4);
        let spare = s.register("spare");
        for (i, msg) in ["too big", "out of memory", "no luck"].iter().enumerate() {
            let w = s.register(&format!("w{i}"));
            let l = lease(&mut s, w);
            assert_eq!(l.y0, 0);
            s.release(w, l.lease_id, ReleaseReason::Failed, msg)
                .unwrap();
        }
        let v = s.job(a).unwrap();
        assert_eq!(
            v.error.as_deref(),
            Some("row 0: failed on 3 workers (w0: too big; w1: out of memory; w2: no luck)")
        );
        assert!(matches!(s.lease(spare).unwrap(), LeaseOutcome::NoTask));
    }

    #[test]
    fn a_task_failing_five_times_on_two_workers_fails_its_job() {
        // Proves: two workers failing one task in turn (K = 3 distinct never reached) fail
        // its job at the fifth failure (max_task_failures), naming both with their last
        // messages.
        let (mut s, _) = farm();
        let a = job(&mut s, 2);
        let ws = [s.register_with("a", 1), s.register_with("b", 2)];
        for i in 0..5 {
            let w = ws[i % 2];
            let l = lease(&mut s, w);
            assert_eq!((l.job_id, l.y0), (a, 0));
            s.release(w, l.lease_id, ReleaseReason::Failed, &format!("try {i}"))
                .unwrap();
        }
        assert_eq!(
            s.job(a).unwrap().error.as_deref(),
            Some("row 0: failed 5 times on 2 workers (a[1]: try 4; b[2]: try 3)")
        );
    }

    #[test]
    fn one_worker_kept_off_a_job_does_not_fail_it_while_another_can_render() {
        // Proves: the refusal rule waits for every live worker: one banned worker with a
        // healthy one beside it leaves the job running, and the healthy one finishes it.
        let (mut s, _) = farm();
        let a = job(&mut s, 1);
        let (bad, good) = (s.register("bad"), s.register("good"));
        for _ in 0..3 {
            let l = lease(&mut s, bad);
            s.release(bad, l.lease_id, ReleaseReason::Failed, "boom")
                .unwrap();
        }
        s.housekeep();
        assert_eq!(s.job(a).unwrap().state, JobState::Running);
        let l = lease(&mut s, good);
        s.complete(
            good,
            l.lease_id,
            &[[0.0; 3]; 4],
            &Counters::default(),
            Duration::ZERO,
        )
        .unwrap();
        assert_eq!(s.job(a).unwrap().state, JobState::Assembling);
    }

    #[test]
    fn the_queue_moves_past_a_job_whose_tasks_are_all_leased_or_waiting_out_leases() {
        // Proves: a job whose every task is leased, to a worker that has gone silent, does
        // not keep another worker from the next job's ready tasks, before and after the
        // silent worker's leases expire (then its tasks are first again).
        let (mut s, clock) = farm();
        let a = job(&mut s, 2);
        let b = job(&mut s, 3);
        let stuck = s.register("stuck");
        lease(&mut s, stuck);
        lease(&mut s, stuck);
        let w = s.register("w");
        clock.advance(TIMEOUT / 2);
        assert_eq!(lease(&mut s, w).job_id, b);
        assert_eq!(lease(&mut s, w).job_id, b);
        go_silent(&mut s, &clock);
        assert_eq!(lease(&mut s, w).job_id, a);
    }

    #[test]
    fn dead_registrations_do_not_pile_up() {
        // Proves: a name that keeps registering, leasing and vanishing leaves at most
        // KEEP_LOST_PER_NAME lost registrations; registrations silent past the forget
        // time are dropped; a registration flood stays at MAX_REGISTRATIONS.
        let clock = ManualClock::default();
        let config = SchedulerConfig {
            lease_timeout: TIMEOUT,
            max_task_losses: 1000,
            ..SchedulerConfig::default()
        };
        let mut s = Scheduler::new(config, Arc::new(clock.clone()));
        job(&mut s, 100);
        for pid in 1..=10 {
            let w = s.register_with("loop", pid);
            lease(&mut s, w);
            go_silent(&mut s, &clock);
        }
        let kept = s.workers().iter().filter(|w| w.name == "loop").count();
        assert_eq!(kept, KEEP_LOST_PER_NAME);
        assert_eq!(s.lost_registrations(), vec![("loop".to_string(), 10)]);
        clock.advance(CRASH_LOOP_WINDOW + Duration::from_secs(1));
        s.housekeep();
        assert!(s.workers().is_empty());
        assert!(s.lost_registrations().is_empty());
        for i in 0..MAX_REGISTRATIONS + 50 {
            s.register(&format!("flood{i}"));
        }
        assert_eq!(s.workers().len(), MAX_REGISTRATIONS);
    }

    #[test]
    fn reasons_name_the_rows_and_each_registration_once() {
        let mut b = Blame::default();
        assert_eq!(b.lost(1, label("a", 11)), 1);
        assert_eq!(
            b.lost(1, label("a", 11)),
            1,
            "the same registration counts once"
        );
        assert_eq!(b.lost(2, label("a", 12)), 2);
        assert_eq!(
            b.lost_reason(&rows(12, 13, 0, 4, 4)),
            "row 12: 2 workers were lost while rendering it (a[11], a[12])"
        );
        b.failed(3, label("b", 0), "first");
        b.failed(3, label("b", 0), "too big");
        assert_eq!(
            b.failed_reason(&rows(0, 8, 0, 4, 4), None),
            "rows 0..8: failed on 1 worker (b: too big)"
        );
        assert_eq!(rows(3, 4, 0, 32, 64), "row 3 (pixels 0..32)");
    }

    #[test]
    fn the_loss_log_forgets_old_losses_and_stays_bounded() {
        let mut log = LossLog::default();
        for i in 0..(MAX_LOSS_LOG + 10) {
            log.record("a", Duration::from_millis(i as u64));
        }
        assert_eq!(log.losses.len(), MAX_LOSS_LOG);
        log.record("b", Duration::from_secs(1));
        let later = Duration::from_secs(1) + CRASH_LOOP_WINDOW + Duration::from_secs(1);
        assert!(log.recent(later).is_empty());
        log.record("b", later);
        assert_eq!(log.recent(later), vec![("b".to_string(), 1)]);
    }

    #[test]
    fn a_jobs_tally_of_names_is_bounded() {
        let mut lost = BTreeMap::new();
        for i in 0..100 {
            tally(&mut lost, &format!("w{i}"));
        }
        tally(&mut lost, "w0");
        assert_eq!(lost.len(), MAX_LOSS_NAMES + 1);
        assert_eq!(lost["w0"], 2);
        assert_eq!(lost[OTHER_NAMES], 100 - MAX_LOSS_NAMES as u32);
    }
}
