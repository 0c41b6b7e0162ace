//! A view f64 cannot resolve is refused, not rendered wrong: an eye 3e-9
//! above a sphere of radius 1e9 (a 1e-9 sphere beside it) fails with an
//! error naming the object and the ratio; the same objects seen from 12
//! units away render, with primary-ray depths exact to f32.

use octofarm_shared::precision::MAX_MAGNITUDE_OVER_DISTANCE;
use octofarm_shared::{Error, RenderSettings, Renderer, nff};

/// The ground sphere (radius 1e9, top at y = 0) and a 1e-9 sphere on it,
/// seen from `from` toward `at`.
fn scene(from: &str, at: &str) -> octofarm_shared::Scene {
    let text = format!(
        "v\nfrom {from}\nat {at}\nup 0 1 0\nangle 40\nhither 1e-12\nresolution 33 33\n\
         l 5 10 -5\nf 0.8 0.8 0.8 0.8 0.2 10 0 0\n\
         s 0 -1e9 0 1e9\ns 1e-8 1e-9 0 1e-9\n"
    );
    nff::parse_str(&text, "precision.nff").unwrap()
}

#[test]
fn an_eye_nanometres_above_a_huge_sphere_is_refused_naming_it() {
    // Proves: magnitude / distance above 2^32 is an error (not an image),
    // and the error says which object and by how much.
    let s = scene("0 3e-9 0", "1 3e-9 1");
    let err = Renderer::new(s, &RenderSettings::default())
        .err()
        .expect("refused");
    let Error::Precision {
        object,
        ref kind,
        ratio,
        distance,
        ..
    } = err
    else {
        panic!("wrong error: {err}");
    };
    assert_eq!((object, kind.as_str()), (1, "sphere"));
    assert!(
        ratio > 1e17 && 1e17 > MAX_MAGNITUDE_OVER_DISTANCE,
        "ratio {ratio:e}"
    );
    assert!(distance < 1e-8, "distance {distance:e}");
    let text = err.to_string();
    assert!(
        text.contains("object 1 (sphere)") && text.contains("magnitude / distance"),
        "{text}"
    );
}

#[test]
fn the_same_objects_from_twelve_units_render_exactly() {
    // Proves: the check is scale-free, not a ban on huge spheres: from 12
    // units the view is accepted and the centre pixel's depth is the
    // distance to the ground (12 sqrt 2) to f32 precision.
    let s = scene("0 12 -12", "0 0 0");
    let r = Renderer::new(s, &RenderSettings::default()).unwrap();
    let depth = r.depth_rows(16..17)[16] as f64;
    let want = 12.0 * std::f64::consts::SQRT_2;
    assert!(
        (depth - want).abs() < 1e-5 * want,
        "depth {depth}, want {want}"
    );
}
