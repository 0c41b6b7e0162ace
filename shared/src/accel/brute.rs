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
        let mut best: Option<Hit> = None;
        let mut far = tmax;
        for (i, obj) in objects.iter().enumerate() {
            if let Some(s) = test_object(obj, ray, tmin, far, c) {
                far = s.t;
                best = Some(Hit {
                    t: s.t,
                    object: i as u32,
                    surface: s,
                });
            }
        }
        best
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
        objects
            .iter()
            .position(|o| test_object(o, ray, tmin, tmax, c).is_some())
            .map(|i| i as u32)
    }
}
