//! Mailboxing without hashing: a per-thread stamp per object, and a per-thread
//! ray counter. An object spanning several voxels is tested once per ray: its
//! stamp equals the current ray's number once tested. The accelerator is
//! shared read-only across rayon threads, so the stamps live in thread-local
//! scratch. Owns the stamps; must not test objects.

use std::cell::RefCell;

/// Stamps of one thread.
#[derive(Debug, Default)]
pub struct Mailbox {
    stamps: Vec<u32>,
    ray: u32,
}

impl Mailbox {
    /// Start a new ray over `objects` objects.
    #[inline]
    pub fn begin(&mut self, objects: usize) {
        if self.stamps.len() < objects {
            self.stamps.resize(objects, 0);
        }
        self.ray = self.ray.wrapping_add(1);
        if self.ray == 0 {
            // The counter wrapped: old stamps could now collide, forget them.
            self.stamps.fill(0);
            self.ray = 1;
        }
    }

    /// True when object `j` was already tested by this ray; marks it tested.
    #[inline]
    pub fn seen(&mut self, j: u32) -> bool {
        let s = &mut self.stamps[j as usize];
        let seen = *s == self.ray;
        *s = self.ray;
        seen
    }
}

thread_local! {
    static MAILBOX: RefCell<Mailbox> = RefCell::new(Mailbox::default());
}

/// Run `f` with this thread's mailbox, started for a new ray over `objects` objects.
#[inline]
pub fn with<R>(objects: usize, f: impl FnOnce(&mut Mailbox) -> R) -> R {
    MAILBOX.with(|m| {
        let mut m = m.borrow_mut();
        m.begin(objects);
        f(&mut m)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_ray_sees_each_object_once() {
        let mut m = Mailbox::default();
        m.begin(3);
        assert!(!m.seen(1));
        assert!(m.seen(1));
        m.begin(3);
        assert!(!m.seen(1));
    }

    #[test]
    fn wrapping_the_ray_counter_forgets_old_stamps() {
        let mut m = Mailbox {
            stamps: vec![1, 0],
            ray: u32::MAX,
        };
        m.begin(2);
        assert_eq!(m.ray, 1);
        assert!(!m.seen(0));
    }
}
