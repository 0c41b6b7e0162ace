//! Brute force: every ray against every object. The oracle every other
//! accelerator must agree with. Must not shade.

use super::{Hit, test_object};
use crate::counters::Counters;
use crate::geometry::Ray;
use crate::scene::{Object, Scene};

/// Brute-force "accelerator" (holds nothing).
#[derive(Debug, Clone, Default)]
pub struct Brute;

impl Brute {
    /// Build over a scene (nothing to build).
    pub fn new(_scene: &Scene) -> Self {
        Brute
    }

    /// Nearest hit; ties keep the lowest object index.
    pub fn intersect(
        &self,
        objects: &[Object],
        ray: &Ray,
        tmin: f64,
        tmax: f64,
        c: &mut Counters,
    ) -> Option<Hit> {
        nearest_of(numbered(objects), ray, (tmin, tmax), c)
    }

    /// Any hit before `tmax`.
    pub fn occluded(
        &self,
        objects: &[Object],
        ray: &Ray,
        tmin: f64,
        tmax: f64,
        c: &mut Counters,
    ) -> bool {
        self.occluder(objects, ray, tmin, tmax, c).is_some()
    }

    /// The lowest-index object hit with `tmin < t < tmax`.
    pub fn occluder(
        &self,
        objects: &[Object],
        ray: &Ray,
        tmin: f64,
        tmax: f64,
        c: &mut Counters,
    ) -> Option<u32> {
        first_of(numbered(objects), ray, (tmin, tmax), c)
    }
}

/// Every object with its index.
#[inline]
fn numbered(objects: &[Object]) -> impl Iterator<Item = (u32, &Object)> {
    objects.iter().enumerate().map(|(i, o)| (i as u32, o))
}

/// Nearest hit among `objects` (index and object, ascending) with `tmin <
/// t < tmax`; a tie keeps the first (for the octree's objects kept apart
/// too).
#[inline]
pub fn nearest_of<'a>(
    objects: impl IntoIterator<Item = (u32, &'a Object)>,
    ray: &Ray,
    (tmin, tmax): (f64, f64),
    c: &mut Counters,
) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    let mut far = tmax;
    for (j, obj) in objects {
        if let Some(s) = test_object(obj, ray, tmin, far, c) {
            far = s.t;
            best = Some(Hit {
                t: s.t,
                object: j,
                surface: s,
            });
        }
    }
    best
}

/// The first of `objects` (index and object) hit with `tmin < t < tmax`.
#[inline]
pub fn first_of<'a>(
    objects: impl IntoIterator<Item = (u32, &'a Object)>,
    ray: &Ray,
    (tmin, tmax): (f64, f64),
    c: &mut Counters,
) -> Option<u32> {
    objects
        .into_iter()
        .find(|&(_, o)| test_object(o, ray, tmin, tmax, c).is_some())
        .map(|(j, _)| j)
}
