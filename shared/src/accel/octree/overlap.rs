//! "Does this object's surface pass through this voxel?" for every shape:
//! the test that decides which voxels list an object. Exact for spheres and
//! triangles; Sutherland-Hodgman clipping (as the thesis) for polygons, which
//! for concave polygons may list a few extra voxels but never misses one; a
//! Lipschitz bound refined by box subdivision for cones (conservative).
//! The caller inflates the box by its tolerance, so surfaces exactly on a
//! split plane are listed on both sides. Also where in a box a surface is
//! (its bounds there: a leaf's content). Must not know the tree.

use crate::geometry::{Aabb, Cone, Polygon, Shape, Sphere};
use glam::DVec3;

/// Box subdivision levels the cone test may spend before it answers "maybe"
/// (each level halves the slack of the bound).
const CONE_REFINE_LEVELS: u32 = 3;

/// True when the surface of `shape` may pass through the closed box `b`
/// (never false when it does).
pub fn surface_meets_box(shape: &Shape, b: &Aabb) -> bool {
    match shape {
        Shape::Sphere(s) => sphere_meets_box(s, b),
        Shape::Triangle(t) => triangle_meets_box(&t.vertices(), b),
        Shape::Polygon(p) => polygon_meets_box(p, b),
        Shape::Cone(c) => cone_meets_box(c, b),
    }
}

/// Exact: the sphere's surface meets the box when the box's nearest point is
/// inside the sphere and its farthest point is outside (a box wholly inside
/// the sphere does not list it).
pub fn sphere_meets_box(s: &Sphere, b: &Aabb) -> bool {
    let c = s.center;
    let r2 = s.radius * s.radius;
    // 1. Nearest point of the box to the centre.
    let near = c.clamp(b.min, b.max);
    if (near - c).length_squared() > r2 {
        return false;
    }
    // 2. Farthest corner from the centre.
    let far = DVec3::select((c - b.min).abs().cmpgt((b.max - c).abs()), b.min, b.max);
    (far - c).length_squared() >= r2
}

/// Exact separating-axis test (Akenine-Moller): 3 box axes, the triangle
/// normal, and the 9 edge-by-axis cross products.
pub fn triangle_meets_box(v: &[DVec3; 3], b: &Aabb) -> bool {
    let c = b.center();
    let h = (b.max - b.min) * 0.5;
    let (v0, v1, v2) = (v[0] - c, v[1] - c, v[2] - c);
    // 1. The box's own axes: the triangle's extent against the half sizes.
    let (lo, hi) = (v0.min(v1).min(v2), v0.max(v1).max(v2));
    if lo.cmpgt(h).any() || hi.cmplt(-h).any() {
        return false;
    }
    // 2. The triangle's plane against the box's projected radius.
    let edges = [v1 - v0, v2 - v1, v0 - v2];
    let n = edges[0].cross(edges[1]);
    if n.dot(v0).abs() > h.dot(n.abs()) {
        return false;
    }
    // 3. Edge x axis cross products.
    for e in edges {
        for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
            let a = axis.cross(e);
            let (p0, p1, p2) = (a.dot(v0), a.dot(v1), a.dot(v2));
            let r = h.dot(a.abs());
            if p0.min(p1).min(p2) > r || p0.max(p1).max(p2) < -r {
                return false;
            }
        }
    }
    true
}

/// Plane test, then Sutherland-Hodgman clipping of the polygon against the
/// box's six planes (the thesis' method); anything left means it passes.
pub fn polygon_meets_box(p: &Polygon, b: &Aabb) -> bool {
    // 1. The plane must cross the box.
    let c = b.center();
    let h = (b.max - b.min) * 0.5;
    if (p.normal.dot(c) + p.d).abs() > h.dot(p.normal.abs()) {
        return false;
    }
    // 2. A vertex inside settles it.
    let inside = |v: &DVec3| v.cmpge(b.min).all() && v.cmple(b.max).all();
    if p.vertices.iter().any(inside) {
        return true;
    }
    // 3. Clip against each of the six half-spaces in turn.
    !clip_to_box(&p.vertices, b).is_empty()
}

/// Sutherland-Hodgman clipping of a planar polygon (any vertex count,
/// concave ones included) against the closed box's six half-spaces: the
/// clipped polygon's vertices, none when nothing is left. Their bounds hold
/// the part of the polygon inside the box, up to the rounding of the cuts.
pub fn clip_to_box(vertices: &[DVec3], b: &Aabb) -> Vec<DVec3> {
    let mut poly = vertices.to_vec();
    let mut out = Vec::with_capacity(poly.len() + 6);
    for axis in 0..3 {
        for (bound, keep_below) in [(b.min[axis], false), (b.max[axis], true)] {
            let keep = |v: &DVec3| {
                if keep_below {
                    v[axis] <= bound
                } else {
                    v[axis] >= bound
                }
            };
            out.clear();
            let Some(&last) = poly.last() else {
                return poly;
            };
            let mut a = last;
            for &q in &poly {
                match (keep(&a), keep(&q)) {
                    (true, true) => out.push(q),
                    (true, false) => out.push(cut(a, q, axis, bound)),
                    (false, true) => {
                        out.push(cut(a, q, axis, bound));
                        out.push(q);
                    }
                    (false, false) => {}
                }
                a = q;
            }
            std::mem::swap(&mut poly, &mut out);
        }
    }
    poly
}

/// Bounds of the part of `shape`'s surface inside the closed box `b`
/// (conservative up to rounding; the caller grows them by its tolerance):
/// the clipped polygon's vertices for triangles and polygons, the shape's
/// own bounds cut to the box for spheres and cones. Empty when the surface
/// misses the box.
pub fn surface_bounds_in_box(shape: &Shape, b: &Aabb) -> Aabb {
    let clipped = |v: &[DVec3]| {
        clip_to_box(v, b)
            .into_iter()
            .fold(Aabb::EMPTY, |u, p| u.with_point(p))
    };
    match shape {
        Shape::Triangle(t) => clipped(&t.vertices()),
        Shape::Polygon(p) => clipped(&p.vertices),
        Shape::Sphere(_) | Shape::Cone(_) => {
            let o = shape.bounds();
            Aabb::new(o.min.max(b.min), o.max.min(b.max))
        }
    }
}

/// Point where segment `a -> q` crosses `v[axis] = bound`.
fn cut(a: DVec3, q: DVec3, axis: usize, bound: f64) -> DVec3 {
    let s = (bound - a[axis]) / (q[axis] - a[axis]);
    let mut p = a + (q - a) * s;
    p[axis] = bound;
    p
}

/// Conservative: the cone's side surface is the zero set of
/// `f(p) = |perp(p)| - r(s(p))`, which is `sqrt(1 + slope^2)`-Lipschitz, so no
/// surface point is within the box's bounding ball when `|f(centre)|` exceeds
/// that constant times the ball radius, or when the ball misses the slab
/// `0 <= s <= height`. Undecided boxes are split in 8 a few times.
pub fn cone_meets_box(k: &Cone, b: &Aabb) -> bool {
    if !k.bounds().overlaps(b) {
        return false;
    }
    let h = (k.apex - k.base).length();
    let axis = (k.apex - k.base) / h;
    let slope = (k.apex_radius - k.base_radius) / h;
    let f = ConeField {
        base: k.base,
        axis,
        height: h,
        r0: k.base_radius,
        slope,
        lip: (1.0 + slope * slope).sqrt(),
    };
    f.meets(b.min, b.max, CONE_REFINE_LEVELS)
}

/// The cone's implicit function and its Lipschitz constant.
struct ConeField {
    base: DVec3,
    axis: DVec3,
    height: f64,
    r0: f64,
    slope: f64,
    lip: f64,
}

impl ConeField {
    fn meets(&self, min: DVec3, max: DVec3, levels: u32) -> bool {
        // 1. Bounding ball of the box.
        let c = (min + max) * 0.5;
        let rho = ((max - min) * 0.5).length();
        // 2. Axial slab.
        let q = c - self.base;
        let s = q.dot(self.axis);
        if s + rho < 0.0 || s - rho > self.height {
            return false;
        }
        // 3. Distance bound of the implicit function.
        let f = (q - self.axis * s).length() - (self.r0 + self.slope * s);
        if f.abs() > self.lip * rho {
            return false;
        }
        if levels == 0 {
            return true;
        }
        // 4. Undecided: any of the 8 halves.
        (0..8).any(|i| {
            let lo = DVec3::select(octant_mask(i), c, min);
            let hi = DVec3::select(octant_mask(i), max, c);
            self.meets(lo, hi, levels - 1)
        })
    }
}

/// Which axes of child `i` are on the upper side: `(x>cx) + 2(y>cy) + 4(z>cz)`.
pub fn octant_mask(i: usize) -> glam::BVec3 {
    glam::BVec3::new(i & 1 != 0, i & 2 != 0, i & 4 != 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bx(min: [f64; 3], max: [f64; 3]) -> Aabb {
        Aabb::new(DVec3::from(min), DVec3::from(max))
    }

    #[test]
    fn box_inside_a_sphere_does_not_list_it() {
        let s = Sphere::new(DVec3::ZERO, 10.0).unwrap();
        assert!(!sphere_meets_box(&s, &bx([-1.0; 3], [1.0; 3])));
        assert!(sphere_meets_box(
            &s,
            &bx([9.0, -1.0, -1.0], [11.0, 1.0, 1.0])
        ));
        assert!(!sphere_meets_box(&s, &bx([11.0; 3], [12.0; 3])));
    }

    #[test]
    fn triangle_sat_rejects_a_box_beside_the_hypotenuse() {
        let t = [
            DVec3::ZERO,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(0.0, 2.0, 0.0),
        ];
        assert!(triangle_meets_box(
            &t,
            &bx([0.2, 0.2, -0.1], [0.4, 0.4, 0.1])
        ));
        // Inside the triangle's bounds, beyond the hypotenuse.
        assert!(!triangle_meets_box(
            &t,
            &bx([1.5, 1.5, -0.1], [1.9, 1.9, 0.1])
        ));
        // Off the plane.
        assert!(!triangle_meets_box(
            &t,
            &bx([0.2, 0.2, 0.1], [0.4, 0.4, 0.3])
        ));
    }

    #[test]
    fn polygon_clip_finds_a_box_inside_the_face() {
        let Some(Shape::Polygon(p)) = Polygon::shape(
            vec![
                DVec3::ZERO,
                DVec3::new(4.0, 0.0, 0.0),
                DVec3::new(4.0, 4.0, 0.0),
                DVec3::new(0.0, 4.0, 0.0),
            ],
            None,
        ) else {
            panic!("quad")
        };
        // Box inside the face, no vertex inside the box.
        assert!(polygon_meets_box(
            &p,
            &bx([1.0, 1.0, -0.5], [2.0, 2.0, 0.5])
        ));
        assert!(!polygon_meets_box(
            &p,
            &bx([5.0, 1.0, -0.5], [6.0, 2.0, 0.5])
        ));
    }

    #[test]
    fn cone_test_skips_the_hollow_inside_and_the_far_outside() {
        let k = Cone::new(DVec3::ZERO, 4.0, DVec3::new(0.0, 0.0, 4.0), 4.0).unwrap();
        assert!(!cone_meets_box(&k, &bx([-0.5, -0.5, 1.0], [0.5, 0.5, 2.0])));
        assert!(cone_meets_box(&k, &bx([3.5, -0.5, 1.0], [4.5, 0.5, 2.0])));
        assert!(!cone_meets_box(&k, &bx([3.5, 3.5, 1.0], [4.5, 4.5, 2.0])));
    }
}
