//! The closed set of shapes, dispatched without virtual calls: intersection,
//! bounds and surface normals for any object. Must not shade.

use super::{Aabb, Cone, Polygon, Ray, Sphere, Triangle};
use glam::DVec3;

/// Any renderable shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// NFF `s`.
    Sphere(Sphere),
    /// NFF `p 3` / `pp 3`.
    Triangle(Triangle),
    /// NFF `p n` / `pp n`, n > 3.
    Polygon(Polygon),
    /// NFF `c`.
    Cone(Cone),
}

/// Which kind a shape is (for counters by shape).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShapeKind {
    /// Sphere.
    Sphere,
    /// Triangle.
    Triangle,
    /// Polygon with more than 3 vertices.
    Polygon,
    /// Cone or cylinder.
    Cone,
}

/// Where a ray meets a shape: distance and the barycentrics (triangles only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Distance along the ray.
    pub t: f64,
    /// Barycentric of vertex 1 (triangles), else 0.
    pub u: f64,
    /// Barycentric of vertex 2 (triangles), else 0.
    pub v: f64,
}

impl Shape {
    /// The shape's kind.
    pub fn kind(&self) -> ShapeKind {
        match self {
            Shape::Sphere(_) => ShapeKind::Sphere,
            Shape::Triangle(_) => ShapeKind::Triangle,
            Shape::Polygon(_) => ShapeKind::Polygon,
            Shape::Cone(_) => ShapeKind::Cone,
        }
    }

    /// Bounding box.
    pub fn bounds(&self) -> Aabb {
        match self {
            Shape::Sphere(s) => s.bounds(),
            Shape::Triangle(t) => t.bounds(),
            Shape::Polygon(p) => p.bounds(),
            Shape::Cone(c) => c.bounds(),
        }
    }

    /// Largest coordinate magnitude the shape's hit points are computed from
    /// (their rounding error scales with it; see [`super::offset_origin`]).
    #[inline]
    pub fn magnitude(&self) -> f64 {
        match self {
            Shape::Sphere(s) => s.center.abs().max_element() + s.radius,
            Shape::Triangle(t) => t.v[0]
                .abs()
                .max(t.v[1].abs())
                .max(t.v[2].abs())
                .max_element(),
            Shape::Polygon(p) => p.magnitude,
            Shape::Cone(c) => {
                c.base.abs().max(c.apex.abs()).max_element() + c.base_radius.max(c.apex_radius)
            }
        }
    }

    /// The same shape moved by `by`.
    pub fn translated(&self, by: DVec3) -> Shape {
        match self {
            Shape::Sphere(s) => Shape::Sphere(s.translated(by)),
            Shape::Triangle(t) => Shape::Triangle(Triangle {
                v: t.v.map(|p| p + by),
                ..t.clone()
            }),
            Shape::Polygon(p) => p.translated(by),
            Shape::Cone(c) => Shape::Cone(c.translated(by)),
        }
    }

    /// Nearest hit with `tmin < t < tmax`.
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmin: f64, tmax: f64) -> Option<SurfaceHit> {
        let only_t = |t: f64| SurfaceHit { t, u: 0.0, v: 0.0 };
        match self {
            Shape::Sphere(s) => s.intersect(ray, tmin, tmax).map(only_t),
            Shape::Triangle(tri) => {
                tri.intersect(ray, tmin, tmax)
                    .map(|(t, u, v)| SurfaceHit { t, u, v })
            }
            Shape::Polygon(p) => p.intersect(ray, tmin, tmax).map(only_t),
            Shape::Cone(c) => c.intersect(ray, tmin, tmax).map(only_t),
        }
    }

    /// Unit normals at a hit: (geometric, outward or front side; shading,
    /// interpolated for patches). Neither is flipped toward the ray here.
    pub fn normals(&self, p: DVec3, hit: &SurfaceHit) -> (DVec3, DVec3) {
        match self {
            Shape::Sphere(s) => {
                let n = s.normal(p);
                (n, n)
            }
            Shape::Triangle(t) => (t.normal, t.shading_normal(hit.u, hit.v)),
            Shape::Polygon(poly) => (poly.normal, poly.shading_normal(p)),
            Shape::Cone(c) => {
                let n = c.normal(p);
                (n, n)
            }
        }
    }
}
