//! The general polygon (NFF `p n ...` and `pp n ...` with n > 3, concave ones
//! included): plane hit, then the thesis' crossing-count (Jordan curve) test in
//! the projection that drops the normal's largest axis. Triangles are routed
//! to the faster [`Triangle`]. Must not shade.

use super::{Aabb, Ray, Shape, Triangle};
use glam::{DVec2, DVec3};

/// A planar polygon of any vertex count, convex or not.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    /// Vertices, counter-clockwise seen from the front.
    pub vertices: Vec<DVec3>,
    /// Unit plane normal (front side), from Newell's method.
    pub normal: DVec3,
    /// Plane offset: points `p` on the plane satisfy `normal . p + d = 0`.
    pub d: f64,
    /// Vertex normals for smooth shading, if a patch.
    pub vertex_normals: Option<Vec<DVec3>>,
    /// Largest absolute vertex coordinate.
    pub magnitude: f64,
    /// The two axes kept by the projection.
    axes: (usize, usize),
    /// Vertices projected on `axes`.
    projected: Vec<DVec2>,
    /// Bounds of `projected`, grown (see [`window`]).
    window: Window,
}

/// The projected vertices' bounds grown by a margin: `[u_min, u_max,
/// v_min, v_max]`. A hit point outside them is outside the polygon for the
/// crossing test too (see [`window`]), so the test can stop before its loop.
pub type Window = [f64; 4];

/// Relative margin of a [`Window`]: beyond it every vertex differs from the
/// point by far more than the rounding of the crossing abscissa.
const WINDOW_MARGIN: f64 = 1e-9;

/// The [`Window`] of projected vertices. Outside it the crossing test
/// answers "outside" by itself: past `v_max` or before `v_min` no edge
/// changes side of the U axis; past `u_max` every crossing abscissa is a
/// rounded mix of negative numbers, each at least the margin below zero, so
/// none counts; before `u_min` every crossing counts, and a closed polygon
/// changes side an even number of times.
pub fn window(projected: &[DVec2]) -> Window {
    let mut w = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for q in projected {
        w = [w[0].min(q.x), w[1].max(q.x), w[2].min(q.y), w[3].max(q.y)];
    }
    let m = WINDOW_MARGIN * ((w[1] - w[0]) + (w[3] - w[2])) + f64::MIN_POSITIVE;
    [w[0] - m, w[1] + m, w[2] - m, w[3] + m]
}

impl Polygon {
    /// The shape for an NFF polygon: a [`Triangle`] for 3 vertices, else a
    /// [`Polygon`]; `None` for zero-area (or collinear) input.
    pub fn shape(vertices: Vec<DVec3>, vertex_normals: Option<Vec<DVec3>>) -> Option<Shape> {
        if vertices.len() == 3 {
            let ns = vertex_normals.map(|n| [n[0], n[1], n[2]]);
            return Triangle::new([vertices[0], vertices[1], vertices[2]], ns).map(Shape::Triangle);
        }
        // Newell's normal: robust for concave polygons and collinear leading vertices.
        let mut n = DVec3::ZERO;
        let mut perimeter2 = 0.0;
        for (i, a) in vertices.iter().enumerate() {
            let b = vertices[(i + 1) % vertices.len()];
            n += DVec3::new(
                (a.y - b.y) * (a.z + b.z),
                (a.z - b.z) * (a.x + b.x),
                (a.x - b.x) * (a.y + b.y),
            );
            perimeter2 += (b - *a).length_squared();
        }
        if n.length_squared().is_nan() || n.length_squared() <= 1e-24 * perimeter2 * perimeter2 {
            return None;
        }
        let normal = n.normalize();
        let d = -normal.dot(vertices.iter().copied().sum::<DVec3>() / vertices.len() as f64);
        let drop = normal.abs().max_position();
        let axes = ((drop + 1) % 3, (drop + 2) % 3);
        let projected: Vec<DVec2> = vertices
            .iter()
            .map(|v| DVec2::new(v[axes.0], v[axes.1]))
            .collect();
        let window = window(&projected);
        let vertex_normals = vertex_normals.map(|ns| {
            ns.into_iter()
                .map(|m| m.try_normalize().unwrap_or(normal))
                .collect()
        });
        let magnitude = vertices
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0, f64::max);
        Some(Shape::Polygon(Polygon {
            vertices,
            normal,
            d,
            vertex_normals,
            magnitude,
            axes,
            projected,
            window,
        }))
    }

    /// The same polygon moved by `by` (normal kept, plane and projection redone).
    pub fn translated(&self, by: DVec3) -> Shape {
        let vertices: Vec<DVec3> = self.vertices.iter().map(|v| *v + by).collect();
        let d = self.d - self.normal.dot(by);
        let projected: Vec<DVec2> = vertices
            .iter()
            .map(|v| DVec2::new(v[self.axes.0], v[self.axes.1]))
            .collect();
        let window = window(&projected);
        let magnitude = vertices
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0, f64::max);
        Shape::Polygon(Polygon {
            vertices,
            d,
            projected,
            window,
            magnitude,
            ..self.clone()
        })
    }

    /// Bounding box.
    pub fn bounds(&self) -> Aabb {
        self.vertices
            .iter()
            .fold(Aabb::EMPTY, |b, v| b.with_point(*v))
    }

    /// Nearest hit in `(tmin, tmax)`.
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmin: f64, tmax: f64) -> Option<f64> {
        intersect_polygon(
            (self.normal, self.d),
            self.axes,
            &self.projected,
            &self.window,
            ray,
            tmin,
            tmax,
        )
    }

    /// The two axes the projection keeps.
    pub fn axes(&self) -> (usize, usize) {
        self.axes
    }

    /// Vertices projected on [`Polygon::axes`].
    pub fn projected(&self) -> &[DVec2] {
        &self.projected
    }

    /// Shading normal at `p`: interpolated over the fan triangle holding `p`
    /// for patches, the plane normal otherwise.
    pub fn shading_normal(&self, p: DVec3) -> DVec3 {
        let Some(ns) = &self.vertex_normals else {
            return self.normal;
        };
        let q = DVec2::new(p[self.axes.0], p[self.axes.1]);
        let v = &self.projected;
        for i in 1..v.len() - 1 {
            let (a, b, c) = (v[0], v[i], v[i + 1]);
            let area = (b - a).perp_dot(c - a);
            if area == 0.0 {
                continue;
            }
            let wb = (q - a).perp_dot(c - a) / area;
            let wc = (b - a).perp_dot(q - a) / area;
            let wa = 1.0 - wb - wc;
            if wa >= 0.0 && wb >= 0.0 && wc >= 0.0 {
                return (ns[0] * wa + ns[i] * wb + ns[i + 1] * wc)
                    .try_normalize()
                    .unwrap_or(self.normal);
            }
        }
        self.normal
    }
}

/// The polygon test of [`Polygon::intersect`] on its raw data (plane
/// `normal . p + d = 0`, projection `axes`, `projected` vertices), for
/// accelerators that store small polygons compactly; the shape itself calls
/// it, so every caller gets bit-identical `t`.
#[inline]
pub fn intersect_polygon(
    (normal, d): (DVec3, f64),
    axes: (usize, usize),
    projected: &[DVec2],
    window: &Window,
    ray: &Ray,
    tmin: f64,
    tmax: f64,
) -> Option<f64> {
    // 1. The plane: t = -(N.O + D) / (N.Dir); parallel rays miss.
    let denom = normal.dot(ray.dir);
    if denom == 0.0 {
        return None;
    }
    let t = -(normal.dot(ray.origin) + d) / denom;
    if !(t > tmin && t < tmax) {
        return None;
    }
    // 2. Inside test on the projection of the hit point.
    let p = ray.at(t).to_array();
    let (u, v) = (p[axes.0], p[axes.1]);
    //    Outside the window is outside (the same answer, without the loop).
    if u < window[0] || u > window[1] || v < window[2] || v > window[3] {
        return None;
    }
    contains(projected, DVec2::new(u, v)).then_some(t)
}

/// Crossing-count test: translate so `p` is the origin and count the edges
/// that cross the +U axis; a vertex on the axis counts as above it (the
/// thesis' sign holder), so no crossing is counted twice.
#[inline]
fn contains(projected: &[DVec2], p: DVec2) -> bool {
    let mut inside = false;
    let n = projected.len();
    let mut a = projected[n - 1] - p;
    let mut a_above = a.y >= 0.0;
    for q in projected {
        let b = *q - p;
        let b_above = b.y >= 0.0;
        if a_above != b_above {
            // 3. The edge crosses the U axis; where? Only the +U half counts.
            let u = a.x - a.y * (b.x - a.x) / (b.y - a.y);
            if u > 0.0 || (u == 0.0 && a.x != b.x) {
                inside = !inside;
            }
        }
        a = b;
        a_above = b_above;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    fn poly(v: &[[f64; 2]]) -> Polygon {
        match Polygon::shape(
            v.iter().map(|p| DVec3::new(p[0], p[1], 0.0)).collect(),
            None,
        ) {
            Some(Shape::Polygon(p)) => p,
            other => panic!("expected a polygon, got {other:?}"),
        }
    }

    fn down(x: f64, y: f64) -> Ray {
        Ray::new(DVec3::new(x, y, 5.0), -DVec3::Z)
    }

    #[test]
    fn concave_polygon_notch_is_outside() {
        // A "U": the notch between the prongs is not part of the polygon.
        let u = poly(&[
            [0.0, 0.0],
            [3.0, 0.0],
            [3.0, 3.0],
            [2.0, 3.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [0.0, 3.0],
        ]);
        assert!(u.intersect(&down(1.5, 2.0), 0.0, f64::INFINITY).is_none());
        assert_eq!(u.intersect(&down(0.5, 2.0), 0.0, f64::INFINITY), Some(5.0));
        assert_eq!(u.intersect(&down(2.5, 2.5), 0.0, f64::INFINITY), Some(5.0));
        assert_eq!(u.intersect(&down(1.5, 0.5), 0.0, f64::INFINITY), Some(5.0));
        assert!(u.intersect(&down(3.5, 0.5), 0.0, f64::INFINITY).is_none());
    }

    #[test]
    fn ray_level_with_a_vertex_counts_once() {
        // The horizontal through (2, 1) passes exactly through the notch vertices.
        let u = poly(&[
            [0.0, 0.0],
            [3.0, 0.0],
            [3.0, 3.0],
            [2.0, 3.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [0.0, 3.0],
        ]);
        assert!(u.intersect(&down(0.5, 1.0), 0.0, f64::INFINITY).is_some());
        assert!(u.intersect(&down(-0.5, 1.0), 0.0, f64::INFINITY).is_none());
    }

    #[test]
    fn quad_normal_follows_the_winding() {
        let q = poly(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
        assert_eq!(q.normal, DVec3::Z);
        let cw = poly(&[[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]);
        assert_eq!(cw.normal, -DVec3::Z);
    }

    #[test]
    fn collinear_polygon_is_degenerate() {
        let v = (0..5).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect();
        assert!(Polygon::shape(v, None).is_none());
    }
}
