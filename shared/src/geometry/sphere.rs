//! The sphere (NFF `s cx cy cz r`): numerically stable ray intersection.
//! Must not shade.

use super::{Aabb, Ray};
use glam::DVec3;

/// A sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre.
    pub center: DVec3,
    /// Radius (> 0).
    pub radius: f64,
    radius2: f64,
}

impl Sphere {
    /// A sphere; `None` when the radius is zero or not finite (degenerate).
    pub fn new(center: DVec3, radius: f64) -> Option<Self> {
        (radius > 0.0 && radius.is_finite()).then_some(Sphere {
            center,
            radius,
            radius2: radius * radius,
        })
    }

    /// The same sphere moved by `by`.
    pub fn translated(&self, by: DVec3) -> Sphere {
        Sphere {
            center: self.center + by,
            ..*self
        }
    }

    /// Bounding box.
    pub fn bounds(&self) -> Aabb {
        Aabb::new(self.center - self.radius, self.center + self.radius)
    }

    /// Nearest distance `t` in `(tmin, tmax)` where the ray meets the surface.
    ///
    /// The quadratic `t^2 - 2bt + c = 0` (unit direction) is solved in the
    /// forms of Haines et al. (Ray Tracing Gems ch. 7), which keep their
    /// precision for huge spheres, tiny spheres, and far-away rays:
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmin: f64, tmax: f64) -> Option<f64> {
        intersect_sphere(self.center, self.radius2, ray, tmin, tmax)
    }

    /// Squared radius.
    #[inline]
    pub fn radius2(&self) -> f64 {
        self.radius2
    }

    /// Outward unit normal at surface point `p`.
    #[inline]
    pub fn normal(&self, p: DVec3) -> DVec3 {
        (p - self.center) / self.radius
    }
}

/// The sphere test of [`Sphere::intersect`] on its raw data (centre, squared
/// radius), for accelerators that store spheres compactly; the shape itself
/// calls it, so every caller gets bit-identical `t`.
#[inline]
pub fn intersect_sphere(
    center: DVec3,
    radius2: f64,
    ray: &Ray,
    tmin: f64,
    tmax: f64,
) -> Option<f64> {
    // 1. f: centre to origin; b: distance along the ray to the closest approach.
    let f = ray.origin - center;
    let b = -f.dot(ray.dir);
    // 2. Discriminant from the closest-approach vector, not b^2 - c,
    //    which cancels catastrophically when the ray passes far away.
    let closest = f + ray.dir * b;
    let disc = radius2 - closest.length_squared();
    if disc < 0.0 {
        return None;
    }
    // 3. The root of larger magnitude without cancellation, the other from
    //    the product of the roots (= c).
    let c = f.length_squared() - radius2;
    let q = b + disc.sqrt().copysign(b);
    let (t0, t1) = if q == 0.0 { (0.0, 0.0) } else { (c / q, q) };
    let (near, far) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
    // 4. The nearest root inside the interval.
    if near > tmin && near < tmax {
        Some(near)
    } else if far > tmin && far < tmax {
        Some(far)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(c: [f64; 3], r: f64) -> Sphere {
        Sphere::new(DVec3::from(c), r).unwrap()
    }

    #[test]
    fn ray_from_outside_hits_the_near_side() {
        let r = Ray::new(DVec3::new(0.0, 0.0, -5.0), DVec3::Z);
        assert_eq!(
            s([0.0; 3], 1.0).intersect(&r, 0.0, f64::INFINITY),
            Some(4.0)
        );
    }

    #[test]
    fn ray_from_inside_hits_the_far_side() {
        let r = Ray::new(DVec3::ZERO, DVec3::Y);
        let t = s([0.0; 3], 2.0).intersect(&r, 0.0, f64::INFINITY).unwrap();
        assert!((t - 2.0).abs() < 1e-15);
    }

    #[test]
    fn tangent_ray_grazes_and_near_miss_misses() {
        let sph = s([0.0; 3], 1.0);
        let tangent = Ray::new(DVec3::new(-5.0, 1.0, 0.0), DVec3::X);
        let t = sph.intersect(&tangent, 0.0, f64::INFINITY).unwrap();
        assert!((t - 5.0).abs() < 1e-7);
        let miss = Ray::new(DVec3::new(-5.0, 1.0 + 1e-9, 0.0), DVec3::X);
        assert!(sph.intersect(&miss, 0.0, f64::INFINITY).is_none());
    }

    #[test]
    fn huge_ground_sphere_is_hit_at_the_right_height() {
        // A radius-1e6 sphere whose top is the plane y = 0.
        let ground = s([0.0, -1e6, 0.0], 1e6);
        let r = Ray::new(DVec3::new(3.0, 2.0, 0.0), -DVec3::Y);
        let t = ground.intersect(&r, 0.0, f64::INFINITY).unwrap();
        assert!(
            (t - (2.0 + 1e6 - (1e12f64 - 9.0).sqrt())).abs() < 1e-9,
            "t = {t}"
        );
    }

    #[test]
    fn tiny_sphere_far_away_is_hit() {
        let tiny = s([0.0, 0.0, 1000.0], 1e-6);
        let r = Ray::new(DVec3::ZERO, DVec3::Z);
        let t = tiny.intersect(&r, 0.0, f64::INFINITY).unwrap();
        assert!((t - (1000.0 - 1e-6)).abs() < 1e-12);
    }

    #[test]
    fn interval_bounds_are_respected() {
        let r = Ray::new(DVec3::new(0.0, 0.0, -5.0), DVec3::Z);
        let sph = s([0.0; 3], 1.0);
        assert_eq!(sph.intersect(&r, 4.5, f64::INFINITY), Some(6.0));
        assert_eq!(sph.intersect(&r, 0.0, 3.0), None);
    }
}
