//! Numerical stability: a scene moved far from the origin (1e5, 1e7) or
//! scaled (1e-4, 1e4) renders the same image (PSNR >= 50 dB against the
//! original), with a radius-1e6 ground sphere, glass, a mirror and shadows;
//! and no pixel is NaN or infinite on any of them.

use glam::DVec3;
use octofarm_shared::{RenderSettings, Renderer, nff};

/// The test scene with every position mapped by `p * scale + offset`.
fn scene_text(scale: f64, offset: DVec3) -> String {
    let p = |x: f64, y: f64, z: f64| {
        let q = DVec3::new(x, y, z) * scale + offset;
        format!("{:.17e} {:.17e} {:.17e}", q.x, q.y, q.z)
    };
    let r = |v: f64| format!("{:.17e}", v * scale);
    [
        format!(
            "v\nfrom {}\nat {}\nup 0 1 0\nangle 40\nhither {}\nresolution 64 64",
            p(0.0, 2.0, 9.0),
            p(0.0, 0.8, 0.0),
            r(0.01)
        ),
        "b 0.1 0.12 0.2".into(),
        format!("l {}", p(-4.0, 8.0, 6.0)),
        format!("l {} 0.4 0.4 0.4", p(5.0, 6.0, 2.0)),
        // Ground: a radius-1e6 sphere whose top is y = 0.
        "f 0.8 0.75 0.6 0.9 0 1 0 1".into(),
        format!("s {} {}", p(0.0, -1e6, 0.0), r(1e6)),
        // Glass ball.
        "f 0.9 0.9 1 0.05 0.1 60 0.9 1.5".into(),
        format!("s {} {}", p(-1.2, 1.0, 0.5), r(1.0)),
        // Diffuse ball with a highlight, casting a shadow.
        "f 0.9 0.2 0.1 0.8 0.2 20 0 0".into(),
        format!("s {} {}", p(1.3, 0.7, -0.4), r(0.7)),
        // A mirror quad behind.
        "f 0.9 0.9 0.9 0.1 0.85 200 0 0".into(),
        format!(
            "p 4 {} {} {} {}",
            p(-3.0, 0.0, -2.0),
            p(3.0, 0.0, -2.0),
            p(3.0, 3.0, -2.5),
            p(-3.0, 3.0, -2.5)
        ),
        // A cone and a triangle.
        "f 0.2 0.7 0.3 0.9 0 1 0 0".into(),
        format!(
            "c {} {} {} {}",
            p(2.4, 0.0, 1.2),
            r(0.4),
            p(2.4, 1.4, 1.2),
            r(0.05)
        ),
        format!(
            "p 3 {} {} {}",
            p(-2.8, 0.0, 2.0),
            p(-1.8, 0.0, 2.6),
            p(-2.3, 1.2, 2.2)
        ),
    ]
    .join("\n")
}

fn render(text: &str) -> Vec<[f32; 3]> {
    let scene = nff::parse_str(text, "invariance.nff").unwrap();
    let r = Renderer::new(scene, &RenderSettings::default()).unwrap();
    r.render_rows(0..r.height()).pixels
}

fn psnr(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    let mse: f64 = a
        .iter()
        .zip(b)
        .flat_map(|(x, y)| {
            (0..3).map(move |k| (x[k].clamp(0.0, 1.0) as f64 - y[k].clamp(0.0, 1.0) as f64).powi(2))
        })
        .sum::<f64>()
        / (a.len() * 3) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (1.0 / mse).log10()
    }
}

#[test]
fn translated_and_scaled_scenes_render_the_same_image() {
    let base = render(&scene_text(1.0, DVec3::ZERO));
    assert!(
        base.iter().flatten().all(|v| v.is_finite()),
        "NaN or inf in the base image"
    );
    let mut distinct: Vec<[u32; 3]> = base.iter().map(|p| p.map(f32::to_bits)).collect();
    distinct.sort();
    distinct.dedup();
    assert!(
        distinct.len() > 200,
        "the base image is too plain to test anything"
    );
    for (name, scale, offset) in [
        ("translated by 1e5", 1.0, DVec3::new(1e5, -1e5, 1e5)),
        ("translated by 1e7", 1.0, DVec3::new(1e7, 1e7, -1e7)),
        ("scaled by 1e-4", 1e-4, DVec3::ZERO),
        ("scaled by 1e4", 1e4, DVec3::ZERO),
        (
            "scaled by 1e4 and translated by 1e7",
            1e4,
            DVec3::splat(1e7),
        ),
    ] {
        let img = render(&scene_text(scale, offset));
        assert!(
            img.iter().flatten().all(|v| v.is_finite()),
            "{name}: NaN or inf"
        );
        let db = psnr(&base, &img);
        println!("{name}: PSNR {db:.1} dB");
        assert!(db >= 50.0, "{name}: PSNR {db:.1} dB < 50 dB");
    }
}
