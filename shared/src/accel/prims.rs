//! Compact primitive storage for the octree walks: spheres, triangles and quads
//! copied out of the scene's [`Object`]s into dense arrays by type (32 and 72
//! bytes each, quads 112, against ~190 for an `Object` and its heap vectors),
//! so a leaf's tests stream through a few cache lines. Larger polygons and cones stay in the scene and are tested
//! through [`Shape::intersect`]. Every test calls the same shape routine the
//! shapes (and brute force) use, so hits are bit-identical. Owns the copies;
//! must not walk or shade.

use crate::counters::Counters;
use crate::geometry::{
    Cone, Ray, Shape, Shear, SurfaceHit, Window, intersect_quad, intersect_sheared,
    intersect_sphere, window,
};
use crate::scene::Object;
use glam::{DVec2, DVec3};

/// Bits of a reference that hold the kind (the rest is the index in its array).
const KIND_SHIFT: u32 = 29;
/// Kind: an entry of [`Prims::spheres`].
const SPHERE: u32 = 0;
/// Kind: an entry of [`Prims::triangles`].
const TRIANGLE: u32 = 1;
/// Kind: an entry of [`Prims::quads`].
const QUAD: u32 = 2;
/// Kind: an entry of [`Prims::cones`].
const CONE: u32 = 3;
/// Kind: anything else, tested through the scene's shape.
const OTHER: u32 = 4;

/// A sphere as the test needs it: centre and squared radius.
#[derive(Debug, Clone, Copy)]
pub struct PackedSphere {
    /// Centre.
    pub center: DVec3,
    /// Squared radius.
    pub radius2: f64,
}

/// A four-vertex polygon as the test needs it: plane and projection.
#[derive(Debug, Clone, Copy)]
pub struct PackedQuad {
    /// Unit plane normal.
    pub normal: DVec3,
    /// Plane offset.
    pub d: f64,
    /// The two axes the projection keeps.
    pub axes: (usize, usize),
    /// Vertices projected on `axes`.
    pub projected: [DVec2; 4],
    /// Bounds of `projected`, grown (see [`window`]).
    pub window: Window,
}

/// Spheres, triangles and quads by type, and where each object's copy is.
#[derive(Debug, Clone, Default)]
pub struct Prims {
    /// Per object: kind in the top bits, index into its array below.
    refs: Vec<u32>,
    /// Every sphere of the scene, in object order.
    spheres: Vec<PackedSphere>,
    /// Every triangle's vertices, in object order (bit-exact copies).
    triangles: Vec<[DVec3; 3]>,
    /// Every four-vertex polygon, in object order.
    quads: Vec<PackedQuad>,
    /// Every cone, in object order (copies: the test's bounding-sphere
    /// pre-test then runs inline, without a call through the shape).
    cones: Vec<Cone>,
}

/// A ray with what every primitive test of it shares, computed once.
#[derive(Debug, Clone, Copy)]
pub struct PreparedRay {
    /// The ray.
    pub ray: Ray,
    /// Its watertight-triangle shear (a placeholder when `triangles` was
    /// false: no triangle is tested then).
    pub shear: Shear,
}

impl PreparedRay {
    /// Prepare `ray`; the shear (three divisions) only when the scene has
    /// `triangles`.
    #[inline]
    pub fn new(ray: &Ray, triangles: bool) -> PreparedRay {
        PreparedRay {
            ray: *ray,
            shear: if triangles {
                Shear::new(ray.dir)
            } else {
                Shear {
                    perm: 4,
                    s: [0.0; 3],
                }
            },
        }
    }
}

impl Prims {
    /// Copy the spheres and triangles of `objects`.
    pub fn new(objects: &[Object]) -> Prims {
        let mut p = Prims::default();
        assert!(
            objects.len() < 1 << KIND_SHIFT,
            "too many objects for a reference"
        );
        for o in objects {
            let r = match &o.shape {
                Shape::Sphere(s) => {
                    p.spheres.push(PackedSphere {
                        center: s.center,
                        radius2: s.radius2(),
                    });
                    SPHERE << KIND_SHIFT | (p.spheres.len() - 1) as u32
                }
                Shape::Triangle(t) => {
                    p.triangles.push(t.v);
                    TRIANGLE << KIND_SHIFT | (p.triangles.len() - 1) as u32
                }
                Shape::Polygon(q) if q.projected().len() == 4 => {
                    let pr = q.projected();
                    p.quads.push(PackedQuad {
                        normal: q.normal,
                        d: q.d,
                        axes: q.axes(),
                        projected: [pr[0], pr[1], pr[2], pr[3]],
                        window: window(pr),
                    });
                    QUAD << KIND_SHIFT | (p.quads.len() - 1) as u32
                }
                Shape::Cone(k) => {
                    p.cones.push(*k);
                    CONE << KIND_SHIFT | (p.cones.len() - 1) as u32
                }
                _ => OTHER << KIND_SHIFT,
            };
            p.refs.push(r);
        }
        p
    }

    /// True when the scene has triangles (rays need their shear).
    #[inline]
    pub fn has_triangles(&self) -> bool {
        !self.triangles.is_empty()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.refs.len() * 4
            + self.spheres.len() * std::mem::size_of::<PackedSphere>()
            + self.triangles.len() * std::mem::size_of::<[DVec3; 3]>()
            + self.quads.len() * std::mem::size_of::<PackedQuad>()
            + self.cones.len() * std::mem::size_of::<Cone>()
    }

    /// Test object `j`, counting the test by shape (as `accel::test_object` does).
    /// Inlined into the walks' leaf loops (a call per test cost ~25
    /// instructions of spills around it); shapes without a compact copy go
    /// through one out-of-line call.
    #[inline(always)]
    pub fn test(
        &self,
        objects: &[Object],
        j: u32,
        pr: &PreparedRay,
        tmin: f64,
        tmax: f64,
        c: &mut Counters,
    ) -> Option<SurfaceHit> {
        let r = self.refs[j as usize];
        let i = (r & ((1 << KIND_SHIFT) - 1)) as usize;
        match r >> KIND_SHIFT {
            SPHERE => {
                c.tests_sphere += 1;
                let s = &self.spheres[i];
                intersect_sphere(s.center, s.radius2, &pr.ray, tmin, tmax).map(|t| SurfaceHit {
                    t,
                    u: 0.0,
                    v: 0.0,
                })
            }
            TRIANGLE => {
                c.tests_triangle += 1;
                intersect_sheared(&self.triangles[i], pr.ray.origin, &pr.shear, tmin, tmax)
                    .map(|(t, u, v)| SurfaceHit { t, u, v })
            }
            QUAD => {
                c.tests_polygon += 1;
                let q = &self.quads[i];
                test_quad(q, &pr.ray, tmin, tmax).map(|t| SurfaceHit { t, u: 0.0, v: 0.0 })
            }
            CONE => {
                c.tests_cone += 1;
                self.cones[i]
                    .intersect(&pr.ray, tmin, tmax)
                    .map(|t| SurfaceHit { t, u: 0.0, v: 0.0 })
            }
            _ => test_other(&objects[j as usize], &pr.ray, tmin, tmax, c),
        }
    }
}

/// A compact quad's test, out of line: inlined, its unrolled crossing test
/// cost the sphere and triangle leaf loops registers (+0.5-0.7 % instructions
/// on balls-4 and tetra-6).
#[inline(never)]
fn test_quad(q: &PackedQuad, ray: &Ray, tmin: f64, tmax: f64) -> Option<f64> {
    intersect_quad(
        (q.normal, q.d),
        q.axes,
        &q.projected,
        &q.window,
        ray,
        tmin,
        tmax,
    )
}

/// A shape without a compact copy (cones, polygons of 5+ vertices).
#[inline(never)]
fn test_other(
    obj: &Object,
    ray: &Ray,
    tmin: f64,
    tmax: f64,
    c: &mut Counters,
) -> Option<SurfaceHit> {
    crate::accel::test_object(obj, ray, tmin, tmax, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Polygon, Sphere, Triangle};

    #[test]
    fn packed_tests_equal_the_shapes_bit_for_bit() {
        let objects = vec![
            Object {
                shape: Shape::Sphere(Sphere::new(DVec3::new(0.1, 0.2, 3.0), 0.7).unwrap()),
                material: 0,
            },
            Object {
                shape: Shape::Triangle(
                    Triangle::new(
                        [
                            DVec3::new(-1.0, -1.0, 2.0),
                            DVec3::new(1.3, -0.9, 2.2),
                            DVec3::new(0.1, 1.1, 1.9),
                        ],
                        None,
                    )
                    .unwrap(),
                ),
                material: 0,
            },
            Object {
                shape: Polygon::shape(
                    vec![
                        DVec3::new(-1.0, -1.0, 2.5),
                        DVec3::new(1.0, -1.2, 2.5),
                        DVec3::new(1.1, 1.0, 2.6),
                        DVec3::new(-0.9, 0.8, 2.4),
                    ],
                    None,
                )
                .unwrap(),
                material: 0,
            },
        ];
        let p = Prims::new(&objects);
        let mut c = Counters::default();
        for k in 0..200 {
            let a = k as f64 * 0.37;
            let ray = Ray::new(
                DVec3::new(0.01 * a.sin(), 0.02, -0.1),
                DVec3::new(0.3 * a.cos(), 0.25 * a.sin(), 1.0),
            );
            let pr = PreparedRay::new(&ray, true);
            for (j, o) in objects.iter().enumerate() {
                assert_eq!(
                    p.test(&objects, j as u32, &pr, 0.0, f64::INFINITY, &mut c),
                    o.shape.intersect(&ray, 0.0, f64::INFINITY)
                );
            }
        }
    }
}
