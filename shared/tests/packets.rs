//! Packet tests: every ray of a 2x2 packet (`Accel::intersect4`) gets
//! exactly the hit the single-ray walk and brute force give it (same object,
//! bit-identical distance and surface parameters), for whole images of pixel
//! quads, for quads whose rays part early or straddle direction octants,
//! for quads with rays that miss the cube, and for every octree search.

use glam::DVec3;
use octofarm_shared::accel::{Accel, AccelKind, Hit, Maps, NONE, OctreeParams, Query};
use octofarm_shared::counters::Counters;
use octofarm_shared::geometry::Ray;
use octofarm_shared::scene::Scene;
use octofarm_shared::{RenderSettings, Renderer};
use std::path::Path;

/// A hit, comparable bit for bit.
fn key(h: Option<Hit>) -> Option<(u32, u64, u64, u64)> {
    h.map(|h| {
        (
            h.object,
            h.t.to_bits(),
            h.surface.u.to_bits(),
            h.surface.v.to_bits(),
        )
    })
}

/// Glassner's walk and the threaded walk with each set of maps.
fn octrees(scene: &Scene) -> Vec<(String, Accel)> {
    let params = OctreeParams::default();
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

/// Check each packet of `quads` against brute force and the single-ray walk.
fn check(label: &str, scene: &Scene, quads: &[[Ray; 4]], tmin: f64) {
    let brute = Accel::build(scene, AccelKind::Brute, &OctreeParams::default());
    let objs = &scene.objects;
    let mut c = Counters::default();
    for (name, a) in octrees(scene) {
        let mut cp = Counters::default();
        // Quads in a row chain their start hints, as the benchmark's do.
        let mut hint = NONE;
        let mut hits = 0;
        for (n, quad) in quads.iter().enumerate() {
            let q = Query::new(tmin, f64::INFINITY);
            let (got, _) = a.intersect4(objs, quad, &q, tmin, &mut cp);
            let (hinted, last) = a.intersect4(objs, quad, &q.from_leaf(hint), tmin, &mut cp);
            hint = last;
            hits += got.iter().flatten().count();
            for k in 0..4 {
                assert_eq!(
                    key(hinted[k]),
                    key(got[k]),
                    "{label}: {name} packet #{n} ray {k} differs with start hint"
                );
                let want = key(brute
                    .intersect(objs, &quad[k], &Query::new(tmin, f64::INFINITY), &mut c)
                    .0);
                let single = key(a
                    .intersect(objs, &quad[k], &Query::new(tmin, f64::INFINITY), &mut c)
                    .0);
                assert_eq!(
                    single, want,
                    "{label}: {name} single ray differs from brute"
                );
                assert_eq!(
                    key(got[k]),
                    want,
                    "{label}: {name} packet #{n} ray {k} differs from brute: {:?}",
                    quad[k]
                );
            }
        }
        assert_eq!(cp.octree_fallbacks, 0, "{label}: {name} gave up a walk");
        assert!(hits > 0, "{label}: {name}: no ray hit anything");
        if name.starts_with("threaded") && !quads.is_empty() {
            assert!(
                cp.start_hints > 0,
                "{label}: {name} never took a start hint"
            );
        }
    }
}

/// Every 2x2 pixel quad of `scene`'s camera at `size` x `size`, and the scene
/// those rays are in: the renderer's, moved to camera-relative coordinates
/// (rays from its camera would miss the scene as loaded).
fn pixel_quads(scene: &Scene, size: u32) -> (Vec<[Ray; 4]>, f64, Scene) {
    let r = Renderer::new(
        scene.clone(),
        &RenderSettings {
            width: Some(size),
            height: Some(size),
            ..Default::default()
        },
    )
    .expect("renderer");
    let cam = r.camera();
    let mut quads = Vec::new();
    for j in (0..size).step_by(2) {
        for i in (0..size).step_by(2) {
            quads.push([
                cam.pixel_ray(i, j),
                cam.pixel_ray(i + 1, j),
                cam.pixel_ray(i, j + 1),
                cam.pixel_ray(i + 1, j + 1),
            ]);
        }
    }
    (quads, cam.hither, r.scene().clone())
}

fn load(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes")
        .join(name);
    octofarm_shared::nff::load(&path).expect("load")
}

#[test]
fn pixel_quads_agree_with_brute_force_and_single_rays() {
    // Proves: on scenes of spheres, triangles, polygons and cones, every ray
    // of every pixel quad gets exactly the single-ray and brute-force hit.
    for name in [
        "spd/balls-2.nff",
        "spd/tetra-3.nff",
        "spd/teapot-6.nff",
        "spd/gears-1.nff",
        "spd/tree-2.nff",
        "spd/mount-2.nff",
        "spd/rings-2.nff",
    ] {
        let (quads, hither, scene) = pixel_quads(&load(name), 48);
        check(name, &scene, &quads, hither);
    }
    // tetra-6 has nodes whose `min + size` rounds past the cube's face
    // (`Tree::in_root` false): the lanes' face hops keep the cube test there.
    let (quads, hither, scene) = pixel_quads(&load("spd/tetra-6.nff"), 32);
    check("spd/tetra-6.nff", &scene, &quads, hither);
}

#[test]
fn odd_quads_agree_with_brute_force() {
    // Proves: quads whose rays part at once (wide spread), straddle
    // direction octants (axis-parallel and mixed-sign components), or miss
    // the cube get the single-ray answers.
    let scene = load("spd/balls-2.nff");
    let b = scene.bounds();
    let (lo, hi) = (b.min, b.max);
    let centre = (lo + hi) * 0.5;
    let size = (hi - lo).max_element();
    let eye = centre + DVec3::new(0.31, 0.23, 1.7) * size;
    let ray = |d: DVec3| Ray {
        origin: eye,
        dir: d.normalize(),
    };
    let to = |p: DVec3| ray(p - eye);
    let mut quads = Vec::new();
    for k in 0..40 {
        let f = k as f64 / 40.0;
        let p = lo + (hi - lo) * DVec3::new(f, 1.0 - f, 0.5 * f);
        // Wide spread: the four rays go to different corners of the scene.
        quads.push([to(p), to(lo), to(hi), to(centre)]);
        // Octant straddling: components of both signs around zero.
        let d = (p - eye).normalize();
        quads.push([
            ray(DVec3::new(1e-3, d.y, d.z)),
            ray(DVec3::new(-1e-3, d.y, d.z)),
            ray(DVec3::new(0.0, d.y, d.z)),
            ray(d),
        ]);
        // Some rays miss the cube (pointing away from the scene).
        quads.push([to(p), ray(eye - p), to(centre), ray(eye - centre)]);
    }
    check("balls-2 odd quads", &scene, &quads, 1e-6);
}
