//! Seeded scenes that are hard for an octree to build: objects that
//! coincide, nearly coincide, are nested, share one point, overlap over a
//! large area, are needles and slivers, or are a few huge objects among
//! many tiny ones. Used by the build-bound tests and `examples/bench_build`.
//! Owns the families and their generator; must not build or render.
//!
//! Every scene has objects of size about 1 around the origin, seen from
//! `(0.3, 0.4, 5)` with one light; the same family, `n` and seed give the
//! same scene.

use crate::geometry::{Shape, Sphere, Triangle};
use crate::scene::{Object, Scene};
use glam::DVec3;

/// A family of adversarial scenes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Family {
    /// `n` copies of one sphere of radius 0.5.
    DuplicateSpheres,
    /// `n` copies of one triangle.
    DuplicateTriangles,
    /// `n` spheres of radius 0.5 whose centres are within the given
    /// fraction of their size of one point.
    Near(f64),
    /// `n` spheres around one centre, radii evenly from 0.5 to 1.
    Concentric,
    /// `n` triangles of size about 1 with one vertex each at the origin.
    ThroughPoint,
    /// `n` spheres of radius 0.5 to 1 centred in a cube of side 1: each
    /// overlaps nearly all the others.
    Overlapping,
    /// `n` needle triangles (length 1, width 1e-7) and slivers (three
    /// nearly collinear vertices) across a cube of side 1.
    Slivers,
    /// 8 spheres and triangles of size 1e3 whose surfaces cross a cube of
    /// side 1 holding `n - 8` spheres of radius 1e-3.
    HugeAmongTiny,
}

/// Every family, with the near-coincidence offsets from 1e-9 to 1e-2.
pub const FAMILIES: &[Family] = &[
    Family::DuplicateSpheres,
    Family::DuplicateTriangles,
    Family::Near(1e-9),
    Family::Near(1e-6),
    Family::Near(1e-4),
    Family::Near(1e-2),
    Family::Concentric,
    Family::ThroughPoint,
    Family::Overlapping,
    Family::Slivers,
    Family::HugeAmongTiny,
];

impl std::fmt::Display for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Family::DuplicateSpheres => f.write_str("duplicate spheres"),
            Family::DuplicateTriangles => f.write_str("duplicate triangles"),
            Family::Near(e) => write!(f, "near ({e:e})"),
            Family::Concentric => f.write_str("concentric"),
            Family::ThroughPoint => f.write_str("through one point"),
            Family::Overlapping => f.write_str("overlapping"),
            Family::Slivers => f.write_str("needles and slivers"),
            Family::HugeAmongTiny => f.write_str("huge among tiny"),
        }
    }
}

/// SplitMix64: a small seeded generator (the same stream on every machine).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in the cube `[-h, h)^3`.
    pub fn in_cube(&mut self, h: f64) -> DVec3 {
        DVec3::new(self.range(-h, h), self.range(-h, h), self.range(-h, h))
    }

    /// A uniformly random unit vector.
    pub fn direction(&mut self) -> DVec3 {
        loop {
            let p = self.in_cube(1.0);
            let l = p.length_squared();
            if l > 1e-6 && l <= 1.0 {
                return p / l.sqrt();
            }
        }
    }
}

/// The view, light and material every family's scene has.
const HEADER: &str = "v\nfrom 0.3 0.4 5\nat 0 0 0\nup 0 1 0\nangle 40\nhither 0.001\n\
     resolution 64 64\nl 3 4 5\nf 0.8 0.3 0.3 0.8 0.2 10 0 0\n";

fn sphere(c: DVec3, r: f64) -> Object {
    Object {
        shape: Shape::Sphere(Sphere::new(c, r).expect("a finite sphere")),
        material: 0,
    }
}

/// A triangle, or `None` when it is too degenerate to be one.
fn triangle(v: [DVec3; 3]) -> Option<Object> {
    Some(Object {
        shape: Shape::Triangle(Triangle::new(v, None)?),
        material: 0,
    })
}

/// The scene of `family` with `n` objects (at least 2), from `seed`.
pub fn scene(family: Family, n: usize, seed: u64) -> Scene {
    let n = n.max(2);
    let mut rng = Rng::new(seed ^ 0x5eed);
    let mut scene = crate::nff::parse_str(HEADER, "adversarial.nff").expect("the header parses");
    let objects: Vec<Object> = match family {
        Family::DuplicateSpheres => vec![sphere(DVec3::ZERO, 0.5); n],
        Family::DuplicateTriangles => {
            let t = triangle([
                DVec3::new(-0.5, -0.4, 0.1),
                DVec3::new(0.6, -0.3, -0.2),
                DVec3::new(0.1, 0.5, 0.3),
            ])
            .expect("a triangle");
            vec![t; n]
        }
        Family::Near(e) => (0..n)
            .map(|_| sphere(rng.direction() * e * rng.unit(), 0.5))
            .collect(),
        Family::Concentric => (0..n)
            .map(|k| sphere(DVec3::ZERO, 0.5 * (1.0 + k as f64 / n as f64)))
            .collect(),
        Family::ThroughPoint => (0..n)
            .map(|_| {
                loop {
                    let v = [DVec3::ZERO, rng.direction(), rng.direction()];
                    if let Some(t) = triangle(v) {
                        break t;
                    }
                }
            })
            .collect(),
        Family::Overlapping => (0..n)
            .map(|_| sphere(rng.in_cube(0.5), rng.range(0.5, 1.0)))
            .collect(),
        Family::Slivers => (0..n)
            .map(|k| {
                loop {
                    let a = rng.in_cube(0.5);
                    let d = rng.direction();
                    let side = d.cross(rng.direction()).normalize_or_zero();
                    let v = if k % 2 == 0 {
                        // A needle: long edge 1, width 1e-7.
                        [a, a + d, a + d * 0.5 + side * 1e-7]
                    } else {
                        // A sliver: the middle vertex 1e-7 off the long edge.
                        [a, a + d * 0.3 + side * 1e-7, a + d]
                    };
                    if let Some(t) = triangle(v) {
                        break t;
                    }
                }
            })
            .collect(),
        Family::HugeAmongTiny => {
            let mut out: Vec<Object> = (0..4)
                .map(|_| {
                    // Radius 1e3, surface through a point of the cluster.
                    let d = rng.direction();
                    sphere(rng.in_cube(0.5) + d * 1e3, 1e3)
                })
                .collect();
            while out.len() < 8 {
                let c = rng.in_cube(0.5);
                if let Some(t) = triangle([
                    c + rng.direction() * 1e3,
                    c + rng.direction() * 1e3,
                    c + rng.direction() * 1e3,
                ]) {
                    out.push(t);
                }
            }
            out.extend((8..n).map(|_| sphere(rng.in_cube(0.5), 1e-3)));
            out.truncate(n);
            out
        }
    };
    scene.objects = objects;
    scene
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_scene_and_n_objects() {
        // Proves: scenes are reproducible and have the count asked for.
        for &f in FAMILIES {
            let (a, b) = (scene(f, 50, 7), scene(f, 50, 7));
            assert_eq!(a.objects.len(), 50, "{f}");
            let bounds =
                |s: &Scene| -> Vec<_> { s.objects.iter().map(|o| o.shape.bounds()).collect() };
            assert_eq!(bounds(&a), bounds(&b), "{f}");
        }
        assert_ne!(
            scene(Family::Overlapping, 20, 1).objects[0].shape.bounds(),
            scene(Family::Overlapping, 20, 2).objects[0].shape.bounds()
        );
    }
}
