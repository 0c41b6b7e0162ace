//! The general polygon (NFF `p n ...` and `pp n ...` with n > 3, concave ones
//! included): plane hit, then the thesis' crossing-count (Jordan curve) test in
//! the projection that drops the normal's largest axis; polygons of many
//! vertices keep their edges in V bands ([`Bands`]) so the count loops over
//! one band's edges, with the full loop's answer. Triangles are routed to the
//! faster [`Triangle`]. Must not shade.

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
    /// Edges by V band, for polygons of [`BAND_MIN_VERTICES`] or more.
    bands: Option<Bands>,
}

/// Fewest vertices for which a polygon gets [`Bands`] (smaller ones loop
/// over all their edges, which costs less than the band lookup).
pub const BAND_MIN_VERTICES: usize = 12;

/// A polygon's edges sorted into equal bands of the projected V range, so
/// the crossing test loops only over the edges of the hit point's band.
///
/// Exact: an edge changes the count only when one end is at or above the
/// point and the other below (`a.v - p.v >= 0` is `a.v >= p.v` for finite
/// floats, no difference of unequal floats rounding to zero), i.e. when
/// `min_v < p.v <= max_v`. The band of a V is `band(v)`, a composition of
/// monotone roundings (subtract, multiply by a positive scale, truncate,
/// clamp), so such a point's band lies in `band(min_v)..=band(max_v)`, and
/// the edge is listed in every one of those bands. Each listed edge is
/// evaluated with the same operands as in the full loop, and the count's
/// parity does not depend on the order: the answer is the full loop's.
#[derive(Debug, Clone, PartialEq)]
struct Bands {
    /// V at the start of band 0 (the least projected V).
    v0: f64,
    /// Bands per unit of V.
    scale: f64,
    /// `edges[start[k]..start[k + 1]]` are band `k`'s edges.
    start: Vec<u32>,
    /// Edge `i` runs from vertex `i - 1` (cyclically) to vertex `i`.
    edges: Vec<u32>,
}

impl Bands {
    /// Bands for `projected`, or `None` below [`BAND_MIN_VERTICES`] or for a
    /// zero V range.
    fn new(projected: &[DVec2]) -> Option<Bands> {
        let n = projected.len();
        if n < BAND_MIN_VERTICES {
            return None;
        }
        let (lo, hi) = projected
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| {
                (lo.min(q.y), hi.max(q.y))
            });
        let count = n / 2;
        let scale = count as f64 / (hi - lo);
        // (A zero V range gives an infinite scale, a NaN coordinate a NaN one.)
        if !scale.is_finite() || scale <= 0.0 {
            return None;
        }
        let mut b = Bands {
            v0: lo,
            scale,
            start: vec![0; count + 1],
            edges: Vec::new(),
        };
        let span = |i: usize| {
            let (a, c) = (projected[(i + n - 1) % n].y, projected[i].y);
            (b.band(a.min(c)), b.band(a.max(c)))
        };
        let mut per: Vec<Vec<u32>> = vec![Vec::new(); count];
        for i in 0..n {
            let (k0, k1) = span(i);
            for list in &mut per[k0..=k1] {
                list.push(i as u32);
            }
        }
        for (k, list) in per.into_iter().enumerate() {
            b.edges.extend(list);
            b.start[k + 1] = b.edges.len() as u32;
        }
        Some(b)
    }

    /// The band holding `v` (clamped to the bands; monotone in `v`).
    #[inline]
    fn band(&self, v: f64) -> usize {
        let y = (v - self.v0) * self.scale;
        let last = self.start.len() - 2;
        if y > 0.0 { (y as usize).min(last) } else { 0 }
    }

    /// [`contains`], looping over the band of `p` only.
    #[inline]
    fn contains(&self, projected: &[DVec2], p: DVec2) -> bool {
        let n = projected.len();
        let k = self.band(p.y);
        let mut inside = false;
        for &i in &self.edges[self.start[k] as usize..self.start[k + 1] as usize] {
            let i = i as usize;
            let a = projected[if i == 0 { n - 1 } else { i - 1 }] - p;
            let b = projected[i] - p;
            if crosses(a, b) {
                inside = !inside;
            }
        }
        inside
    }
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
        let bands = Bands::new(&projected);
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
            bands,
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
        let bands = Bands::new(&projected);
        let magnitude = vertices
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0, f64::max);
        Shape::Polygon(Polygon {
            vertices,
            d,
            projected,
            window,
            bands,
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
        let (t, p) = plane_hit(
            (self.normal, self.d),
            self.axes,
            &self.window,
            ray,
            tmin,
            tmax,
        )?;
        match &self.bands {
            Some(b) => b.contains(&self.projected, p),
            None => contains(&self.projected, p),
        }
        .then_some(t)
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
    let (t, p) = plane_hit((normal, d), axes, window, ray, tmin, tmax)?;
    contains(projected, p).then_some(t)
}

/// [`intersect_polygon`] for four vertices with the crossing loop unrolled
/// (the same edges in the same order, each through [`crosses`]: the same
/// answer), inlined into the accelerators' leaf loops.
#[inline(always)]
pub fn intersect_quad(
    plane: (DVec3, f64),
    axes: (usize, usize),
    q: &[DVec2; 4],
    window: &Window,
    ray: &Ray,
    tmin: f64,
    tmax: f64,
) -> Option<f64> {
    let (t, p) = plane_hit(plane, axes, window, ray, tmin, tmax)?;
    let (v0, v1, v2, v3) = (q[0] - p, q[1] - p, q[2] - p, q[3] - p);
    let inside = crosses(v3, v0) ^ crosses(v0, v1) ^ crosses(v1, v2) ^ crosses(v2, v3);
    inside.then_some(t)
}

/// The plane hit of [`intersect_polygon`] and its projected point, when the
/// hit is inside `(tmin, tmax)` and inside the window.
#[inline(always)]
fn plane_hit(
    (normal, d): (DVec3, f64),
    axes: (usize, usize),
    window: &Window,
    ray: &Ray,
    tmin: f64,
    tmax: f64,
) -> Option<(f64, DVec2)> {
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
    Some((t, DVec2::new(u, v)))
}

/// Whether edge `a` -> `b` (translated so the point is the origin) crosses
/// the +U axis, with the thesis' sign holder: a vertex on the axis counts as
/// above it.
#[inline(always)]
fn crosses(a: DVec2, b: DVec2) -> bool {
    if (a.y >= 0.0) == (b.y >= 0.0) {
        return false;
    }
    // 3. The edge crosses the U axis; where? Only the +U half counts.
    let u = a.x - a.y * (b.x - a.x) / (b.y - a.y);
    u > 0.0 || (u == 0.0 && a.x != b.x)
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
    // (`crosses` is this loop body for one edge, used by `Bands`.)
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
    fn bands_answer_as_the_full_loop() {
        // A gear-like star (concave, 48 vertices), points on a fine grid
        // that hits vertex heights and edges exactly, and random ones.
        let n = 48;
        let v: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / n as f64;
                let r = if i % 4 < 2 { 1.0 } else { 0.8 };
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let g = poly(&v);
        let b = g.bands.as_ref().expect("bands");
        let mut points: Vec<DVec2> = Vec::new();
        for i in -60..=60 {
            for j in -60..=60 {
                points.push(DVec2::new(i as f64 / 50.0, j as f64 / 50.0));
            }
        }
        points.extend(g.projected.iter().copied());
        let mut s = 12345u64;
        for _ in 0..20000 {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = (s >> 11) as f64 / (1u64 << 53) as f64 * 2.4 - 1.2;
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let y = (s >> 11) as f64 / (1u64 << 53) as f64 * 2.4 - 1.2;
            points.push(DVec2::new(x, y));
        }
        let mut inside = 0;
        for p in points {
            let full = contains(&g.projected, p);
            assert_eq!(b.contains(&g.projected, p), full, "at {p:?}");
            inside += full as u32;
        }
        assert!(inside > 1000);
    }

    #[test]
    fn collinear_polygon_is_degenerate() {
        let v = (0..5).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect();
        assert!(Polygon::shape(v, None).is_none());
    }
}
