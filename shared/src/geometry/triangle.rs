//! The triangle, the fast path of NFF `p 3` and `pp 3`: Moller-Trumbore
//! intersection with barycentrics for interpolated patch normals.
//! Must not shade.

use super::{Aabb, Ray};
use glam::DVec3;

/// A triangle with optional per-vertex shading normals (from `pp`).
#[derive(Debug, Clone, PartialEq)]
pub struct Triangle {
    /// Vertices as given (kept bit-exact: neighbours sharing an edge must see
    /// the same numbers for the watertight test to be watertight).
    pub v: [DVec3; 3],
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
        let n2 = n.length_squared();
        if n2.is_nan() || n2 <= 1e-24 * e1.length_squared() * e2.length_squared() {
            return None;
        }
        let normal = n.normalize();
        let vertex_normals =
            vertex_normals.map(|ns| ns.map(|m| m.try_normalize().unwrap_or(normal)));
        Some(Triangle {
            v,
            normal,
            vertex_normals,
        })
    }

    /// The three vertices.
    pub fn vertices(&self) -> [DVec3; 3] {
        self.v
    }

    /// Bounding box.
    pub fn bounds(&self) -> Aabb {
        let [a, b, c] = self.v;
        Aabb::new(a.min(b).min(c), a.max(b).max(c))
    }

    /// Nearest hit in `(tmin, tmax)` with barycentrics `(u, v)` of `v1`, `v2`.
    ///
    /// The watertight test of Woop, Benthin and Wald (JCGT 2013): a ray
    /// through an edge or vertex shared by two triangles hits at least one of
    /// them, because both evaluate that edge's function from the same numbers.
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmin: f64, tmax: f64) -> Option<(f64, f64, f64)> {
        intersect_sheared(&self.v, ray.origin, &Shear::new(ray.dir), tmin, tmax)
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

/// The per-ray half of the watertight test: the axis permutation and shear
/// that make the ray run along +z. It depends on the direction only, so an
/// accelerator computes it once per ray instead of once per triangle test.
#[derive(Debug, Clone, Copy)]
pub struct Shear {
    /// The axes `(kx, ky, kz)`, as one number `2 * kz + (kx, ky swapped)`:
    /// z along the direction's largest component, x and y kept right-handed
    /// so the edge functions keep their signs. One number, so the test
    /// dispatches by a jump table (a match on the three axes compared up to
    /// three indices an arm, ~11 instructions a test).
    pub perm: u8,
    /// `d[kx] / d[kz]`, `d[ky] / d[kz]`, `1 / d[kz]`.
    pub s: [f64; 3],
}

impl Shear {
    /// The shear of direction `d`.
    #[inline]
    pub fn new(d: DVec3) -> Shear {
        // 1. Axes: z along the largest component; swap x and y for a negative z.
        let kz = d.abs().max_position();
        let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
        let d = d.to_array();
        let swapped = d[kz] < 0.0;
        if swapped {
            std::mem::swap(&mut kx, &mut ky);
        }
        // 2. Shear coefficients.
        Shear {
            perm: 2 * kz as u8 + swapped as u8,
            s: [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]],
        }
    }
}

/// The watertight test of Woop, Benthin and Wald (JCGT 2013) for a ray from
/// `origin` with shear `sh` against the triangle `v`: nearest hit in
/// `(tmin, tmax)` with barycentrics `(u, v)` of `v[1]`, `v[2]`. Every caller
/// (the shape, every accelerator) goes through here, so `t` is bit-identical.
#[inline(always)]
pub fn intersect_sheared(
    v: &[DVec3; 3],
    origin: DVec3,
    sh: &Shear,
    tmin: f64,
    tmax: f64,
) -> Option<(f64, f64, f64)> {
    // The axis permutation as constants: a runtime `DVec3[k]` is a branchy
    // match per access (the test was ~145 instructions, ~60 this way). The
    // branch below is the same for every triangle a ray meets.
    match sh.perm {
        0 => sheared::<1, 2, 0>(v, origin, sh, tmin, tmax),
        1 => sheared::<2, 1, 0>(v, origin, sh, tmin, tmax),
        2 => sheared::<2, 0, 1>(v, origin, sh, tmin, tmax),
        3 => sheared::<0, 2, 1>(v, origin, sh, tmin, tmax),
        4 => sheared::<0, 1, 2>(v, origin, sh, tmin, tmax),
        _ => sheared::<1, 0, 2>(v, origin, sh, tmin, tmax),
    }
}

/// [`intersect_sheared`] for the axes `KX`, `KY`, `KZ`.
#[inline(always)]
fn sheared<const KX: usize, const KY: usize, const KZ: usize>(
    v: &[DVec3; 3],
    origin: DVec3,
    sh: &Shear,
    tmin: f64,
    tmax: f64,
) -> Option<(f64, f64, f64)> {
    // 1. Vertices relative to the origin, sheared so the ray runs along +z.
    let [sx, sy, sz] = sh.s;
    let (a, b, c) = (
        (v[0] - origin).to_array(),
        (v[1] - origin).to_array(),
        (v[2] - origin).to_array(),
    );
    let (ax, ay) = (a[KX] - sx * a[KZ], a[KY] - sy * a[KZ]);
    let (bx, by) = (b[KX] - sx * b[KZ], b[KY] - sy * b[KZ]);
    let (cx, cy) = (c[KX] - sx * c[KZ], c[KY] - sy * c[KZ]);
    // 2. Edge functions; mixed signs mean the ray passes outside.
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        // Edge-on: the ray lies in the triangle's plane.
        return None;
    }
    // 3. Distance from the scaled z of the vertices, then the range test.
    let t = (u * (sz * a[KZ]) + v * (sz * b[KZ]) + w * (sz * c[KZ])) / det;
    if !(t > tmin && t < tmax) {
        return None;
    }
    Some((t, v / det, w / det))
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
    fn rays_through_shared_vertices_and_edges_of_a_closed_mesh_never_escape() {
        // An octahedron: 6 vertices, 8 faces, every edge and vertex shared.
        let p = [
            DVec3::X,
            -DVec3::X,
            DVec3::Y,
            -DVec3::Y,
            DVec3::Z,
            -DVec3::Z,
        ];
        let faces = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let mesh: Vec<Triangle> = faces
            .iter()
            .map(|f| Triangle::new([p[f[0]], p[f[1]], p[f[2]]], None).unwrap())
            .collect();
        let mut targets: Vec<DVec3> = p.to_vec();
        for f in &faces {
            for k in 0..3 {
                for s in [0.5, 0.25, 1.0 / 3.0, 0.1] {
                    targets.push(p[f[k]].lerp(p[f[(k + 1) % 3]], s));
                }
            }
        }
        // Rays through every vertex and many edge points that cross the
        // inside: from interior points out, and from outside in.
        let inner = [
            DVec3::ZERO,
            DVec3::new(0.1, -0.2, 0.05),
            DVec3::new(-0.3, 0.1, 0.2),
        ];
        for q in inner {
            for &t in &targets {
                let out = Ray::new(q, t - q);
                let into = Ray::new(t + (t - q) * 7.0, q - t);
                for r in [out, into] {
                    let hits = mesh
                        .iter()
                        .filter(|tri| tri.intersect(&r, 0.0, f64::INFINITY).is_some())
                        .count();
                    assert!(hits >= 1, "ray {r:?} through {t} escaped the closed mesh");
                }
            }
        }
    }

    #[test]
    fn collinear_triangle_is_degenerate() {
        assert!(Triangle::new([DVec3::ZERO, DVec3::X, DVec3::X * 2.0], None).is_none());
    }
}
