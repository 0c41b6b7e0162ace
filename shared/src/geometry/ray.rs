//! Rays and the one place secondary-ray origins are offset off a surface.
//! Must not know shapes.

use glam::DVec3;

/// A ray `origin + t * dir`, `dir` of unit length (so `t` is a distance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Start point.
    pub origin: DVec3,
    /// Unit direction.
    pub dir: DVec3,
}

impl Ray {
    /// A ray from `origin` along `dir` (normalised here).
    pub fn new(origin: DVec3, dir: DVec3) -> Self {
        Ray {
            origin,
            dir: dir.normalize(),
        }
    }

    /// The point at distance `t`.
    #[inline]
    pub fn at(&self, t: f64) -> DVec3 {
        self.origin + self.dir * t
    }
}

/// Relative size of the offset that lifts a secondary ray off its surface.
/// Intersection points computed in f64 are off their surface by a few ulps of
/// their coordinates' magnitude (~1e-16 relative); 2^-32 (2.3e-10) clears that
/// by six orders of magnitude and stays far below any feature size we render.
const OFFSET_RELATIVE: f64 = 1.0 / 4_294_967_296.0;
/// Absolute floor of the offset, for hit points at (or very near) the origin.
const OFFSET_ABSOLUTE: f64 = 1e-300;

/// Move a hit point `p` off its surface, to the side of geometric normal `n`
/// that direction `dir` leaves towards. The offset scales with the magnitude
/// of `p` (Waechter and Binder, Ray Tracing Gems ch. 6), so a scene gives the
/// same image wherever it sits and at whatever scale; `surface_magnitude`
/// (from [`crate::geometry::Shape::magnitude`]) raises it where the surface
/// itself is only known to the precision of larger numbers (a point near the
/// origin on a radius-1e6 sphere is on it only to within ulps of 1e6).
#[inline]
pub fn offset_origin(p: DVec3, n: DVec3, dir: DVec3, surface_magnitude: f64) -> DVec3 {
    let scale = p.abs().max_element().max(surface_magnitude) * OFFSET_RELATIVE + OFFSET_ABSOLUTE;
    let side = if n.dot(dir) >= 0.0 { n } else { -n };
    p + side * scale
}
