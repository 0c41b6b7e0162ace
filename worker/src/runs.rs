//! How many rows a worker asks for in one run (`LeaseTaskRequest.max_rows`): enough rows to
//! share caches and one round trip, few enough that a run stays short, so a band of
//! expensive rows still spreads over the farm one row at a time.
//!
//! Owns: the run-length rule ([`run_length`]) and the worker's per-row time estimate
//! ([`RunSizer`]). Must not touch: leasing or rendering (the worker's loop calls it).

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// The longest a run should take to render: a run of rows costing more than this is cut to
/// `RUN_TARGET / row time` rows (at least one). 20 ms keeps the per-run costs (a round trip
/// and ~60 us of master CPU) around 1-2 % of a run, and holds back little work for the end
/// of a job: on table6-500sph at 2048 x 2048, whose rows cost 0.31-49 ms, runs of a fixed 8
/// rows took the simulated EU at 64 workers from 91.7 % to 34.1 % (docs/scaling.md).
pub const RUN_TARGET: Duration = Duration::from_millis(20);

/// Rows to ask for: `max_rows`, cut to what renders in [`RUN_TARGET`] at `row_time` a row;
/// 1 while the row time is unknown (no row rendered yet).
pub fn run_length(max_rows: u32, row_time: Option<Duration>) -> u32 {
    let Some(row) = row_time else {
        return 1;
    };
    let fit = RUN_TARGET.as_nanos() / row.as_nanos().max(1);
    fit.clamp(1, u128::from(max_rows.max(1))) as u32
}

/// The worker's estimate of its render time a row (the mean of the last runs, halving the
/// weight of each older one), shared by the stage that renders and those that lease.
#[derive(Debug)]
pub struct RunSizer {
    max_rows: u32,
    /// Nanoseconds a row; 0 = nothing rendered yet.
    row_ns: AtomicU64,
}

impl RunSizer {
    /// Runs of at most `max_rows` rows (1 = one task at a time).
    pub fn new(max_rows: u32) -> Self {
        RunSizer {
            max_rows: max_rows.max(1),
            row_ns: AtomicU64::new(0),
        }
    }

    /// Rows to ask for now ([`run_length`]).
    pub fn rows(&self) -> u32 {
        let ns = self.row_ns.load(Ordering::Relaxed);
        run_length(self.max_rows, (ns > 0).then(|| Duration::from_nanos(ns)))
    }

    /// A run of `rows` rows took `took` to render.
    pub fn record(&self, took: Duration, rows: u64) {
        let sample = (took.as_nanos() / u128::from(rows.max(1))).min(u128::from(u64::MAX)) as u64;
        let old = self.row_ns.load(Ordering::Relaxed);
        let new = if old == 0 {
            sample
        } else {
            old / 2 + sample / 2
        };
        self.row_ns.store(new.max(1), Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_fill_the_target_and_shrink_for_expensive_rows() {
        let ms = Duration::from_millis;
        assert_eq!(run_length(8, None), 1, "unknown row time: one row");
        assert_eq!(
            run_length(8, Some(Duration::from_micros(300))),
            8,
            "cheap rows: max"
        );
        assert_eq!(run_length(8, Some(ms(4))), 5);
        assert_eq!(run_length(8, Some(ms(20))), 1);
        assert_eq!(
            run_length(8, Some(ms(49))),
            1,
            "expensive rows: one at a time"
        );
        assert_eq!(run_length(1, Some(Duration::from_micros(1))), 1);
        assert_eq!(run_length(0, Some(Duration::from_micros(1))), 1);
        let s = RunSizer::new(8);
        assert_eq!(s.rows(), 1);
        s.record(ms(16), 8);
        assert_eq!(s.rows(), 8);
        // The estimate follows a jump in row cost within a few runs.
        s.record(ms(40), 1);
        assert_eq!(s.rows(), 1);
        s.record(ms(2), 1);
        s.record(ms(2), 1);
        s.record(ms(2), 1);
        assert!(s.rows() >= 4, "{}", s.rows());
    }
}
