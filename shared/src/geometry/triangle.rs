//! The triangle, the fast path of NFF `p 3` and `pp 3`: Moller-Trumbore
//! intersection with barycentrics for interpolated patch normals.
//! Must not shade.

use super::{Aabb, Ray};
use glam::DVec3;

/// A triangle with optional per-vertex shading normals (from `pp`).
#[derive(Debug, Clone, PartialEq)]
pub struct Triangle {
    /// First vertex.
    pub v0: DVec3,
    /// `v1 - v0`.
    pub e1: DVec3,
    /// `v2 - v0`.
    pub e2: DVec3,
    /// Unit geometric normal, front side (counter-clockwise winding).
    pub normal: DVec3,
    /// Unit vertex normals for smooth shading, if a patch.
    pub vertex_normals: Option<[DVec3; 3]>,
}

impl Triangle {
    /// A triangle; `None` when it has (relatively) zero area.
    pub fn new(v: [DVec3; 3], vertex_normals: Option<[DVec3; 3]>) -> Option<Self> {
        let e1 = v[1] - v[0];
        let e2 = v[2] - v[0];
        let n = e1.cross(e2);
        // Zero area: the cross product vanishes against the edge lengths.
        if n.length_squared().is_nan()
            || n.length_squared() <= 1e-24 * e1.length_squared() * e2.length_squared()
        {
            return None;
        }
        let normal = n.normalize();
        let vertex_normals =
            vertex_normals.map(|ns| ns.map(|m| m.try_normalize().unwrap_or(normal)));
        Some(Triangle {
            v0: v[0],
            e1,
            e2,
            normal,
            vertex_normals,
        })
    }

    /// The three vertices.
    pub fn vertices(&self) -> [DVec3; 3] {
        [self.v0, self.v0 + self.e1, self.v0 + self.e2]
    }

    /// Bounding box.
    pub fn bounds(&self) -> Aabb {
        let [a, b, c] = self.vertices();
        Aabb::new(a.min(b).min(c), a.max(b).max(c))
    }

    /// Nearest hit in `(tmin, tmax)` with barycentrics `(u, v)` of `v1`, `v2`.
    /// Edges are inclusive, so a ray through a shared edge hits a neighbour.
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmin: f64, tmax: f64) -> Option<(f64, f64, f64)> {
        // 1. Determinant of the system; zero means the ray is parallel (edge-on).
        let p = ray.dir.cross(self.e2);
        let det = self.e1.dot(p);
        if det == 0.0 {
            return None;
        }
        let inv = 1.0 / det;
        // 2. Barycentric u, then v, each rejected as soon as it is outside.
        let s = ray.origin - self.v0;
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = s.cross(self.e1);
        let v = ray.dir.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        // 3. Distance along the ray.
        let t = self.e2.dot(q) * inv;
        (t > tmin && t < tmax).then_some((t, u, v))
    }

    /// Shading normal at barycentrics `(u, v)`: interpolated for patches.
    #[inline]
    pub fn shading_normal(&self, u: f64, v: f64) -> DVec3 {
        match &self.vertex_normals {
            None => self.normal,
            Some([n0, n1, n2]) => (*n0 * (1.0 - u - v) + *n1 * u + *n2 * v)
                .try_normalize()
                .unwrap_or(self.normal),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> Triangle {
        Triangle::new([DVec3::ZERO, DVec3::X, DVec3::Y], None).unwrap()
    }

    #[test]
    fn hit_inside_with_barycentrics() {
        let r = Ray::new(DVec3::new(0.25, 0.5, 1.0), -DVec3::Z);
        let (t, u, v) = tri().intersect(&r, 0.0, f64::INFINITY).unwrap();
        assert_eq!((t, u, v), (1.0, 0.25, 0.5));
    }

    #[test]
    fn edge_on_and_outside_rays_miss() {
        let edge_on = Ray::new(DVec3::new(-1.0, 0.2, 0.0), DVec3::X);
        assert!(tri().intersect(&edge_on, 0.0, f64::INFINITY).is_none());
        let outside = Ray::new(DVec3::new(0.8, 0.8, 1.0), -DVec3::Z);
        assert!(tri().intersect(&outside, 0.0, f64::INFINITY).is_none());
    }

    #[test]
    fn shared_edge_is_hit_by_both_sides() {
        let other = Triangle::new([DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y], None).unwrap();
        let r = Ray::new(DVec3::new(0.5, 0.5, 1.0), -DVec3::Z);
        assert!(tri().intersect(&r, 0.0, f64::INFINITY).is_some());
        assert!(other.intersect(&r, 0.0, f64::INFINITY).is_some());
    }

    #[test]
    fn collinear_triangle_is_degenerate() {
        assert!(Triangle::new([DVec3::ZERO, DVec3::X, DVec3::X * 2.0], None).is_none());
    }
}
