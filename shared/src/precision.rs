//! Whether f64 can render what the camera sees: a surface much larger than
//! the eye's distance to it is known only to within the rounding of its
//! own magnitude, and secondary rays leave it by an offset of that size
//! (`geometry::offset_origin`). Owns the check; must not change the scene.
//!
//! The bound. A hit point on a surface of magnitude `M` (the largest
//! coordinate it involves, [`Shape::magnitude`], in the camera-relative
//! coordinates the renderer uses) carries an absolute error of a few ulps
//! of `M`, and secondary rays start `2^-32 M` off it. An eye at distance
//! `D` from that surface sees it only where `D` is well above both; at
//! `2^-32 M > D` the offset alone jumps past everything between the eye and
//! the surface and depths are mostly rounding. So a scene is refused when
//! some sphere or triangle (whose distance is exact) has `M / D > 2^32` ([`MAX_MAGNITUDE_OVER_DISTANCE`]), with
//! an error naming the object and the ratio. The ratio is scale-free: the
//! same objects seen from far enough are fine.

use crate::geometry::Shape;
use crate::scene::Scene;
use crate::{Error, Result};
use glam::DVec3;

/// Largest `magnitude / distance from the eye` of a surface the renderer
/// accepts: `2^32`, the inverse of the secondary-ray offset's relative size
/// (`geometry::ray`): beyond it the offset exceeds the eye's distance.
pub const MAX_MAGNITUDE_OVER_DISTANCE: f64 = 4_294_967_296.0;

/// The distance from the origin (the eye, in camera-relative coordinates)
/// to `shape`'s surface, where it is known exactly: spheres and
/// triangles. `None` for polygons and cones (not checked).
pub fn distance_from_origin(shape: &Shape) -> Option<f64> {
    match shape {
        Shape::Sphere(s) => Some((s.center.length() - s.radius).abs()),
        Shape::Triangle(t) => Some(closest_on_triangle(t.v).length()),
        Shape::Polygon(_) | Shape::Cone(_) => None,
    }
}

/// The point of triangle `v` nearest the origin (Ericson, Real-Time
/// Collision Detection, 5.1.5): a vertex, a point on an edge, or the foot
/// of the perpendicular inside.
fn closest_on_triangle([a, b, c]: [DVec3; 3]) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, -a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = -b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = -c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Check `scene` (already in camera-relative coordinates, the eye at the
/// origin) against [`MAX_MAGNITUDE_OVER_DISTANCE`].
pub fn check(scene: &Scene) -> Result<()> {
    let worst = scene
        .objects
        .iter()
        .enumerate()
        .filter_map(|(i, o)| {
            let m = o.shape.magnitude();
            let d = distance_from_origin(&o.shape)?;
            Some((i, m, d, m / d))
        })
        .filter(|(_, _, _, r)| *r > MAX_MAGNITUDE_OVER_DISTANCE)
        .max_by(|a, b| a.3.total_cmp(&b.3));
    match worst {
        None => Ok(()),
        Some((i, magnitude, distance, ratio)) => Err(Error::Precision {
            object: i + 1,
            kind: format!("{:?}", scene.objects[i].shape.kind()).to_lowercase(),
            magnitude,
            distance,
            ratio,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Sphere, Triangle};

    #[test]
    fn distances_are_the_surface_distances() {
        // Proves: a sphere's distance is exact from outside and inside; a
        // triangle's is the perpendicular's where its foot is inside, else
        // the nearest edge's or vertex's.
        let d = |s: Shape| distance_from_origin(&s).unwrap();
        let s = Shape::Sphere(Sphere::new(DVec3::new(0.0, 0.0, -5.0), 2.0).unwrap());
        assert!((d(s) - 3.0).abs() < 1e-12);
        let inside = Shape::Sphere(Sphere::new(DVec3::new(0.0, 1.0, 0.0), 4.0).unwrap());
        assert!((d(inside) - 3.0).abs() < 1e-12);
        let tri = |o: DVec3| {
            let v = [
                DVec3::new(-1.0, -1.0, 2.0) + o,
                DVec3::new(1.0, -1.0, 2.0) + o,
                DVec3::new(0.0, 1.0, 2.0) + o,
            ];
            Shape::Triangle(Triangle::new(v, None).unwrap())
        };
        assert!((d(tri(DVec3::ZERO)) - 2.0).abs() < 1e-12);
        // Foot outside, beyond the edge y = -1: distance to that edge.
        assert!((d(tri(DVec3::new(0.0, 3.0, 0.0))) - 8f64.sqrt()).abs() < 1e-12);
        // Beyond vertex (1, -1): distance to it.
        let far = tri(DVec3::new(-3.0, 0.0, 0.0));
        assert!((d(far) - DVec3::new(-2.0, -1.0, 2.0).length()).abs() < 1e-12);
    }
}
