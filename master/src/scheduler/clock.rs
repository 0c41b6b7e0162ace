//! The scheduler's clock: time as an offset from a fixed start, injected so the scheduler
//! never reads a clock itself.
//!
//! Owns: the [`Clock`] trait and [`ManualClock`], the clock that moves only when told to.
//! Must not touch: tokio (the service's tokio clock lives in [`crate::server`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Time since some fixed start; the scheduler never reads a clock itself.
pub trait Clock: Send + Sync {
    /// The current time as an offset from the clock's start.
    fn now(&self) -> Duration;

    /// The current time in microseconds since the Unix epoch, for the instants a job
    /// records (submitted, started, finished). Default: the system clock.
    fn unix_now_us(&self) -> u64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64)
    }
}

/// [`ManualClock`]'s Unix time at its start (2023-11-14T22:13:20Z), so that tests see
/// instants that move only with the clock.
pub const MANUAL_EPOCH_UNIX_US: u64 = 1_700_000_000_000_000;

/// A clock that moves only when told to (unit tests, and the discrete-event simulator in
/// `simulate`, which needs sub-millisecond steps).
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    /// Nanoseconds since start, shared between clones.
    ns: Arc<AtomicU64>,
}

impl ManualClock {
    /// Move the clock forward.
    pub fn advance(&self, d: Duration) {
        self.ns.fetch_add(d.as_nanos() as u64, Ordering::SeqCst);
    }

    /// Move the clock to `t` (never backwards).
    pub fn advance_to(&self, t: Duration) {
        self.ns.fetch_max(t.as_nanos() as u64, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.ns.load(Ordering::SeqCst))
    }

    fn unix_now_us(&self) -> u64 {
        MANUAL_EPOCH_UNIX_US + self.now().as_micros() as u64
    }
}
