//! Octree extremes: thousands of objects crowded into one point (the depth
//! limit stops the split; nodes and memory stay bounded), a scene that is one
//! flat polygon (a degenerate bounding box), and objects exactly on the
//! root's split planes — each built and walked by both octree searches,
//! agreeing with brute force hit for hit, and rendering finite pixels.

use glam::DVec3;
use octofarm_shared::accel::{Accel, AccelKind, Query};
use octofarm_shared::counters::Counters;
use octofarm_shared::geometry::Ray;
use octofarm_shared::{RenderSettings, Renderer, Scene, nff};
use std::time::Instant;

const VIEW: &str =
    "v\nfrom 0.3 0.4 5\nat 0 0 0\nup 0 1 0\nangle 40\nhither 0\nresolution 32 32\nl 3 4 5\n";

fn stat(accel: &Accel, key: &str) -> f64 {
    let (_, v) = accel
        .build_stats()
        .into_iter()
        .find(|(k, _)| *k == key)
        .unwrap_or_else(|| panic!("no stat `{key}`"));
    v.parse().unwrap()
}

/// Rays from around the scene toward points near `focus`: nearest hits and
/// shadow answers must match brute force exactly.
fn agree_with_brute(name: &str, scene: &Scene, focus: DVec3, spread: f64) {
    let params = Default::default();
    let brute = Accel::build(scene, AccelKind::Brute, &params);
    let mut seed = 0x1234_5678_9abc_def0u64;
    let mut unit = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for kind in [AccelKind::Glassner, AccelKind::Threaded] {
        let accel = Accel::build(scene, kind, &params);
        let mut c = Counters::default();
        for k in 0..3000 {
            let o = focus + DVec3::new(unit(), unit(), unit()) * 4.0;
            let mut target = focus + DVec3::new(unit(), unit(), unit()) * spread;
            if k % 3 == 0 {
                target.x = o.x; // axis-parallel components
            }
            if target == o {
                continue;
            }
            let ray = Ray::new(o, target - o);
            let (a, b) = (
                accel
                    .intersect(
                        &scene.objects,
                        &ray,
                        &Query::new(0.0, f64::INFINITY),
                        &mut c,
                    )
                    .0,
                brute
                    .intersect(
                        &scene.objects,
                        &ray,
                        &Query::new(0.0, f64::INFINITY),
                        &mut c,
                    )
                    .0,
            );
            assert_eq!(
                a.map(|h| (h.object, h.t.to_bits())),
                b.map(|h| (h.object, h.t.to_bits())),
                "{name}, {kind}: ray {k}"
            );
            let far = (target - o).length();
            assert_eq!(
                accel
                    .occluder(&scene.objects, &ray, &Query::new(0.0, far), None, &mut c)
                    .is_some(),
                brute
                    .occluder(&scene.objects, &ray, &Query::new(0.0, far), None, &mut c)
                    .is_some(),
                "{name}, {kind}: shadow ray {k}"
            );
        }
    }
}

fn render_finite(name: &str, scene: Scene) {
    for accel in [AccelKind::Glassner, AccelKind::Threaded] {
        let r = Renderer::new(
            scene.clone(),
            &RenderSettings {
                accel,
                ..RenderSettings::default()
            },
        )
        .unwrap();
        let px = r.render_rows(0..r.height()).pixels;
        assert!(
            px.iter().flatten().all(|v| v.is_finite()),
            "{name}, {accel}: NaN pixel"
        );
    }
}

#[test]
fn thousands_of_objects_in_one_point_stop_at_the_depth_limit() {
    let mut text = String::from(VIEW);
    text.push_str("f 0.8 0.3 0.3 0.8 0.2 10 0 0\ns -2 -2 -2 0.1\ns 2 2 2 0.1\n");
    for k in 0..5000 {
        // 5,000 spheres sharing (almost) one centre and radius.
        text.push_str(&format!(
            "s {:e} 0 0 {:e}\n",
            k as f64 * 1e-12,
            0.01 + k as f64 * 1e-9
        ));
    }
    let scene = nff::parse_str(&text, "crowd.nff").unwrap();
    let started = Instant::now();
    let accel = Accel::build(&scene, AccelKind::Threaded, &Default::default());
    let build = started.elapsed();
    let depth = stat(&accel, "octree depth reached");
    let nodes = stat(&accel, "octree nodes");
    let memory = stat(&accel, "octree memory (bytes)");
    // Only the voxels the crowd's shells pass through split, and the split
    // stops at the depth limit however many objects a voxel still holds.
    assert!(
        depth <= stat(&accel, "octree max tree depth"),
        "depth {depth}"
    );
    assert!(
        stat(&accel, "octree max objects in a leaf") > 1000.0,
        "the crowd cannot be split apart"
    );
    assert!(nodes <= 20_000.0, "{nodes} nodes for depth {depth}");
    assert!(memory < 64e6, "{memory} bytes");
    assert!(build.as_secs_f64() < 30.0, "build took {build:?}");
    agree_with_brute("crowd", &scene, DVec3::ZERO, 0.05);
    render_finite("crowd", scene);
}

#[test]
fn a_single_flat_polygon_has_a_degenerate_box_and_still_works() {
    let text = format!("{VIEW}f 0.3 0.8 0.3 0.8 0 1 0 0\np 4 -1 -1 0 1 -1 0 1 1 0 -1 1 0\n");
    let scene = nff::parse_str(&text, "flat.nff").unwrap();
    agree_with_brute("flat", &scene, DVec3::ZERO, 1.2);
    render_finite("flat", scene);
}

#[test]
fn objects_exactly_on_split_planes_are_found_from_both_sides() {
    // The scene's cube is centred on the origin, so x = 0, y = 0 and z = 0
    // are the root's split planes: put polygons in them and spheres centred on them.
    let text = format!(
        "{VIEW}f 0.8 0.8 0.8 0.8 0 1 0 0\n\
         p 4 -2 -2 0 2 -2 0 2 2 0 -2 2 0\n\
         p 4 0 -2 -2 0 2 -2 0 2 2 0 -2 2\n\
         p 3 -2 0 -2 2 0 -2 0 0 2\n\
         s 0 0 0 0.5\ns 1 0 0 0.3\ns 0 1 1 0.25\ns -2 -2 -2 0.1\ns 2 2 2 0.1\n"
    );
    let scene = nff::parse_str(&text, "planes.nff").unwrap();
    agree_with_brute("split planes", &scene, DVec3::ZERO, 2.0);
    render_finite("split planes", scene);
}
