//! What a ray asks an accelerator besides the ray itself: the range of
//! distances to search, where a walk may start, and, for an eye ray, what
//! its pixel is known to see of the tree. pbrt's `Intersect`/`IntersectP`
//! take a ray and a `tMax`; here one small [`Query`] carries the range and
//! the hints, so every entry of [`super::Accel`] takes the same few
//! arguments. Owns those plain values; must not walk or test objects.

use super::octree::NONE;
use crate::accel::item_buffer::ItemBuffer;

/// A nearest-hit or any-hit query: hits with `range.0 < t < range.1`. The
/// hints change which leaves a walk visits first, never the answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Query {
    /// Hits with `range.0 < t < range.1` count.
    pub range: (f64, f64),
    /// A leaf to try first as the walk's start leaf (a [`super::Leaves`] of
    /// an earlier walk from near there), or [`NONE`].
    pub hint: u32,
}

impl Query {
    /// Hits with `tmin < t < tmax`, no hints.
    #[inline]
    pub const fn new(tmin: f64, tmax: f64) -> Query {
        Query {
            range: (tmin, tmax),
            hint: NONE,
        }
    }

    /// This query with start leaf `hint` (or [`NONE`]).
    #[inline]
    pub const fn from_leaf(self, hint: u32) -> Query {
        Query { hint, ..self }
    }
}

/// What an eye ray's pixel is known to see of an accelerator's tree (from
/// [`crate::accel::outline`] or [`crate::accel::item_buffer`]); every answer gives the
/// same hit as a walk from the eye.
#[derive(Debug, Clone, Copy)]
pub enum Sight<'a> {
    /// Nothing known: the walk starts at the eye.
    Anywhere,
    /// Nothing the tree holds nearer than this distance: the walk starts there.
    Beyond(f64),
    /// Nothing the tree holds: only the objects kept apart from it are tested.
    Apart,
    /// Nothing the tree holds but what pixel `(i, j)` lists in this item
    /// buffer (of the same camera, from [`super::Accel::items`]): those are
    /// tested, nearest first, with no walk.
    Listed(&'a ItemBuffer, u32, u32),
}
