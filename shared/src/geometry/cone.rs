//! The open cone or cylinder (NFF `c bx by bz br ax ay az ar`): a frustum
//! between two circles, no end caps. Must not shade.

use super::{Aabb, Ray};
use glam::DVec3;

/// An open cone frustum (a cylinder when the radii are equal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cone {
    /// Base centre.
    pub base: DVec3,
    /// Base radius.
    pub base_radius: f64,
    /// Apex (top) centre.
    pub apex: DVec3,
    /// Apex radius.
    pub apex_radius: f64,
    /// Unit axis from base to apex.
    axis: DVec3,
    /// Distance from base to apex.
    height: f64,
    /// Radius change per unit of height.
    slope: f64,
    /// Centre of the bounding sphere (midway between the end centres).
    bound_center: DVec3,
    /// Squared radius of the bounding sphere (to the farther rim), enlarged
    /// by [`BOUND_MARGIN`].
    bound_r2: f64,
}

/// Relative enlargement of the squared bounding radius for the miss pre-test:
/// the pre-test only ever rejects rays that miss the cone by far more than
/// any rounding error, so it never changes a result of the full test.
const BOUND_MARGIN: f64 = 1e-6;
/// Margin of the pre-test in units of the squared origin-to-centre distance:
/// the closest-approach vector of a far origin is a difference of large
/// numbers, off by ~1e-16 of that distance; 1e-15 of its square covers any
/// such error at a bounding radius ~1e-6 of the distance and beyond.
const BOUND_FAR: f64 = 1e-15;

/// Squared bounding radius of a frustum of height `h` with end radii `rb`, `ra`:
/// every surface point is within `sqrt((h/2)^2 + max(rb, ra)^2)` of the
/// midpoint (distance to the midpoint is convex along a ruling line, so an end
/// rim is farthest).
fn bound_r2(h: f64, rb: f64, ra: f64) -> f64 {
    let r = rb.max(ra);
    ((0.5 * h) * (0.5 * h) + r * r) * (1.0 + BOUND_MARGIN)
}

impl Cone {
    /// A cone; `None` when the ends coincide or both radii are zero.
    pub fn new(base: DVec3, base_radius: f64, apex: DVec3, apex_radius: f64) -> Option<Self> {
        let h = (apex - base).length();
        if h.is_nan() || h <= 0.0 || (base_radius <= 0.0 && apex_radius <= 0.0) {
            return None;
        }
        Some(Cone {
            base,
            base_radius,
            apex,
            apex_radius,
            axis: (apex - base) / h,
            height: h,
            slope: (apex_radius - base_radius) / h,
            bound_center: (base + apex) * 0.5,
            bound_r2: bound_r2(h, base_radius, apex_radius),
        })
    }

    /// The same cone moved by `by`.
    pub fn translated(&self, by: DVec3) -> Cone {
        Cone {
            base: self.base + by,
            apex: self.apex + by,
            bound_center: (self.base + by + self.apex + by) * 0.5,
            ..*self
        }
    }

    /// Bounding box of the two end circles.
    pub fn bounds(&self) -> Aabb {
        // A circle of radius r about axis w reaches r * sqrt(1 - w_a^2) along axis a.
        let reach = (DVec3::ONE - self.axis * self.axis)
            .max(DVec3::ZERO)
            .powf(0.5);
        let b = Aabb::new(
            self.base - reach * self.base_radius,
            self.base + reach * self.base_radius,
        );
        b.union(&Aabb::new(
            self.apex - reach * self.apex_radius,
            self.apex + reach * self.apex_radius,
        ))
    }

    /// Nearest hit in `(tmin, tmax)` on the side surface between the ends.
    /// The cheap pre-test inlines into callers; the quadratic is one call.
    #[inline(always)]
    pub fn intersect(&self, ray: &Ray, tmin: f64, tmax: f64) -> Option<f64> {
        // 0. Lines that pass well outside the bounding sphere miss (a quarter
        //    of the full test; most rays a leaf lists a cone for miss it).
        //    Squared line distance = |f x d|^2 / |d|^2, compared without a division.
        let f = ray.origin - self.bound_center;
        let dd = ray.dir.length_squared();
        let far = (self.bound_r2 + BOUND_FAR * f.length_squared()) * dd;
        if f.cross(ray.dir).length_squared() > far {
            return None;
        }
        self.intersect_surface(ray, tmin, tmax)
    }

    /// [`Cone::intersect`] past the pre-test: the quadratic and the ends.
    #[inline(never)]
    fn intersect_surface(&self, ray: &Ray, tmin: f64, tmax: f64) -> Option<f64> {
        // 1. Split origin and direction into parts along and across the axis.
        let w = self.axis;
        let oc = ray.origin - self.base;
        let (ow, dw) = (oc.dot(w), ray.dir.dot(w));
        let (o_perp, d_perp) = (oc - w * ow, ray.dir - w * dw);
        // 2. Surface: |perp|^2 = r(s)^2 with r(s) = base_radius + slope * s.
        let k = self.slope;
        let r0 = self.base_radius + k * ow;
        let a = d_perp.length_squared() - k * k * dw * dw;
        let half_b = o_perp.dot(d_perp) - k * dw * r0;
        let c = o_perp.length_squared() - r0 * r0;
        // 3. Roots, stable form; a == 0 (ray parallel to a ruling line) is linear.
        let (t0, t1) = if a == 0.0 {
            if half_b == 0.0 {
                return None;
            }
            let t = -c / (2.0 * half_b);
            (t, t)
        } else {
            let disc = half_b * half_b - a * c;
            if disc < 0.0 {
                return None;
            }
            let q = -(half_b + disc.sqrt().copysign(half_b));
            let (x, y) = (q / a, if q == 0.0 { 0.0 } else { c / q });
            if x <= y { (x, y) } else { (y, x) }
        };
        // 4. The nearest root within the interval, between the ends, on the
        //    real nappe (radius >= 0, not the mirrored double cone).
        [t0, t1].into_iter().find(|&t| {
            let s = ow + t * dw;
            t > tmin && t < tmax && (0.0..=self.height).contains(&s) && r0 + k * t * dw >= 0.0
        })
    }

    /// Outward unit normal at surface point `p`: the gradient of
    /// `|perp|^2 - r(s)^2`, i.e. `perp - r(s) * slope * axis`.
    pub fn normal(&self, p: DVec3) -> DVec3 {
        let q = p - self.base;
        let s = q.dot(self.axis);
        let perp = q - self.axis * s;
        let r = self.base_radius + self.slope * s;
        (perp - self.axis * (r * self.slope))
            .try_normalize()
            .unwrap_or(self.axis)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_side_hit_and_open_ends() {
        let c = Cone::new(DVec3::ZERO, 1.0, DVec3::new(0.0, 0.0, 2.0), 1.0).unwrap();
        let side = Ray::new(DVec3::new(-5.0, 0.0, 1.0), DVec3::X);
        let t = c.intersect(&side, 0.0, f64::INFINITY).unwrap();
        assert!((t - 4.0).abs() < 1e-12);
        assert!((c.normal(side.at(t)) - -DVec3::X).length() < 1e-12);
        // Along the axis the open cylinder shows nothing.
        let axial = Ray::new(DVec3::new(0.0, 0.0, -5.0), DVec3::Z);
        assert!(c.intersect(&axial, 0.0, f64::INFINITY).is_none());
        // Above the top it misses.
        let above = Ray::new(DVec3::new(-5.0, 0.0, 2.5), DVec3::X);
        assert!(c.intersect(&above, 0.0, f64::INFINITY).is_none());
    }

    #[test]
    fn cone_radius_shrinks_toward_the_apex() {
        let c = Cone::new(DVec3::ZERO, 1.0, DVec3::new(0.0, 0.0, 1.0), 0.0).unwrap();
        let r = Ray::new(DVec3::new(-5.0, 0.0, 0.5), DVec3::X);
        let t = c.intersect(&r, 0.0, f64::INFINITY).unwrap();
        assert!((t - 4.5).abs() < 1e-12, "t = {t}");
        // The outward normal tilts up, away from the axis.
        let n = c.normal(r.at(t));
        let expect = DVec3::new(-1.0, 0.0, 1.0).normalize();
        assert!((n - expect).length() < 1e-12, "n = {n}");
    }

    #[test]
    fn mirrored_nappe_is_not_hit() {
        // Past the apex, the double cone's other nappe is not part of the frustum.
        let c = Cone::new(DVec3::ZERO, 1.0, DVec3::new(0.0, 0.0, 1.0), 0.0).unwrap();
        let r = Ray::new(DVec3::new(-5.0, 0.0, 1.5), DVec3::X);
        assert!(c.intersect(&r, 0.0, f64::INFINITY).is_none());
    }

    #[test]
    fn bounds_hold_the_rims() {
        let c = Cone::new(DVec3::ZERO, 1.0, DVec3::new(0.0, 0.0, 2.0), 0.5).unwrap();
        let b = c.bounds();
        assert!((b.min - DVec3::new(-1.0, -1.0, 0.0)).length() < 1e-12);
        assert!((b.max - DVec3::new(1.0, 1.0, 2.0)).length() < 1e-12);
    }
}
