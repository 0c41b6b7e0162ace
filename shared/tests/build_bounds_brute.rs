//! Octrees whose build the limits stopped early still answer exactly as
//! brute force: on every adversarial family, nearest hits (object and
//! distance, bit for bit) and shadow answers of seeded rays agree for both
//! searches, and small scenes render the same image as with brute force.

use octofarm_shared::accel::{Accel, AccelKind, OctreeParams, Query};
use octofarm_shared::counters::Counters;
use octofarm_shared::geometry::Ray;
use octofarm_shared::measure::adversarial::{FAMILIES, Family, Rng, scene};
use octofarm_shared::{RenderSettings, Renderer, Scene};

/// `rays` seeded rays from outside and inside the scene toward points of
/// the cube of side 1.2 around the origin.
fn agree(name: &str, s: &Scene, rays: usize) {
    let params = OctreeParams::default();
    let brute = Accel::build(s, AccelKind::Brute, &params);
    let mut rng = Rng::new(99);
    for kind in [AccelKind::Threaded, AccelKind::Glassner] {
        let accel = Accel::build(s, kind, &params);
        let mut c = Counters::default();
        for k in 0..rays {
            let o = if k % 4 == 0 {
                rng.in_cube(0.6)
            } else {
                rng.direction() * 3.0
            };
            let target = rng.in_cube(0.6);
            if target == o {
                continue;
            }
            let ray = Ray::new(o, target - o);
            let (a, b) = (
                accel
                    .intersect(&s.objects, &ray, &Query::new(0.0, f64::INFINITY), &mut c)
                    .0,
                brute
                    .intersect(&s.objects, &ray, &Query::new(0.0, f64::INFINITY), &mut c)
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
                    .occluder(&s.objects, &ray, &Query::new(0.0, far), None, &mut c)
                    .is_some(),
                brute
                    .occluder(&s.objects, &ray, &Query::new(0.0, far), None, &mut c)
                    .is_some(),
                "{name}, {kind}: shadow ray {k}"
            );
        }
    }
}

#[test]
fn hits_agree_with_brute_force_on_every_family() {
    // Proves: every family's bounded tree finds brute force's nearest hit
    // and shadow answer, from 2 objects to a tree the budget stopped.
    for &family in FAMILIES {
        for (n, rays) in [(2, 300), (17, 1000), (300, 1000), (5_000, 200)] {
            agree(&format!("{family}, n {n}"), &scene(family, n, 5), rays);
        }
    }
}

#[test]
fn small_adversarial_scenes_render_as_with_brute_force() {
    // Proves: a whole render (item buffer, light buffer, reflections)
    // over a bounded tree gives brute force's image, pixel for pixel.
    for &family in FAMILIES {
        let s = scene(family, 20, 8);
        let image = |accel| {
            let settings = RenderSettings {
                accel,
                width: Some(48),
                height: Some(48),
                ..Default::default()
            };
            let r = Renderer::new(s.clone(), &settings).unwrap();
            r.render_rows(0..r.height()).pixels
        };
        let want = image(AccelKind::Brute);
        for kind in [AccelKind::Threaded, AccelKind::Glassner] {
            assert!(image(kind) == want, "{family}, {kind}: image differs");
        }
        // The scene is seen: not every pixel is the background (needles
        // and slivers are far thinner than a pixel, and may not be).
        assert!(
            family == Family::Slivers || want.iter().any(|p| *p != want[0]),
            "{family}: a blank image"
        );
    }
}
