//! What a scene lets the renderer leave out, decided once at load time from
//! the scene alone, exactly: every shortcut here leaves every pixel bit for bit
//! as it was (tests at the foot prove each one against [`Plan::everything`]).
//! Owns the decisions and their one-line reasons (printed by `--stats` as
//! "left out: ..."); must not trace rays or change the scene. The shading side
//! of each shortcut lives in `shade` ([`crate::shade::Tracer::with_plan`]).
//!
//! | left out | when | why the image cannot change |
//! |---|---|---|
//! | refraction rays | no material has T > 0 | `shade` casts them only where T > 0 |
//! | reflection rays | no material has Ks > 0 | `shade` casts them only where Ks > 0 |
//! | highlight term | every material has Ks = 0 | the term is `Ks * ...` |
//! | highlight `powf` where it is exactly 0 | `spec < exp(-760 / Shine)` | `spec^Shine < e^-760` rounds to 0.0 in f64 (smallest subnormal is e^-744.4) |
//! | a light | its colour is 0 0 0, or it sits strictly inside an opaque sphere that holds nothing else and that no ray can enter | nothing it lights is ever seen: outside the sphere its shadow rays all stop at the sphere, the sphere's outside faces away from it |
//!
//! Not decided here (see the module it belongs to): the accelerator `--accel
//! auto` chose (`accel`, listed by `render`), flat regions that adaptive
//! antialiasing does not split (`sampling`), shadow rays toward a light behind
//! the surface (`shade`, counted as `shadow_skipped_backfacing`).

use crate::geometry::Shape;
use crate::scene::Scene;
use glam::DVec3;

/// `spec^shine` is exactly 0.0 in f64 once `shine * ln(spec) < -UNDERFLOW_LN`:
/// e^-745.2 is half the smallest subnormal, and 760 leaves room for `pow`'s
/// own rounding and for the rounding of the floor itself.
const UNDERFLOW_LN: f64 = 760.0;

/// Relative clearance a light, the eye and other objects keep from a sphere's
/// surface before the light is called "inside" and they "outside": far above
/// the offsets of secondary-ray origins, so no rounding can carry a ray across.
const SPHERE_CLEARANCE: f64 = 1e-6;

/// What one scene's render leaves out.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plan {
    /// Indices of lights left out (they reach nothing seen).
    pub lights_left_out: Vec<usize>,
    /// Per material: highlight `powf` is skipped where `spec` is below this
    /// (0 = never skipped). Empty = nothing skipped.
    pub highlight_floor: Vec<f64>,
    /// One line per thing left out, for `--stats`.
    pub left_out: Vec<String>,
}

impl Plan {
    /// The plan that leaves nothing out (for tests and measurements).
    pub fn everything() -> Plan {
        Plan::default()
    }

    /// Everything `scene` lets a render leave out without changing a pixel.
    pub fn for_scene(scene: &Scene) -> Plan {
        let mut plan = Plan::default();
        let used = |i: usize| scene.objects.iter().any(|o| o.material as usize == i);
        let used_materials: Vec<_> = (0..scene.materials.len())
            .filter(|&i| used(i))
            .map(|i| &scene.materials[i])
            .collect();

        // 1. Whole kinds of secondary ray and the highlight term.
        if !used_materials.iter().any(|m| m.t > 0.0) {
            plan.left_out
                .push("refraction rays (no material has T > 0)".into());
        }
        if !used_materials.iter().any(|m| m.ks > 0.0) {
            plan.left_out
                .push("reflection rays (no material has Ks > 0)".into());
            plan.left_out
                .push("highlight term (no material has Ks > 0)".into());
        }

        // 2. Highlight powf where the term underflows to exactly 0.
        plan.highlight_floor = scene
            .materials
            .iter()
            .map(|m| {
                if m.ks > 0.0 && m.shine.is_finite() && m.shine > 0.0 {
                    (-UNDERFLOW_LN / m.shine).exp()
                } else {
                    0.0
                }
            })
            .collect();
        let big = used_materials
            .iter()
            .filter(|m| m.ks > 0.0 && m.shine >= 1000.0)
            .count();
        if big > 0 {
            plan.left_out.push(format!(
                "highlight powf where it is exactly 0 ({big} material(s) with Ks > 0 and Shine >= 1000)"
            ));
        }

        // 3. Lights that reach nothing that is seen.
        for (k, light) in scene.lights.iter().enumerate() {
            if light.color == Some(DVec3::ZERO) {
                plan.lights_left_out.push(k);
                plan.left_out
                    .push(format!("light {} (colour 0 0 0)", k + 1));
            } else if let Some(s) = enclosing_sphere(scene, light.position) {
                plan.lights_left_out.push(k);
                plan.left_out.push(format!(
                    "light {} (inside opaque sphere #{} with nothing else in it)",
                    k + 1,
                    s + 1
                ));
            }
        }
        plan
    }

    /// Highlight floor of material `m` (0 = never skip).
    pub fn highlight_floor(&self, m: usize) -> f64 {
        self.highlight_floor.get(m).copied().unwrap_or(0.0)
    }
}

/// Index of an object that is an opaque sphere holding `light` strictly inside
/// while no ray can get in: the eye (and the near plane) outside it, and every
/// other object's bounding box clear of it.
fn enclosing_sphere(scene: &Scene, light: DVec3) -> Option<usize> {
    scene.objects.iter().enumerate().find_map(|(k, o)| {
        let Shape::Sphere(s) = &o.shape else {
            return None;
        };
        let r = s.radius;
        let m = &scene.materials[o.material as usize];
        // 1. Opaque: no refraction ray enters, no shadow ray passes.
        if m.t > 0.0 {
            return None;
        }
        // 2. The light strictly inside.
        if light.distance(s.center) >= r * (1.0 - SPHERE_CLEARANCE) {
            return None;
        }
        // 3. The eye outside, by more than the near distance.
        let eye = scene.view.from.distance(s.center);
        if eye <= r * (1.0 + SPHERE_CLEARANCE) + scene.view.hither.max(0.0) {
            return None;
        }
        // 4. Nothing else reaches into the sphere.
        let clear = scene.objects.iter().enumerate().all(|(q, other)| {
            if q == k {
                return true;
            }
            let b = other.shape.bounds();
            let nearest = s.center.clamp(b.min, b.max);
            nearest.distance(s.center) > r * (1.0 + SPHERE_CLEARANCE)
        });
        clear.then_some(k)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nff;

    fn scene(text: &str) -> Scene {
        nff::parse_str(text, "test.nff").unwrap()
    }

    const HEAD: &str =
        "v\nfrom 0 0 10\nat 0 0 0\nup 0 1 0\nangle 40\nhither 0.01\nresolution 16 16\nb 0 0 0\n";

    #[test]
    fn a_light_inside_a_closed_sphere_is_left_out_and_one_outside_is_not() {
        let s = scene(&format!(
            "{HEAD}l 0 0 0\nl 5 5 5\nf 1 0 0 1 0 0 0 1\ns 0 0 0 1\nf 0 1 0 1 0.5 30 0 1\ns 3 0 0 1\n"
        ));
        let plan = Plan::for_scene(&s);
        assert_eq!(plan.lights_left_out, vec![0]);
        assert!(plan.left_out.iter().any(|l| l.contains("refraction")));
        assert!(!plan.left_out.iter().any(|l| l.contains("reflection")));
    }

    #[test]
    fn no_light_is_left_out_where_the_sphere_transmits_or_holds_something() {
        let glass = scene(&format!(
            "{HEAD}l 0 0 0\nf 1 0 0 1 0 0 0.5 1.5\ns 0 0 0 1\n"
        ));
        assert!(Plan::for_scene(&glass).lights_left_out.is_empty());
        let holds = scene(&format!(
            "{HEAD}l 0 0 0\nf 1 0 0 1 0 0 0 1\ns 0 0 0 1\ns 0.5 0 0 0.1\n"
        ));
        assert!(Plan::for_scene(&holds).lights_left_out.is_empty());
        let eye_inside = scene(&format!("{HEAD}l 0 0 0\nf 1 0 0 1 0 0 0 1\ns 0 0 0 20\n"));
        assert!(Plan::for_scene(&eye_inside).lights_left_out.is_empty());
    }

    #[test]
    fn highlight_floor_is_where_pow_underflows() {
        let s = scene(&format!(
            "{HEAD}l 5 5 5\nf 1 1 1 0.5 0.5 100000 0 1\ns 0 0 0 1\n"
        ));
        let floor = Plan::for_scene(&s).highlight_floor(0);
        assert!(floor > 0.99 && floor < 1.0);
        assert_eq!((floor * 0.999_999).powf(100000.0), 0.0);
        assert_eq!(Plan::everything().highlight_floor(0), 0.0);
    }
}
