//! Differential tests: every octree walk (Glassner's top-down search, the
//! threaded octree with maps 1, 12 and 123) returns exactly what brute force
//! returns (same object, bit-identical distance, ties to the lowest index;
//! `occluded` agrees, whatever start hint a walk is given) on every shipped
//! scene and on seeded random scenes, for primary, secondary, shadow,
//! axis-parallel and voxel-corner rays; and whole images are byte-identical
//! across accelerators. The outline of what the tree holds, which lets
//! primary rays leave out or shorten their walk, changes no hit.

use glam::DVec3;
use octofarm_shared::accel::{Accel, AccelKind, Maps, NONE, OctreeParams, Query, Sight};
use octofarm_shared::camera::Camera;
use octofarm_shared::counters::Counters;
use octofarm_shared::geometry::{Aabb, Cone, Polygon, Ray, Shape, Sphere};
use octofarm_shared::scene::{Object, Scene, View};
use octofarm_shared::{AaMode, RenderSettings, Renderer};
use std::path::{Path, PathBuf};

/// SplitMix64: a tiny seeded generator, enough for test geometry.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn f(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    fn point(&mut self, lo: DVec3, hi: DVec3) -> DVec3 {
        DVec3::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }
    fn dir(&mut self) -> DVec3 {
        loop {
            let d = DVec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let l = d.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return d / l.sqrt();
            }
        }
    }
}

/// The accelerators under test, each beside its name.
fn accelerators(scene: &Scene, params: OctreeParams) -> Vec<(String, Accel)> {
    let mut out = vec![(
        "glassner".to_string(),
        Accel::build(scene, AccelKind::Glassner, &params),
    )];
    for maps in [Maps::M1, Maps::M12, Maps::M123] {
        let p = OctreeParams { maps, ..params };
        out.push((
            format!("threaded-{maps}"),
            Accel::build(scene, AccelKind::Threaded, &p),
        ));
    }
    out
}

/// A nearest-hit answer, comparable bit for bit: object, t, u, v.
type Key = Option<(u32, u64, u64, u64)>;

/// What a nearest-hit query returned, comparable bit for bit.
fn key(h: Option<octofarm_shared::accel::Hit>) -> Key {
    h.map(|h| {
        (
            h.object,
            h.t.to_bits(),
            h.surface.u.to_bits(),
            h.surface.v.to_bits(),
        )
    })
}

/// A hit point lifted off its surface toward `dir` (the test's own offset,
/// independent of the renderer's).
fn lift(p: DVec3, n: DVec3, dir: DVec3) -> DVec3 {
    let side = if n.dot(dir) >= 0.0 { n } else { -n };
    p + side * (p.abs().max_element() * 1e-9 + 1e-12)
}

/// Ray queries of one scene.
#[derive(Default)]
struct Queries {
    /// (ray, tmin) nearest-hit queries.
    nearest: Vec<(Ray, f64)>,
    /// (ray, tmax) shadow queries from tmin = 0.
    shadow: Vec<(Ray, f64)>,
}

/// Check every accelerator against brute force on `q`; panics naming the first disagreement.
fn check(label: &str, scene: &Scene, accels: &[(String, Accel)], q: &Queries) {
    let brute = Accel::build(scene, AccelKind::Brute, &OctreeParams::default());
    let objs = &scene.objects;
    let mut c = Counters::default();
    let want: Vec<_> = q
        .nearest
        .iter()
        .map(|(r, tmin)| {
            key(brute
                .intersect(objs, r, &Query::new(*tmin, f64::INFINITY), &mut c)
                .0)
        })
        .collect();
    let want_sh: Vec<_> = q
        .shadow
        .iter()
        .map(|(r, tmax)| {
            brute
                .occluder(objs, r, &Query::new(0.0, *tmax), None, &mut c)
                .is_some()
        })
        .collect();
    for (name, a) in accels {
        let mut c = Counters::default();
        for (i, (r, tmin)) in q.nearest.iter().enumerate() {
            let got = key(a
                .intersect(objs, r, &Query::new(*tmin, f64::INFINITY), &mut c)
                .0);
            assert_eq!(
                got, want[i],
                "{label}: {name} nearest #{i} differs from brute: ray {r:?} tmin {tmin}"
            );
        }
        for (i, (r, tmax)) in q.shadow.iter().enumerate() {
            let got = a
                .occluder(objs, r, &Query::new(0.0, *tmax), None, &mut c)
                .is_some();
            assert_eq!(
                got, want_sh[i],
                "{label}: {name} occluded #{i} differs from brute: ray {r:?} tmax {tmax}"
            );
        }
        check_hints(label, name, a, objs, q, (&want, &want_sh));
        assert_eq!(c.octree_fallbacks, 0, "{label}: {name} gave up a walk");
    }
}

/// Start hints never change an answer: every query again with the leaf the
/// previous query's walk ended in, with its own walk's start leaf (which
/// surely holds its start point), and with a random node index (inner nodes
/// and indices past the end included) as the hint.
fn check_hints(
    label: &str,
    name: &str,
    a: &Accel,
    objs: &[Object],
    q: &Queries,
    (want, want_sh): (&[Key], &[bool]),
) {
    let nodes = match a {
        Accel::Octree(o) => o.tree().nodes.len(),
        Accel::Brute(_) => return,
    };
    let mut rng = Rng(7);
    let mut c = Counters::default();
    let mut prev = NONE;
    for (i, (r, tmin)) in q.nearest.iter().enumerate() {
        let range = (*tmin, f64::INFINITY);
        let q = Query::new(range.0, range.1);
        let (h, leaves) = a.intersect(objs, r, &q.from_leaf(prev), &mut c);
        let random = rng.below(nodes + 2) as u32;
        for (hint, h) in [
            (prev, h),
            (
                leaves.start,
                a.intersect(objs, r, &q.from_leaf(leaves.start), &mut c).0,
            ),
            (random, a.intersect(objs, r, &q.from_leaf(random), &mut c).0),
        ] {
            assert_eq!(
                key(h),
                want[i],
                "{label}: {name} nearest #{i} with start hint {hint} differs from brute"
            );
        }
        if leaves.end != NONE {
            prev = leaves.end;
        }
    }
    for (i, (r, tmax)) in q.shadow.iter().enumerate() {
        let random = rng.below(nodes + 2) as u32;
        for hint in [prev, random] {
            let q = Query::new(0.0, *tmax).from_leaf(hint);
            let got = a.occluder(objs, r, &q, None, &mut c).is_some();
            assert_eq!(
                got, want_sh[i],
                "{label}: {name} occluder #{i} with start hint {hint} differs from brute"
            );
        }
    }
    if name.starts_with("threaded") {
        assert!(c.start_hints > 0, "{label}: {name} never used a start hint");
    } else {
        assert_eq!(c.start_hints, 0, "{label}: {name} used a start hint");
    }
    assert_eq!(
        c.octree_fallbacks, 0,
        "{label}: {name} gave up a hinted walk"
    );
}

/// A nearest ray and a shadow segment aimed at `target`: from a random
/// point of `lo..hi` (`k % 3 == 0`), from a random direction, or from nearly
/// in an axis plane through the target (grazing).
fn aim_at(q: &mut Queries, rng: &mut Rng, target: DVec3, k: usize, (lo, hi): (DVec3, DVec3)) {
    let origin = match k % 3 {
        0 => rng.point(lo, hi),
        1 => target + rng.dir() * (hi - lo).max_element(),
        _ => {
            let mut o = target + rng.dir() * (hi - lo).max_element();
            let a = rng.below(3);
            o[a] = target[a] + (rng.f() - 0.5) * 1e-9;
            o
        }
    };
    if let Some(d) = (target - origin).try_normalize() {
        q.nearest.push((Ray { origin, dir: d }, 0.0));
        q.shadow.push((
            Ray { origin, dir: d },
            (target - origin).length() * rng.range(0.5, 1.5),
        ));
    }
}

/// Rays of every kind for `scene`: primary through `pixels` pixels, secondary
/// from random inside points and from primary hits, axis-parallel, aimed at
/// surface extremes, voxel corners and edge midpoints of `tree_of`, and shadow rays.
fn queries(scene: &Scene, tree_of: &Accel, rng: &mut Rng, n: usize) -> Queries {
    let mut q = Queries::default();
    let b = scene.bounds();
    let (lo, hi) = (
        b.min - (b.max - b.min) * 0.05,
        b.max + (b.max - b.min) * 0.05,
    );
    let brute = Accel::build(scene, AccelKind::Brute, &OctreeParams::default());
    let mut c = Counters::default();
    // 1. Primary rays through random pixels (the camera at 64x64, in the
    //    scene's own coordinates: a renderer's camera is camera-relative).
    let cam = Camera::new(&scene.view, 64, 64);
    for _ in 0..n {
        let ray = cam.pixel_ray(rng.below(64) as u32, rng.below(64) as u32);
        q.nearest.push((ray, cam.hither));
        // 2. A secondary ray from its hit, and a shadow ray toward a light or a random point.
        if let Some(h) = brute
            .intersect(
                &scene.objects,
                &ray,
                &Query::new(cam.hither, f64::INFINITY),
                &mut c,
            )
            .0
        {
            let p = ray.at(h.t);
            let (ng, _) = scene.objects[h.object as usize]
                .shape
                .normals(p, &h.surface);
            let d = rng.dir();
            q.nearest.push((
                Ray {
                    origin: lift(p, ng, d),
                    dir: d,
                },
                0.0,
            ));
            let target = match scene.lights.first() {
                Some(l) if rng.f() < 0.5 => l.position,
                _ => rng.point(lo, hi),
            };
            let to = target - p;
            let dist = to.length();
            if dist > 0.0 {
                let l = to / dist;
                q.shadow.push((
                    Ray {
                        origin: lift(p, ng, l),
                        dir: l,
                    },
                    dist,
                ));
            }
        }
    }
    // 3. Random secondary rays from inside the cube, and random shadow segments.
    for _ in 0..n {
        q.nearest.push((
            Ray {
                origin: rng.point(lo, hi),
                dir: rng.dir(),
            },
            0.0,
        ));
        let (a, z) = (rng.point(lo, hi), rng.point(lo, hi));
        if (z - a).length() > 0.0 {
            q.shadow.push((
                Ray {
                    origin: a,
                    dir: (z - a).normalize(),
                },
                (z - a).length(),
            ));
        }
    }
    // 4. Axis-parallel rays, both signs, from inside and from outside.
    for k in 0..n / 2 {
        let axis = k % 3;
        let mut d = DVec3::ZERO;
        d[axis] = if rng.f() < 0.5 { 1.0 } else { -1.0 };
        let mut o = rng.point(lo, hi);
        if k % 2 == 0 {
            o[axis] = if d[axis] > 0.0 {
                lo[axis] - 1.0
            } else {
                hi[axis] + 1.0
            };
        }
        q.nearest.push((Ray { origin: o, dir: d }, 0.0));
        q.shadow.push((
            Ray { origin: o, dir: d },
            rng.range(0.0, 2.0) * (hi - lo).max_element(),
        ));
    }
    // 5. Rays aimed at the scene bounds' corners, edge midpoints and faces
    //    (the walks start and stop on those bounds grown by the tolerance),
    //    from outside and from inside, grazing ones included.
    for k in 0..n / 2 {
        let mut target = b.min;
        for a in 0..3 {
            match rng.below(4) {
                0 => {}
                1 => target[a] = b.max[a],
                2 => target[a] = (b.min[a] + b.max[a]) * 0.5,
                _ => target[a] = rng.range(b.min[a], b.max[a]),
            }
        }
        aim_at(&mut q, rng, target, k, (lo, hi));
    }
    // 6. Rays aimed at the points where objects' surfaces reach furthest
    //    (triangle and polygon vertices and edge midpoints, a sphere's six
    //    poles, points on a cone's rims): the faces of the bounds of a leaf's
    //    content (a walk skips a leaf whose content the ray misses), grazing
    //    ones included.
    for k in 0..n / 2 {
        let o = &scene.objects[rng.below(scene.objects.len())];
        let target = match &o.shape {
            Shape::Triangle(t) => {
                let v = t.vertices();
                let (i, j) = (rng.below(3), rng.below(3));
                (v[i] + v[j]) * 0.5
            }
            Shape::Polygon(p) => {
                let (i, j) = (rng.below(p.vertices.len()), rng.below(p.vertices.len()));
                (p.vertices[i] + p.vertices[j]) * 0.5
            }
            Shape::Sphere(sp) => {
                let mut d = DVec3::ZERO;
                d[rng.below(3)] = if rng.f() < 0.5 { 1.0 } else { -1.0 };
                sp.center + d * sp.radius
            }
            Shape::Cone(c) => {
                let u = (c.apex - c.base).normalize().any_orthonormal_vector();
                if rng.f() < 0.5 {
                    c.base + u * c.base_radius
                } else {
                    c.apex - u * c.apex_radius
                }
            }
        };
        aim_at(&mut q, rng, target, k, (lo, hi));
    }
    // 7. Rays aimed at voxel corners and edge midpoints, and axis-parallel rays along voxel edges.
    if let Accel::Octree(o) = tree_of {
        let nodes = &o.tree().nodes;
        for k in 0..n {
            let node = &nodes[rng.below(nodes.len())];
            let mut target = node.min;
            for a in 0..3 {
                match rng.below(3) {
                    0 => {}
                    1 => target[a] += node.size,
                    _ => target[a] += node.size * 0.5,
                }
            }
            let origin = if k % 2 == 0 {
                rng.point(lo, hi)
            } else {
                target + rng.dir() * (hi - lo).max_element()
            };
            if let Some(d) = (target - origin).try_normalize() {
                q.nearest.push((Ray { origin, dir: d }, 0.0));
                q.shadow.push((
                    Ray { origin, dir: d },
                    (target - origin).length() * rng.range(0.5, 1.5),
                ));
            }
            // Along an edge of the voxel: two coordinates on voxel planes.
            let axis = rng.below(3);
            let mut o = target;
            o[axis] = lo[axis] - 1.0;
            let mut d = DVec3::ZERO;
            d[axis] = 1.0;
            q.nearest.push((Ray { origin: o, dir: d }, 0.0));
        }
    }
    q
}

fn scene_files() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut files = Vec::new();
    for dir in ["spd", "thesis"] {
        for e in std::fs::read_dir(root.join(dir)).expect("scenes dir") {
            let p = e.expect("entry").path();
            if p.extension().is_some_and(|x| x == "nff") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

/// An empty scene with a camera looking at the origin from -z, to fill with objects.
fn empty_scene() -> Scene {
    let text = "v\nfrom 0.3 0.2 -30\nat 0 0 0\nup 0 1 0\nangle 45\nhither 0.01\nresolution 64 64\nl 5 20 -10\nf 1 1 1 1 0 1 0 1\n";
    octofarm_shared::nff::parse_str(text, "random").expect("scene")
}

fn push(scene: &mut Scene, shape: Option<Shape>) {
    if let Some(shape) = shape {
        scene.objects.push(Object { shape, material: 0 });
    }
}

fn sphere(c: DVec3, r: f64) -> Option<Shape> {
    Sphere::new(c, r).map(Shape::Sphere)
}

/// A random seeded scene of every shape kind: scattered spheres, a dense
/// cluster of tiny spheres, triangles, convex and concave polygons, cones and
/// cylinders, objects on the cube's mid planes, and duplicates (exact ties).
fn random_scene(seed: u64) -> Scene {
    let mut rng = Rng(seed);
    let mut s = empty_scene();
    let box_lo = DVec3::splat(-10.0);
    let box_hi = DVec3::splat(10.0);
    // Bounds symmetric about 0 so the cube's first split planes are x, y, z = 0.
    push(&mut s, sphere(box_lo, 0.5));
    push(&mut s, sphere(box_hi, 0.5));
    for _ in 0..60 {
        push(
            &mut s,
            sphere(rng.point(box_lo, box_hi), rng.range(0.05, 2.0)),
        );
    }
    // A cluster: forces deep subdivision.
    let cc = rng.point(DVec3::splat(-5.0), DVec3::splat(5.0));
    for _ in 0..80 {
        push(
            &mut s,
            sphere(cc + rng.dir() * rng.range(0.0, 0.8), rng.range(0.01, 0.08)),
        );
    }
    // Triangles and convex polygons.
    for _ in 0..50 {
        let c = rng.point(box_lo, box_hi);
        let n = 3 + rng.below(4);
        let (u, v) = {
            let d = rng.dir();
            d.any_orthonormal_pair()
        };
        let r = rng.range(0.2, 3.0);
        let verts = (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                c + (u * a.cos() + v * a.sin()) * r
            })
            .collect();
        push(&mut s, Polygon::shape(verts, None));
    }
    // Concave polygons: stars and a U.
    for _ in 0..15 {
        let c = rng.point(box_lo, box_hi);
        let (u, v) = rng.dir().any_orthonormal_pair();
        let (r0, r1) = (rng.range(0.5, 3.0), rng.range(0.1, 0.5));
        let verts = (0..10)
            .map(|i| {
                let a = i as f64 / 10.0 * std::f64::consts::TAU;
                let r = if i % 2 == 0 { r0 } else { r0 * r1 };
                c + (u * a.cos() + v * a.sin()) * r
            })
            .collect();
        push(&mut s, Polygon::shape(verts, None));
    }
    let u_shape = [
        [0.0, 0.0],
        [3.0, 0.0],
        [3.0, 3.0],
        [2.0, 3.0],
        [2.0, 1.0],
        [1.0, 1.0],
        [1.0, 3.0],
        [0.0, 3.0],
    ];
    push(
        &mut s,
        Polygon::shape(
            u_shape
                .iter()
                .map(|p| DVec3::new(p[0] - 4.0, p[1] - 1.0, 2.5))
                .collect(),
            None,
        ),
    );
    // Cones and cylinders.
    for k in 0..30 {
        let b = rng.point(box_lo, box_hi);
        let a = b + rng.dir() * rng.range(0.3, 4.0);
        let rb = rng.range(0.05, 1.5);
        let ra = match k % 3 {
            0 => rb,
            1 => 0.0,
            _ => rng.range(0.0, 1.5),
        };
        push(&mut s, Cone::new(b, rb, a, ra).map(Shape::Cone));
    }
    // On the mid planes: axis-aligned quads in x = 0, y = 0, z = 0, spheres
    // centred on them, a triangle with an edge along an axis.
    for axis in 0..3 {
        let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
        let corner = |x: f64, y: f64| {
            let mut p = DVec3::ZERO;
            p[a1] = x;
            p[a2] = y;
            p
        };
        push(
            &mut s,
            Polygon::shape(
                vec![
                    corner(-3.0, -3.0),
                    corner(3.0, -3.0),
                    corner(3.0, 3.0),
                    corner(-3.0, 3.0),
                ],
                None,
            ),
        );
        push(
            &mut s,
            Polygon::shape(
                vec![corner(0.0, 0.0), corner(5.0, 0.0), corner(0.0, 5.0)],
                None,
            ),
        );
        let mut c = DVec3::ZERO;
        c[axis] = 6.0;
        push(&mut s, sphere(c, 1.0));
    }
    // Duplicates: exact ties, the lower index must win.
    for _ in 0..20 {
        let j = rng.below(s.objects.len());
        let o = s.objects[j].clone();
        let at = rng.below(s.objects.len() + 1);
        s.objects.insert(at, o);
    }
    s
}

#[test]
fn every_shipped_scene_agrees_with_brute_force() {
    // Proves: on every scene in scenes/spd and scenes/thesis, all octree walks equal brute force.
    let files = scene_files();
    assert!(
        files.len() >= 30,
        "expected the shipped scenes, found {}",
        files.len()
    );
    for (k, path) in files.iter().enumerate() {
        let scene = octofarm_shared::nff::load(path).expect("load");
        let accels = accelerators(&scene, OctreeParams::default());
        let mut rng = Rng(1000 + k as u64);
        // Fewer rays where brute force is expensive.
        let n = if scene.objects.len() > 2000 {
            400
        } else {
            1500
        };
        let q = queries(&scene, &accels[3].1, &mut rng, n);
        check(&path.display().to_string(), &scene, &accels, &q);
    }
}

#[test]
fn random_scenes_agree_with_brute_force() {
    // Proves: on seeded random scenes of every shape (clusters, concave polygons,
    // cones, objects on split planes, exact duplicates), with shallow and deep
    // trees, every walk equals brute force for every kind of ray.
    for seed in 0..12u64 {
        let scene = random_scene(seed);
        let params = match seed % 3 {
            0 => OctreeParams::default(),
            1 => OctreeParams {
                max_objects: 2,
                max_depth: 10,
                maps: Maps::M123,
            },
            _ => OctreeParams {
                max_objects: 1,
                max_depth: 4,
                maps: Maps::M123,
            },
        };
        let accels = accelerators(&scene, params);
        let mut rng = Rng(seed.wrapping_mul(77) + 5);
        let q = queries(&scene, &accels[3].1, &mut rng, 2500);
        check(&format!("random scene {seed}"), &scene, &accels, &q);
    }
}

#[test]
fn objects_kept_apart_from_the_tree_agree_with_brute_force() {
    // Proves: a floor far wider than the rest of the scene is kept out of the
    // tree (tested before every walk), and every walk still equals brute
    // force, ties included: small squares lying exactly in the floor's plane,
    // of lower index, must still win where they cover it.
    for seed in 0..3u64 {
        let mut scene = empty_scene();
        let square = |x: f64, y: f64, h: f64, z: f64| {
            Polygon::shape(
                vec![
                    DVec3::new(x - h, y - h, z),
                    DVec3::new(x + h, y - h, z),
                    DVec3::new(x + h, y + h, z),
                    DVec3::new(x - h, y + h, z),
                ],
                None,
            )
        };
        let mut rng = Rng(seed + 100);
        for _ in 0..6 {
            let (x, y) = (rng.range(-8.0, 8.0), rng.range(-8.0, 8.0));
            push(&mut scene, square(x, y, rng.range(0.5, 3.0), -10.5));
        }
        let rest = random_scene(seed);
        scene.objects.extend(rest.objects);
        // The floor, last: 400 wide under a scene 21 wide.
        push(&mut scene, square(0.0, 0.0, 200.0, -10.5));
        let floor = scene.objects.len() - 1;
        let accels = accelerators(&scene, OctreeParams::default());
        for (name, a) in &accels {
            let stats = a.build_stats();
            let apart = stats
                .iter()
                .find(|(k, _)| *k == "octree objects kept apart");
            assert_eq!(apart.map(|(_, v)| v.as_str()), Some("1"), "{name}");
        }
        let mut rng = Rng(seed.wrapping_mul(31) + 7);
        let mut q = queries(&scene, &accels[3].1, &mut rng, 2500);
        // Rays straight down onto the floor plane, many through the squares,
        // and shadow rays from above the scene down past the floor.
        let brute = Accel::build(&scene, AccelKind::Brute, &OctreeParams::default());
        let mut hits_floor = 0;
        for _ in 0..400 {
            let o = DVec3::new(rng.range(-12.0, 12.0), rng.range(-12.0, 12.0), 30.0);
            let d = DVec3::new(rng.range(-0.05, 0.05), rng.range(-0.05, 0.05), -1.0).normalize();
            let r = Ray::new(o, d);
            let mut c = Counters::default();
            let h = brute
                .intersect(&scene.objects, &r, &Query::new(1e-9, f64::INFINITY), &mut c)
                .0;
            hits_floor += h.is_some_and(|h| h.object as usize == floor) as usize;
            q.nearest.push((r, 1e-9));
            q.shadow.push((r, 50.0));
        }
        assert!(hits_floor > 50, "rays must reach the floor ({hits_floor})");
        check(
            &format!("floor kept apart, seed {seed}"),
            &scene,
            &accels,
            &q,
        );
    }
}

#[test]
fn rays_inside_split_planes_agree_with_brute_force() {
    // Proves: rays lying exactly in the cube's mid planes and along their
    // intersection lines (voxel faces and edges of every level) find brute force's hit.
    let scene = random_scene(99);
    let accels = accelerators(
        &scene,
        OctreeParams {
            max_objects: 2,
            max_depth: 8,
            maps: Maps::M123,
        },
    );
    let mut rng = Rng(4242);
    let mut q = Queries::default();
    for _ in 0..20000 {
        let mut o = rng.point(DVec3::splat(-11.0), DVec3::splat(11.0));
        let mut d = rng.dir();
        let zero = rng.below(3);
        o[zero] = 0.0;
        d[zero] = 0.0;
        if rng.f() < 0.3 {
            let other = (zero + 1) % 3;
            o[other] = 0.0;
            d[other] = 0.0;
        }
        let Some(d) = d.try_normalize() else { continue };
        q.nearest.push((Ray { origin: o, dir: d }, 0.0));
        q.shadow
            .push((Ray { origin: o, dir: d }, rng.range(0.0, 30.0)));
    }
    check("split planes", &scene, &accels, &q);
}

#[test]
fn images_are_byte_identical_across_accelerators() {
    // Proves: whole Whitted renders (shadows, reflection, refraction) are the
    // same bytes with brute force, Glassner's search and the threaded octree.
    for name in [
        "thesis/table5-100sph.nff",
        "thesis/image2.nff",
        "thesis/glass.nff",
        "spd/mount-2.nff",
        "spd/rings-2.nff",
        "spd/tree-2.nff",
        "spd/gears-1.nff",
        "spd/jacks-2.nff",
        "spd/lattice-2.nff",
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenes")
            .join(name);
        let scene = octofarm_shared::nff::load(&path).expect("load");
        let render = |accel: AccelKind, maps: Maps| {
            let settings = RenderSettings {
                width: Some(64),
                height: Some(64),
                accel,
                octree: OctreeParams {
                    maps,
                    ..OctreeParams::default()
                },
                ..Default::default()
            };
            let r = Renderer::new(scene.clone(), &settings).expect("renderer");
            r.render_rows(0..r.height()).pixels
        };
        let want = render(AccelKind::Brute, Maps::M123);
        for (accel, maps) in [
            (AccelKind::Glassner, Maps::M123),
            (AccelKind::Threaded, Maps::M1),
            (AccelKind::Threaded, Maps::M12),
            (AccelKind::Threaded, Maps::M123),
            (AccelKind::Auto, Maps::M123),
        ] {
            let got = render(accel, maps);
            let same = got
                .iter()
                .zip(&want)
                .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
            assert!(
                same,
                "{name}: {accel} (maps {maps}) image differs from brute force"
            );
        }
    }
}

#[test]
fn antialiased_images_are_byte_identical_with_the_item_buffer_or_the_outline() {
    // Proves: the eye rays of renders, jittered (4 spp) and adaptive (pixel
    // corners shared with neighbours, subdivided), which test only what
    // their pixel lists in the item buffer, or, where there is no buffer,
    // skip their walk outside the octree's outline and start it at a
    // piece's `near` inside it (`Renderer::without_items`), give the same
    // bytes as brute force (which has neither), on scenes with most rays beside them (tetra-3), a floor
    // kept apart (balls-2), and walks that start late (teapot-6, glass).
    let scenes: Vec<(&str, Scene)> = [
        "spd/tetra-3.nff",
        "spd/balls-2.nff",
        "spd/teapot-6.nff",
        "thesis/glass.nff",
    ]
    .iter()
    .map(|name| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenes")
            .join(name);
        (*name, octofarm_shared::nff::load(&path).expect("load"))
    })
    .collect();
    for (name, scene) in scenes {
        for (spp, aa, walk) in [
            (4, AaMode::None, false),
            (1, AaMode::Adaptive, false),
            (4, AaMode::None, true),
            (1, AaMode::Adaptive, true),
        ] {
            let render = |accel: AccelKind| {
                let settings = RenderSettings {
                    width: Some(40),
                    height: Some(36),
                    accel,
                    spp,
                    aa,
                    ..Default::default()
                };
                let mut r = Renderer::new(scene.clone(), &settings).expect("renderer");
                if walk {
                    r.without_items();
                }
                r.render_rows(0..r.height())
            };
            let (want, got) = (render(AccelKind::Brute), render(AccelKind::Threaded));
            if walk {
                assert_eq!(got.counters.rays_listed, 0, "{name}: a buffer");
                assert!(
                    got.counters.rays_outside_outline > 0,
                    "{name}: no ray left out"
                );
            } else {
                assert_eq!(
                    got.counters.rays_listed, got.counters.rays_primary,
                    "{name}: not every eye ray used the buffer"
                );
            }
            let same = got
                .pixels
                .iter()
                .zip(&want.pixels)
                .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
            assert!(
                same,
                "{name} ({spp} spp, {aa:?}, walk {walk}): image differs from brute force"
            );
            assert_eq!(
                got.counters.rays_primary, want.counters.rays_primary,
                "{name}"
            );
        }
    }
}

#[test]
fn eye_rays_from_the_item_buffer_hit_what_brute_force_hits() {
    // Proves: `Accel::items` and `Accel::intersect_listed` (what the
    // benchmark's and the renderer's eye rays use when there is a buffer)
    // are exact: a ray through any point of a pixel's square (its centre,
    // its corners, points inside) tested against only the objects the
    // pixel lists, nearest first and stopping at the first `near` past its
    // hit, hits what brute force over every object hits, on every shipped
    // scene and on random scenes (objects kept apart included), from the
    // scene's camera and from random cameras inside, near and far from it.
    let scenes = shipped_and_random_scenes();
    let (mut views, mut rays, mut hits, mut stopped) = (0, 0u64, 0u64, 0u64);
    let (w, h) = (32, 24);
    for (k, (label, scene)) in scenes.iter().enumerate() {
        let (accel, b) = threaded_and_hull(scene);
        let brute = Accel::build(scene, AccelKind::Brute, &OctreeParams::default());
        let mut rng = Rng(7000 + k as u64);
        let objs = &scene.objects;
        for view in views_around(scene, (b.min, b.max), &mut rng, 6) {
            let cam = Camera::new(&view, w, h);
            let Some(items) = accel.items(objs, &cam) else {
                continue;
            };
            views += 1;
            let range = (cam.hither, f64::INFINITY);
            let mut c = Counters::default();
            for j in 0..h {
                for i in 0..w {
                    let (x, y) = (f64::from(i), f64::from(j));
                    let points = [
                        (x + 0.5, y + 0.5),
                        (x, y),
                        (x + 1.0, y),
                        (x, y + 1.0),
                        (x + 1.0, y + 1.0),
                        (x + rng.range(0.0, 1.0), y + rng.range(0.0, 1.0)),
                    ];
                    for (px, py) in points {
                        let ray = cam.ray_through(px, py);
                        let want = key(brute
                            .intersect(objs, &ray, &Query::new(range.0, range.1), &mut c)
                            .0);
                        let q = Query::new(range.0, range.1);
                        let sight = Sight::Listed(&items, i, j);
                        let (got, _) = accel.intersect_eye(objs, &ray, &q, sight, &mut c);
                        assert_eq!(
                            key(got),
                            want,
                            "{label}: point ({px}, {py}) of pixel ({i}, {j}) from {:?}",
                            view.from
                        );
                        rays += 1;
                        hits += got.is_some() as u64;
                        // The search stopped before the end of the list.
                        stopped +=
                            got.is_some_and(|g| items.listed(i, j).any(|e| e.near > g.t)) as u64;
                    }
                }
            }
        }
    }
    // Not vacuous: most views have a buffer, many rays hit, and many stop
    // early in their list.
    assert!(views > 100, "{views} views with an item buffer");
    assert!(hits > 50_000, "{hits} hits of {rays} rays");
    assert!(stopped > 10_000, "{stopped} searches stopped early");
}

#[test]
fn shadow_rays_from_the_light_buffer_are_blocked_exactly_when_brute_force_says() {
    // Proves: `Accel::light_buffer` and `Accel::occluder_listed` (what the
    // renderer's shadow rays use in scenes where nothing transmits) are
    // exact: a shadow ray from a point towards a light, tested against only
    // what its direction from the light lists (and the objects every ray
    // tests), is blocked exactly when brute force over every object says
    // so. On every shipped scene and on random scenes, for the scene's
    // lights and random ones (inside, beside and far from the scene, and
    // inside objects); the rays leave hit points moved off their surface as
    // the tracer moves them (which tilts them a hair off the light's line)
    // and random points of the scene's bounds.
    let scenes = shipped_and_random_scenes();
    let (mut rays, mut blocked, mut listed) = (0u64, 0u64, 0u64);
    for (k, (label, scene)) in scenes.iter().enumerate() {
        let (accel, b) = threaded_and_hull(scene);
        let brute = Accel::build(scene, AccelKind::Brute, &OctreeParams::default());
        let (centre, radius) = ((b.min + b.max) * 0.5, (b.max - b.min).length() * 0.5);
        let objs = &scene.objects;
        let mut rng = Rng(9000 + k as u64);
        let mut lights: Vec<DVec3> = scene.lights.iter().map(|l| l.position).collect();
        for far in [0.3, 1.2, 5.0] {
            lights.push(centre + rng.dir() * radius * far);
        }
        let inside = objs[rng.below(objs.len())].shape.bounds();
        lights.push((inside.min + inside.max) * 0.5);
        for light in lights {
            let Some(lb) = accel.light_buffer(objs, light, usize::MAX) else {
                continue;
            };
            let mut c = Counters::default();
            for n in 0..300 {
                // A point on a surface (off it, as the tracer moves it) or
                // anywhere in the bounds.
                let p = if n % 3 == 0 {
                    rng.point(b.min, b.max)
                } else {
                    let ray = Ray::new(centre + rng.dir() * radius * 2.0, rng.dir());
                    let Some(h) = brute
                        .intersect(objs, &ray, &Query::new(0.0, f64::INFINITY), &mut c)
                        .0
                    else {
                        continue;
                    };
                    let p = ray.at(h.t);
                    let to = light - p;
                    let m = objs[h.object as usize].shape.magnitude();
                    octofarm_shared::geometry::offset_origin(p, rng.dir(), to, m)
                };
                let to = light - p;
                let dist = to.length();
                if dist.is_nan() || dist <= 0.0 {
                    continue;
                }
                let shadow = Ray {
                    origin: p,
                    dir: to / dist,
                };
                let want = brute
                    .occluder(objs, &shadow, &Query::new(0.0, dist), None, &mut c)
                    .is_some();
                let got = accel
                    .occluder(objs, &shadow, &Query::new(0.0, dist), Some(&lb), &mut c)
                    .is_some();
                assert_eq!(
                    got, want,
                    "{label}: shadow ray from {p:?} to light {light:?}"
                );
                rays += 1;
                blocked += want as u64;
            }
            listed += c.shadow_rays_listed;
        }
    }
    // Not vacuous: many rays, many blocked, many answered by the buffers.
    assert!(rays > 20_000, "{rays} shadow rays");
    assert!(blocked > 5_000, "{blocked} blocked");
    assert!(listed > 20_000, "{listed} answered from a light buffer");
}

/// Eye rays of a `w x h` image from `view` through the pixels the threaded
/// octree's outline leaves out hit what the objects kept apart give them,
/// and those through a piece of its spans hit the same when their walk
/// starts at the piece's `near`: (rays left out, rays started later).
fn check_outline(
    label: &str,
    scene: &Scene,
    accel: &Accel,
    view: &View,
    (w, h): (u32, u32),
) -> (u64, u64) {
    let cam = Camera::new(view, w, h);
    let Some(outline) = accel.outline(&cam) else {
        return (0, 0);
    };
    let objs = &scene.objects;
    let range = (cam.hither, f64::INFINITY);
    let (mut left_out, mut later) = (0, 0);
    let mut c = Counters::default();
    for j in (0..h).step_by(2) {
        let rows = j..(j + 2).min(h);
        let spans = outline.spans(rows.clone(), w);
        for row in rows {
            for i in 0..w {
                let ray = cam.pixel_ray(i, row);
                let want = key(accel
                    .intersect(objs, &ray, &Query::new(range.0, range.1), &mut c)
                    .0);
                let got = match spans.iter().find(|s| s.cols.contains(&i)) {
                    Some(s) => {
                        later += (s.near > range.0) as u64;
                        let q = Query::new(range.0, range.1);
                        accel
                            .intersect_eye(objs, &ray, &q, Sight::Beyond(s.near), &mut c)
                            .0
                    }
                    None => {
                        left_out += 1;
                        let q = Query::new(range.0, range.1);
                        accel.intersect_eye(objs, &ray, &q, Sight::Apart, &mut c).0
                    }
                };
                assert_eq!(
                    key(got),
                    want,
                    "{label}: pixel ({i}, {row}) from {:?}",
                    view.from
                );
            }
        }
    }
    (left_out, later)
}

/// The threaded octree of `scene` and the bounds of its hull.
fn threaded_and_hull(scene: &Scene) -> (Accel, Aabb) {
    let accel = Accel::build(scene, AccelKind::Threaded, &OctreeParams::default());
    let Accel::Octree(o) = &accel else {
        unreachable!("threaded is an octree")
    };
    let b = o.tree().hull.bounds;
    (accel, b)
}

/// Every shipped scene and six random ones, with their names.
fn shipped_and_random_scenes() -> Vec<(String, Scene)> {
    let mut scenes: Vec<(String, Scene)> = scene_files()
        .iter()
        .map(|p| {
            (
                p.display().to_string(),
                octofarm_shared::nff::load(p).expect("load"),
            )
        })
        .collect();
    scenes.extend((0..6u64).map(|seed| (format!("random scene {seed}"), random_scene(seed))));
    scenes
}

/// Views of `scene` from random points inside, near and far from its
/// bounds `b`, looking near its centre, with random up vectors and angles.
fn views_around(scene: &Scene, b: (DVec3, DVec3), rng: &mut Rng, n: usize) -> Vec<View> {
    let centre = (b.0 + b.1) * 0.5;
    let radius = (b.1 - b.0).length() * 0.5;
    let mut out = vec![scene.view.clone()];
    while out.len() < n {
        let far = [0.2, 0.9, 1.5, 3.0, 30.0][rng.below(5)];
        let from = centre + rng.dir() * radius * far;
        let at = centre + rng.dir() * radius * rng.range(0.0, 0.6);
        let up = rng.dir();
        if (at - from).normalize().cross(up).length() < 0.1 {
            continue;
        }
        out.push(View {
            from,
            at,
            up,
            angle_deg: rng.range(15.0, 120.0),
            hither: scene.view.hither,
            resolution: (32, 24),
        });
    }
    out
}

#[test]
fn eye_rays_left_out_by_the_outline_or_started_at_its_near_hit_the_same() {
    // Proves: `Accel::outline` (what the benchmark's primary rays use) is
    // exact: a pixel it leaves out sees nothing in the tree, and a pixel in
    // one of its pieces sees nothing in the tree nearer than the piece's
    // `near`, on every shipped scene and on random scenes (objects kept
    // apart included), from the scene's camera and from random cameras
    // inside, near and far from the scene.
    let scenes = shipped_and_random_scenes();
    let (mut left_out, mut later, mut seen) = (0, 0, 0);
    for (k, (label, scene)) in scenes.iter().enumerate() {
        let (accel, b) = threaded_and_hull(scene);
        let mut rng = Rng(4000 + k as u64);
        for view in views_around(scene, (b.min, b.max), &mut rng, 6) {
            let (l, n) = check_outline(label, scene, &accel, &view, (32, 24));
            seen += accel.outline(&Camera::new(&view, 32, 24)).is_some() as u64;
            left_out += l;
            later += n;
        }
    }
    // Not vacuous: most views have an outline, which leaves many rays out
    // and starts many walks later.
    assert!(seen > 100, "{seen} views with an outline");
    assert!(left_out > 50_000, "{left_out} rays left out");
    assert!(later > 20_000, "{later} walks started later");
}
