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
}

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
}
