//! Where the scene is, as the walks clip rays to it: the objects' bounding
//! box and, where they cut off enough of it, slabs across the box's face and
//! body diagonals (a k-DOP: a tetrahedron fills a sixth of its box, a cone's
//! or a sphere cluster's corners are empty). Every hit point lies inside all
//! of them, so a walk starts where a ray enters them and stops where it
//! leaves; a ray that misses them hits nothing. Each bound is grown by the
//! tree's tolerance, far more than the rounding of a hit point or of a clip
//! distance. Owns computing and clipping the hull; must not walk.

use crate::geometry::{Aabb, Ray, nonempty, slab_narrow};
use glam::DVec3;

/// The slab directions tried besides the axes: face diagonals, then body
/// diagonals (small integer vectors, so `n . p` rounds like any sum).
const DIRECTIONS: [[f64; 3]; 10] = [
    [1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, 1.0, -1.0],
    [1.0, 1.0, 1.0],
    [1.0, 1.0, -1.0],
    [1.0, -1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

/// Slabs are chosen greedily, each cutting off at least [`MIN_CUT`] of the
/// length that sample chords of the box run inside it (and the slabs chosen
/// before), and kept only when together they cut off [`MIN_TOTAL`]. A slab
/// costs every ray a division and ~25 instructions on the way to its first
/// leaf, so it must save whole leaf steps. Measured (primary rays, 512x512,
/// best of 8 interleaved): tetra-6's four body diagonals (together 0.69)
/// +22 %; teapot-12's two (0.47) -0.4 %, mount-6's one (0.26) -2 %, rings-7's
/// one (0.22) 0 %, gears-4's one (0.17) -9 %.
const MIN_CUT: f64 = 0.1;
/// See [`MIN_CUT`].
const MIN_TOTAL: f64 = 0.5;
/// Sample chords for [`MIN_CUT`]: between seeded points on the box's faces.
const CHORDS: usize = 512;

/// The points `p` with `lo <= n . p <= hi`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slab {
    /// Its direction: one of [`DIRECTIONS`] (held by value: the clip
    /// reads it without an index).
    pub n: [f64; 3],
    /// Least `n . p` over the scene, grown.
    pub lo: f64,
    /// Greatest `n . p` over the scene, grown.
    pub hi: f64,
}

/// The scene's bounds: a box and the diagonal slabs worth testing.
#[derive(Debug, Clone, PartialEq)]
pub struct Hull {
    /// The objects' bounding box grown by the tolerance (the cube itself
    /// for an empty scene), inside the cube.
    pub bounds: Aabb,
    /// Diagonal slabs worth their test (see [`MIN_CUT`]), often none.
    pub slabs: Vec<Slab>,
}

impl Hull {
    /// The hull of objects with bounding boxes `boxes` in cube `root`, grown
    /// by `tol`.
    pub fn of(boxes: &[Aabb], root: Aabb, tol: f64) -> Hull {
        let b = boxes.iter().fold(Aabb::EMPTY, |acc, o| acc.union(o));
        if b.is_empty() {
            return Hull {
                bounds: root,
                slabs: Vec::new(),
            };
        }
        let bounds = Aabb::new(
            (b.min - DVec3::splat(tol)).max(root.min),
            (b.max + DVec3::splat(tol)).min(root.max),
        );
        // The extreme of `n . p` over a box is at the corner picked by signs.
        let corner = |n: &[f64; 3], bx: &Aabb, high: bool| {
            let pick = |a: usize| {
                if (n[a] > 0.0) == high {
                    bx.max[a]
                } else {
                    bx.min[a]
                }
            };
            DVec3::new(pick(0), pick(1), pick(2))
        };
        let candidates: Vec<Slab> = DIRECTIONS
            .iter()
            .map(|n| {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for o in boxes.iter().filter(|o| !o.is_empty()) {
                    lo = lo.min(dot(n, corner(n, o, false)));
                    hi = hi.max(dot(n, corner(n, o, true)));
                }
                let grow = tol * (n[0].abs() + n[1].abs() + n[2].abs());
                Slab {
                    n: *n,
                    lo: lo - grow,
                    hi: hi + grow,
                }
            })
            .collect();
        let chords = chords(&bounds);
        let length = |slabs: &[Slab]| -> f64 {
            let h = Hull::with(bounds, slabs);
            chords
                .iter()
                .filter_map(|r| h.clip(r, r.dir.to_array().map(|x| 1.0 / x), 0.0, 1.0))
                .map(|(t0, t1)| t1 - t0)
                .sum()
        };
        // Greedily: the slab that cuts most, while it cuts enough.
        let whole = length(&[]);
        let mut slabs: Vec<Slab> = Vec::new();
        let mut now = whole;
        loop {
            let best = candidates
                .iter()
                .filter(|c| !slabs.iter().any(|s| s.n == c.n))
                .map(|c| {
                    let mut with = slabs.clone();
                    with.push(*c);
                    (length(&with), *c)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            match best {
                Some((l, c)) if now - l >= MIN_CUT * whole => {
                    slabs.push(c);
                    now = l;
                }
                _ => break,
            }
        }
        if whole - now < MIN_TOTAL * whole {
            slabs.clear();
        }
        Hull::with(bounds, &slabs)
    }

    /// Points whose convex hull holds the hull: the corners of the box and
    /// slabs, each of their planes first moved out by a millionth of the
    /// box's largest side (a margin far above the rounding of a corner
    /// solved from three planes, so no corner of the moved-out hull is
    /// missed; the points found are its corners, or within rounding of
    /// them). Without slabs, the box's eight corners.
    pub fn corners(&self) -> Vec<DVec3> {
        let b = &self.bounds;
        let grow = 1e-6 * (b.max - b.min).max_element();
        // Half-spaces `n . p <= d`.
        let mut planes: Vec<(DVec3, f64)> = Vec::new();
        for a in 0..3 {
            let e = DVec3::AXES[a];
            planes.push((-e, -b.min[a] + grow));
            planes.push((e, b.max[a] + grow));
        }
        for s in &self.slabs {
            let n = DVec3::from_array(s.n);
            let g = grow * n.length();
            planes.push((-n, -s.lo + g));
            planes.push((n, s.hi + g));
        }
        let feasible = |p: DVec3| {
            planes
                .iter()
                .all(|&(n, d)| n.dot(p) <= d + 0.5 * grow * n.length())
        };
        let mut out = Vec::new();
        for i in 0..planes.len() {
            for j in i + 1..planes.len() {
                for k in j + 1..planes.len() {
                    let (a, b, c) = (planes[i], planes[j], planes[k]);
                    let m = glam::DMat3::from_cols(a.0, b.0, c.0).transpose();
                    let det = m.determinant();
                    if det.abs()
                        <= crate::geometry::float::PARALLEL_DET
                            * a.0.length()
                            * b.0.length()
                            * c.0.length()
                    {
                        continue;
                    }
                    let p = m.inverse() * DVec3::new(a.1, b.1, c.1);
                    if p.is_finite() && feasible(p) {
                        out.push(p);
                    }
                }
            }
        }
        out
    }

    /// The hull of box `bounds` and `slabs`.
    fn with(bounds: Aabb, slabs: &[Slab]) -> Hull {
        Hull {
            bounds,
            slabs: slabs.to_vec(),
        }
    }

    /// The part of `tmin..tmax` in which `ray` is inside the hull, or `None`
    /// (`inv` is the reciprocal direction, as [`Aabb::clip_inv`] takes it).
    /// Without slabs (most scenes) this is the box clip alone.
    #[inline(always)]
    pub fn clip(&self, ray: &Ray, inv: [f64; 3], tmin: f64, tmax: f64) -> Option<(f64, f64)> {
        let (t0, t1) = self.bounds.clip_inv(ray, inv, tmin, tmax)?;
        if self.slabs.is_empty() {
            return Some((t0, t1));
        }
        self.clip_slabs(ray, t0, t1)
    }

    /// `t0..t1` clipped by the slabs, tested for emptiness once, after the
    /// last. A loop over the kept slabs only: one over all ten directions
    /// (their 0 and +-1 components folded into additions), skipping those
    /// not kept, mispredicted ~2 times a ray on tetra-6.
    #[inline(never)]
    fn clip_slabs(&self, ray: &Ray, t0: f64, t1: f64) -> Option<(f64, f64)> {
        let mut t = (t0, t1);
        for s in &self.slabs {
            let n = &s.n;
            let d = dot(n, ray.dir);
            t = slab_narrow(t, (s.lo, s.hi), dot(n, ray.origin), d, 1.0 / d);
        }
        nonempty(t)
    }
}

/// `n . p`.
#[inline(always)]
fn dot(n: &[f64; 3], p: DVec3) -> f64 {
    n[0] * p.x + n[1] * p.y + n[2] * p.z
}

/// [`CHORDS`] segments between seeded points on the faces of `b`, as rays
/// with `t` from 0 to 1 (a fixed seed: the same hull for the same scene).
fn chords(b: &Aabb) -> Vec<Ray> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut unit = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut on_face = move || {
        let mut p = DVec3::new(unit(), unit(), unit());
        let axis = ((unit() * 3.0) as usize).min(2);
        p[axis] = if unit() < 0.5 { 0.0 } else { 1.0 };
        b.min + (b.max - b.min) * p
    };
    (0..CHORDS)
        .map(|_| {
            let (a, z) = (on_face(), on_face());
            Ray {
                origin: a,
                dir: z - a,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tetrahedron_keeps_its_diagonal_slabs_and_a_box_keeps_none() {
        let root = Aabb::new(DVec3::splat(-2.0), DVec3::splat(2.0));
        // Four small boxes at alternate corners of the unit cube: a tetrahedron's hull.
        let corners = [
            [1.0, 1.0, 1.0],
            [-1.0, -1.0, 1.0],
            [-1.0, 1.0, -1.0],
            [1.0, -1.0, -1.0],
        ];
        let tet: Vec<Aabb> = corners
            .iter()
            .map(|c| {
                let c = DVec3::from_array(*c);
                Aabb::new(c - 0.01, c + 0.01)
            })
            .collect();
        let h = Hull::of(&tet, root, 1e-9);
        assert!(
            h.slabs.iter().any(|s| s.n == [1.0, 1.0, 1.0]),
            "{:?}",
            h.slabs
        );
        // A ray across the box's empty corner (-1, -1, -1) only (x + y + z
        // = -2.7 there, where the tetrahedron has x + y + z >= -1) misses the hull.
        let d = DVec3::new(1.0, -1.0, 0.0).normalize();
        let ray = Ray {
            origin: DVec3::new(-0.9, -0.9, -0.9) - d,
            dir: d,
        };
        let inv = [1.0 / d.x, 1.0 / d.y, f64::NAN];
        assert!(h.bounds.clip_inv(&ray, inv, 0.0, f64::INFINITY).is_some());
        assert_eq!(h.clip(&ray, inv, 0.0, f64::INFINITY), None);
        // One through a vertex's box still enters.
        let ray = Ray {
            origin: DVec3::new(1.0, 1.0, -5.0),
            dir: DVec3::Z,
        };
        let inv = [f64::NAN, f64::NAN, 1.0];
        assert!(h.clip(&ray, inv, 0.0, f64::INFINITY).is_some());
        // The corners span the hull: in every direction they reach at least
        // as far as any point inside it, and no further than a hair outside.
        let corners = h.corners();
        let mut seed = 7u64;
        let mut unit = move || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let inside: Vec<DVec3> = (0..20_000)
            .map(|_| {
                h.bounds.min + (h.bounds.max - h.bounds.min) * DVec3::new(unit(), unit(), unit())
            })
            .filter(|&p| {
                h.slabs
                    .iter()
                    .all(|s| (s.lo..=s.hi).contains(&dot(&s.n, p)))
            })
            .collect();
        assert!(inside.len() > 2000, "{}", inside.len());
        for _ in 0..300 {
            let u = DVec3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5);
            let reach = |ps: &[DVec3]| {
                ps.iter()
                    .map(|p| u.dot(*p))
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            assert!(reach(&corners) >= reach(&inside), "direction {u}");
        }
        for p in &corners {
            assert!(p.cmpge(h.bounds.min - 1e-5).all() && p.cmple(h.bounds.max + 1e-5).all());
            for s in &h.slabs {
                assert!(dot(&s.n, *p) >= s.lo - 1e-5 && dot(&s.n, *p) <= s.hi + 1e-5);
            }
        }
        // Without slabs: the box's eight corners.
        let b = Hull::with(h.bounds, &[]);
        assert_eq!(b.corners().len(), 8);
        // All eight corners of the cube: no diagonal cuts anything off.
        let cube: Vec<Aabb> = (0..8)
            .map(|i| {
                let c = DVec3::new(
                    if i & 1 == 0 { -1.0 } else { 1.0 },
                    if i & 2 == 0 { -1.0 } else { 1.0 },
                    if i & 4 == 0 { -1.0 } else { 1.0 },
                );
                Aabb::new(c - 0.01, c + 0.01)
            })
            .collect();
        assert!(Hull::of(&cube, root, 1e-9).slabs.is_empty());
        // No objects: the cube, no slabs.
        let empty = Hull::of(&[], root, 1e-9);
        assert_eq!(empty.bounds, root);
        assert!(empty.slabs.is_empty());
    }
}
