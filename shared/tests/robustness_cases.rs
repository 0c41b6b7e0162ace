//! Numerical stability on stiff and extreme cases: shading extremes (camera
//! inside a sphere and inside glass, nested dielectrics, total internal
//! reflection, a clear T = 1 / ior = 1 object, ior = 0 on opaque materials,
//! Shine = 100000, lights inside objects, zero lights) and degenerate input,
//! each rendered without a NaN or infinite pixel; and every shipped scene
//! likewise.

use octofarm_shared::{RenderSettings, Renderer, nff};
use std::path::PathBuf;

const VIEW: &str =
    "v\nfrom 0 1 6\nat 0 0.5 0\nup 0 1 0\nangle 50\nhither 0.001\nresolution 40 40\n";

fn render_text(text: &str) -> Vec<[f32; 3]> {
    let scene = nff::parse_str(text, "case.nff").unwrap_or_else(|e| panic!("{e}"));
    let r = Renderer::new(scene, &RenderSettings::default()).unwrap();
    r.render_rows(0..r.height()).pixels
}

fn assert_finite(name: &str, px: &[[f32; 3]]) {
    let bad = px
        .iter()
        .filter(|p| !p.iter().all(|v| v.is_finite()))
        .count();
    assert_eq!(bad, 0, "{name}: {bad} pixels are NaN or infinite");
}

fn max_diff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| (0..3).map(move |k| (x[k] - y[k]).abs()))
        .fold(0.0, f32::max)
}

/// A floor, a diffuse ball and a mirror ball, lit by one light of explicit colour.
const BASE: &str = "l 4 6 5 0.8 0.8 0.8\n\
    f 0.8 0.8 0.7 0.9 0 1 0 0\np 4 -5 0 -5 -5 0 5 5 0 5 5 0 -5\n\
    f 0.9 0.2 0.2 0.7 0.3 30 0 0\ns -1 0.6 0 0.6\n\
    f 0.9 0.9 0.9 0.1 0.9 100000 0 0\ns 1.1 0.7 -0.5 0.7\n";

#[test]
fn shading_extremes_give_finite_pixels() {
    let cases = [
        (
            "camera inside an opaque sphere",
            format!("{VIEW}l 0 1 5\nf 0.6 0.7 0.9 0.8 0.2 10 0 0\ns 0 1 6 3\n"),
        ),
        (
            "camera inside glass",
            format!("{VIEW}{BASE}f 1 1 1 0 0.1 50 0.9 1.5\ns 0 1 6 2\n"),
        ),
        (
            "nested dielectrics",
            format!(
                "{VIEW}{BASE}f 1 1 1 0 0.1 50 0.9 1.5\ns 0 0.8 1 1.2\nf 1 1 1 0 0.1 50 0.9 1.33\ns 0 0.8 1 0.6\n"
            ),
        ),
        (
            "total internal reflection at grazing exits",
            format!(
                "{VIEW}{BASE}f 1 1 1 0 0 1 1 2.4\ns 0 0.8 2 1\np 4 -1 0 1 1 0 1 1 2 1.01 -1 2 1.01\n"
            ),
        ),
        (
            "ior 0 on opaque materials",
            format!("{VIEW}{BASE}f 0.3 0.9 0.3 0.8 0.4 20 0 0\ns 0 2 0 0.5\n"),
        ),
        (
            "Shine 100000 with Ks > 0",
            format!("{VIEW}{BASE}f 0.3 0.3 0.9 0.5 0.5 100000 0 1\ns 0 2 0 0.5\n"),
        ),
        (
            "zero lights",
            format!(
                "{VIEW}f 0.8 0.8 0.7 0.9 0.5 10 0 0\np 4 -5 0 -5 -5 0 5 5 0 5 5 0 -5\ns 0 1 0 1\n"
            ),
        ),
        (
            "light inside a sphere",
            format!("{VIEW}l 0 1 0\nf 0.8 0.8 0.8 0.8 0 1 0 0\ns 0 1 0 0.5\n"),
        ),
        (
            "max depth of glass between mirrors",
            format!(
                "{VIEW}{BASE}f 1 1 1 0 1 1 0 0\np 4 -3 0 -2 3 0 -2 3 3 -2 -3 3 -2\np 4 -3 0 3 -3 3 3 3 3 3 3 0 3\nf 1 1 1 0 0.1 1 0.9 1.5\ns 0 1 0 0.8\n"
            ),
        ),
    ];
    for (name, text) in cases {
        let px = render_text(&text);
        assert_finite(name, &px);
    }
}

#[test]
fn clear_object_with_t_1_and_ior_1_vanishes() {
    let without = render_text(&format!("{VIEW}{BASE}"));
    let with = render_text(&format!("{VIEW}{BASE}f 1 1 1 0 0 1 1 1\ns 0 0.9 1.5 0.8\n"));
    let d = max_diff(&without, &with);
    assert!(
        d < 1e-5,
        "a T = 1, ior = 1, Kd = Ks = 0 ball is visible: max difference {d}"
    );
    // It is really in front of things: a T = 0.5 ball of the same kind shows.
    let half = render_text(&format!(
        "{VIEW}{BASE}f 1 1 1 0 0 1 0.5 1\ns 0 0.9 1.5 0.8\n"
    ));
    assert!(max_diff(&without, &half) > 0.1);
}

#[test]
fn light_inside_a_closed_opaque_object_adds_nothing() {
    let without = render_text(&format!("{VIEW}{BASE}"));
    let boxed = format!("{VIEW}l 0 3 0 1 1 1\n{BASE}f 0.5 0.5 0.5 0.8 0 1 0 0\ns 0 3 0 0.4\n");
    let with = render_text(&boxed);
    let reference = render_text(&format!(
        "{VIEW}{BASE}f 0.5 0.5 0.5 0.8 0 1 0 0\ns 0 3 0 0.4\n"
    ));
    assert_finite("light inside", &with);
    assert_eq!(
        with, reference,
        "a light sealed in a sphere must not light anything"
    );
    assert_ne!(with, without, "the enclosing sphere is visible");
}

#[test]
fn degenerate_input_is_skipped_or_handled_without_nan() {
    let text = format!(
        "{VIEW}{BASE}f 0.5 0.9 0.5 0.8 0.2 10 0 0\n\
         p 3 0 0 0 1 1 1 2 2 2\n\
         p 4 -1 0.1 -1 -1 0.1 -1 1 0.1 1 1 0.1 1\n\
         p 4 -2 0.2 0 -1 0.2 0 -1 0.2 0 -1 1.2 0\n\
         pp 3 0 2 0 0 0 0 1 2 0 0 0 0 0 3 0 0 0 0\n\
         s 1 1 1 0\n\
         c 0 0 0 0.2 0 0 0 0.2\n\
         c 0 0 0 0 0 2 0 0\n\
         s -1 0.6 0 0.6\ns -1 0.6 0 0.6\n\
         p 3 2 0 1 3 0 1 2.5 1 1\np 3 2 0 1 3 0 1 2.5 1 1\n"
    );
    let scene = nff::parse_str(&text, "degenerate.nff").unwrap();
    assert!(
        scene
            .warnings
            .iter()
            .any(|w| w.contains("degenerate polygons")),
        "{:?}",
        scene.warnings
    );
    assert!(
        scene
            .warnings
            .iter()
            .any(|w| w.contains("degenerate spheres"))
    );
    assert!(
        scene
            .warnings
            .iter()
            .any(|w| w.contains("degenerate cones"))
    );
    assert_finite("degenerate input", &render_text(&text));
}

#[test]
fn every_shipped_scene_renders_finite_pixels() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut n = 0;
    for dir in ["spd", "thesis"] {
        for entry in std::fs::read_dir(root.join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "nff") {
                continue;
            }
            let scene = nff::load(&path).unwrap();
            let settings = RenderSettings {
                width: Some(24),
                height: Some(24),
                ..RenderSettings::default()
            };
            let r = Renderer::new(scene, &settings).unwrap();
            assert_finite(&path.display().to_string(), &r.render_rows(0..24).pixels);
            n += 1;
        }
    }
    assert_eq!(n, 36);
}
