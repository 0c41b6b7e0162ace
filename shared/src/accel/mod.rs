//! Acceleration structures: which objects a ray is tested against. The closed
//! set of accelerators is the [`Accel`] enum; every one answers the nearest
//! hit ([`Accel::intersect`]) and any hit before a distance
//! ([`Accel::occluded`], for shadow rays). Owns traversal and its counters;
//! must not shade or change geometry.

mod brute;

pub use brute::Brute;

use crate::counters::Counters;
use crate::geometry::{Ray, ShapeKind, SurfaceHit};
use crate::scene::{Object, Scene};
use serde::{Deserialize, Serialize};

/// The nearest hit of a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray.
    pub t: f64,
    /// Index of the object hit.
    pub object: u32,
    /// Shape-specific surface parameters (triangle barycentrics).
    pub surface: SurfaceHit,
}

/// Which accelerator to build (the `--accel` flag).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AccelKind {
    /// Choose from the scene.
    #[default]
    Auto,
    /// Test every object (the oracle).
    Brute,
}

impl AccelKind {
    /// Every accepted name, for help and error messages.
    pub const NAMES: &'static [&'static str] = &["auto", "brute"];
}

impl std::fmt::Display for AccelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            AccelKind::Auto => "auto",
            AccelKind::Brute => "brute",
        })
    }
}

impl std::str::FromStr for AccelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(AccelKind::Auto),
            "brute" => Ok(AccelKind::Brute),
            _ => Err(format!(
                "unknown accelerator `{s}`: expected one of {}",
                AccelKind::NAMES.join(", ")
            )),
        }
    }
}

/// A built accelerator over a scene's objects.
#[derive(Debug, Clone)]
pub enum Accel {
    /// Every object, every ray.
    Brute(Brute),
}

impl Accel {
    /// Build the accelerator `kind` asks for over `scene`.
    pub fn build(scene: &Scene, kind: AccelKind) -> Accel {
        match kind {
            AccelKind::Auto | AccelKind::Brute => Accel::Brute(Brute::new(scene)),
        }
    }

    /// Short name of what was built (for `--stats`).
    pub fn name(&self) -> &'static str {
        match self {
            Accel::Brute(_) => "brute",
        }
    }

    /// Build statistics (name, value) for `--stats`: nodes, leaves, depth, memory.
    pub fn build_stats(&self) -> Vec<(&'static str, String)> {
        match self {
            Accel::Brute(_) => Vec::new(),
        }
    }

    /// Nearest hit with `tmin < t < tmax`.
    #[inline]
    pub fn intersect(
        &self,
        objects: &[Object],
        ray: &Ray,
        tmin: f64,
        tmax: f64,
        c: &mut Counters,
    ) -> Option<Hit> {
        match self {
            Accel::Brute(b) => b.intersect(objects, ray, tmin, tmax, c),
        }
    }

    /// True when anything is hit with `tmin < t < tmax` (stops at the first).
    #[inline]
    pub fn occluded(
        &self,
        objects: &[Object],
        ray: &Ray,
        tmin: f64,
        tmax: f64,
        c: &mut Counters,
    ) -> bool {
        match self {
            Accel::Brute(b) => b.occluded(objects, ray, tmin, tmax, c),
        }
    }
}

/// Test one object, counting the test by shape. Every accelerator tests
/// objects through here, so counts are comparable across accelerators.
#[inline]
pub fn test_object(
    obj: &Object,
    ray: &Ray,
    tmin: f64,
    tmax: f64,
    c: &mut Counters,
) -> Option<SurfaceHit> {
    match obj.shape.kind() {
        ShapeKind::Sphere => c.tests_sphere += 1,
        ShapeKind::Triangle => c.tests_triangle += 1,
        ShapeKind::Polygon => c.tests_polygon += 1,
        ShapeKind::Cone => c.tests_cone += 1,
    }
    obj.shape.intersect(ray, tmin, tmax)
}
