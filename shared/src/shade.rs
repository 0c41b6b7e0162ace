//! Whitted shading: ambient, diffuse and Phong highlights per light with
//! shadow rays, mirror reflection weighted by Ks, refraction weighted by T
//! (Snell's law, total internal reflection reflects instead), the ray tree cut
//! at a maximum depth or where a ray's weight in the pixel falls below the
//! cutoff. Owns the shading model and the shadow cache; must not choose
//! pixels or build accelerators.

use crate::accel::light_buffer::LightBuffer;
use crate::accel::{Accel, NONE, Query, Sight, test_object};
use crate::counters::Counters;
use crate::geometry::{Ray, offset_origin};
use crate::plan::Plan;
use crate::scene::Scene;
use glam::DVec3;
use std::cell::Cell;

/// Ray-tree levels the shadow cache keeps apart (deeper levels share the last).
const CACHE_LEVELS: usize = 16;
/// An empty shadow-cache slot.
const NO_OCCLUDER: u32 = u32::MAX;

/// The shading parameters of a render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadeParams {
    /// Deepest ray-tree level (the eye ray is level 1).
    pub max_depth: u32,
    /// Secondary rays whose weight in the pixel falls below this are not cast (0 = never cut).
    pub cutoff: f64,
    /// Ambient intensity (the term is `ambient * Kd * colour`: NFF has no Ka,
    /// so the diffuse weight stands in for it, and a clear T = 1, Kd = 0
    /// object adds nothing of its own).
    pub ambient: f64,
}

/// Mirror direction of `d` about unit normal `n`: `R = I - 2(N.I)N`.
#[inline]
pub fn reflect(d: DVec3, n: DVec3) -> DVec3 {
    d - n * (2.0 * n.dot(d))
}

/// Refracted direction of unit `d` through unit normal `n` (facing against
/// `d`) with `eta = n1 / n2`, or `None` at total internal reflection.
/// Snell: `c1 = -N.I`, `c2 = sqrt(1 - eta^2 (1 - c1^2))`, `T = eta I + (eta c1 - c2) N`.
#[inline]
pub fn refract(d: DVec3, n: DVec3, eta: f64) -> Option<DVec3> {
    let c1 = -n.dot(d);
    let k = 1.0 - eta * eta * (1.0 - c1 * c1);
    (k >= 0.0).then(|| (d * eta + n * (eta * c1 - k.sqrt())).normalize())
}

/// Traces rays through one scene with one accelerator.
pub struct Tracer<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// Its accelerator.
    pub accel: &'a Accel,
    /// Light positions and intensities (per channel).
    pub lights: Vec<(DVec3, DVec3)>,
    /// Shading parameters.
    pub params: ShadeParams,
    /// Whether any material transmits: shadow rays then pass through
    /// transmitting objects, filtered by their T, instead of stopping at them.
    filter_shadows: bool,
    /// Per material: highlight `powf` is left out where `spec` is below this (see `plan`).
    highlight_floor: &'a [f64],
    /// Lights the plan left out (they are not in `lights`), for the counters.
    lights_left_out: u64,
    /// Measurement only (0 = off): the contribution oracle's floor, see
    /// [`Tracer::with_oracle`].
    oracle_floor: f64,
    /// The shadow cache (Haines and Greenberg's "last object" per light):
    /// per light and ray-tree level, the opaque object that last blocked a
    /// shadow ray, tested first by the next one. Shadow rays from nearby
    /// points are usually blocked by the same object. Exact: a light is
    /// blocked when any opaque object is hit before it, whichever is found
    /// first. A tracer is one thread's, so the cache needs no lock; see
    /// [`Tracer::start_row`] for keeping counters split-independent.
    occluders: Vec<Cell<u32>>,
    /// The leaf the last eye ray's walk started in: the next eye ray's start
    /// hint (see [`Query::hint`]; changes counters, never a hit).
    eye_hint: Cell<u32>,
    /// Per light of `lights`, its light buffer when the renderer has one
    /// (used while no material transmits; see [`Tracer::with_light_buffers`]).
    light_buffers: &'a [Option<LightBuffer>],
}

impl<'a> Tracer<'a> {
    /// A tracer; lights without a colour get intensity 1/sqrt(#lights).
    pub fn new(scene: &'a Scene, accel: &'a Accel, params: ShadeParams) -> Self {
        let default = 1.0 / (scene.lights.len().max(1) as f64).sqrt();
        let lights = scene
            .lights
            .iter()
            .map(|l| (l.position, l.color.unwrap_or(DVec3::splat(default))))
            .collect();
        let filter_shadows = scene.transmits();
        let mut t = Tracer {
            scene,
            accel,
            lights,
            params,
            filter_shadows,
            highlight_floor: &[],
            lights_left_out: 0,
            oracle_floor: 0.0,
            occluders: Vec::new(),
            eye_hint: Cell::new(NONE),
            light_buffers: &[],
        };
        t.start_row();
        t
    }

    /// Forget the shadow cache and the eye rays' start hint. Both change
    /// which objects are tested and how walks start, never a colour; a
    /// renderer that calls this at the start of every image row of a tile
    /// gets the same counters for any split into rows.
    pub fn start_row(&mut self) {
        self.occluders.clear();
        self.occluders
            .resize(self.lights.len() * CACHE_LEVELS, Cell::new(NO_OCCLUDER));
        self.eye_hint.set(NONE);
    }

    /// This tracer with what `plan` leaves out left out (lights keep the
    /// default intensity of the whole scene's light count).
    pub fn with_plan(mut self, plan: &'a Plan) -> Self {
        let mut k = 0;
        self.lights.retain(|_| {
            k += 1;
            !plan.lights_left_out.contains(&(k - 1))
        });
        self.lights_left_out = plan.lights_left_out.len() as u64;
        self.highlight_floor = &plan.highlight_floor;
        self
    }

    /// This tracer as the contribution oracle (a measurement, not a render
    /// setting): every secondary ray is traced, and one whose actual
    /// contribution to the pixel (`weight * Ks|T * colour`, largest channel)
    /// is under `floor` is thrown away with its whole subtree, its counts
    /// undone as if it had never been cast and `cut_by_weight` counted. A
    /// cutoff rule decides before casting and so knows less; the oracle is
    /// greedy (not the best subset: subtree sizes and the clamp to [0, 1] are
    /// ignored), so it is a yardstick for rules, not a proof of optimality.
    pub fn with_oracle(mut self, floor: f64) -> Self {
        self.oracle_floor = floor;
        self
    }

    /// This tracer with a light buffer for each of its lights (after
    /// [`Tracer::with_plan`], in the same order; `None` where a light has
    /// none): opaque-only scenes' shadow rays test what it lists instead of
    /// walking (`crate::accel::light_buffer`: blocked exactly when a walk says so).
    pub fn with_light_buffers(mut self, buffers: &'a [Option<LightBuffer>]) -> Self {
        debug_assert!(buffers.is_empty() || buffers.len() == self.lights.len());
        self.light_buffers = buffers;
        self
    }

    /// Trace secondary ray `r` of `weight` (its share of the pixel, the
    /// factor `k` included) from a level-`depth` node, and return its
    /// contribution `k * colour` (the oracle may drop it: see
    /// [`Tracer::with_oracle`]); `count` counts the ray by its kind, `hint`
    /// is the walk's start hint (the leaf the hit it leaves was found in).
    #[inline]
    fn secondary(
        &self,
        r: &Ray,
        depth: u32,
        (weight, k): (f64, f64),
        count: fn(&mut Counters),
        hint: u32,
        c: &mut Counters,
    ) -> DVec3 {
        let q = Query::new(0.0, f64::INFINITY).from_leaf(hint);
        if self.oracle_floor <= 0.0 {
            count(c);
            return self.trace_from(r, &q, Sight::Anywhere, (depth + 1, weight), c) * k;
        }
        let before = c.clone();
        count(c);
        let col = self.trace_from(r, &q, Sight::Anywhere, (depth + 1, weight), c) * k;
        // `weight` already holds `k`; the pixel sees `weight / k * col`.
        if (col * (weight / k)).max_element() < self.oracle_floor {
            *c = before;
            c.cut_by_weight += 1;
            return DVec3::ZERO;
        }
        col
    }

    /// Colour seen along `ray` beyond `tmin`; `depth` is this ray's level in
    /// the tree (1 = eye ray), `weight` its share of the pixel. Eye rays
    /// start their walk from the last eye ray's start leaf when it holds them.
    pub fn trace(&self, ray: &Ray, tmin: f64, depth: u32, weight: f64, c: &mut Counters) -> DVec3 {
        let q = Query::new(tmin, f64::INFINITY).from_leaf(self.eye_hint.get());
        self.trace_from(ray, &q, Sight::Anywhere, (depth, weight), c)
    }

    /// [`Tracer::trace`] of an eye ray whose pixel sees the scene as
    /// `sight` says (see [`crate::accel::outline`], [`crate::accel::item_buffer`]): the
    /// same colour, with the walk left out, started later or replaced by
    /// the pixel's list where they allow.
    pub fn trace_eye(&self, ray: &Ray, tmin: f64, sight: Sight<'_>, c: &mut Counters) -> DVec3 {
        let q = Query::new(tmin, f64::INFINITY).from_leaf(self.eye_hint.get());
        self.trace_from(ray, &q, sight, (1, 1.0), c)
    }

    /// Colour seen along `ray` in `q.range`, for a ray of which `sight` is
    /// known, at ray-tree level `depth` with `weight` in the pixel.
    fn trace_from(
        &self,
        ray: &Ray,
        q: &Query,
        sight: Sight<'_>,
        (depth, weight): (u32, f64),
        c: &mut Counters,
    ) -> DVec3 {
        let objects = &self.scene.objects;
        let (found, leaves) = match sight {
            Sight::Anywhere => self.accel.intersect(objects, ray, q, c),
            _ => self.accel.intersect_eye(objects, ray, q, sight, c),
        };
        if depth == 1 && leaves.start != NONE {
            self.eye_hint.set(leaves.start);
        }
        let Some(hit) = found else {
            return self.scene.background;
        };
        // Shadow and secondary rays leave the hit: they start where it was found.
        let here = leaves.end;
        c.hits += 1;
        let obj = &objects[hit.object as usize];
        let m = &self.scene.materials[obj.material as usize];
        let p = ray.at(hit.t);
        let magnitude = obj.shape.magnitude();

        // 1. Normals facing the incoming ray; `front` says which side was hit.
        let (ng, ns) = obj.shape.normals(p, &hit.surface);
        let front = ng.dot(ray.dir) < 0.0;
        let ng = if front { ng } else { -ng };
        let ns = if front { ns } else { -ns };
        let n = if ns.dot(ray.dir) < 0.0 { ns } else { ng };

        // 2. Ambient, then diffuse and highlight from each light that reaches p.
        let mut color = m.color * (self.params.ambient * m.kd);
        let r_view = reflect(ray.dir, n);
        let highlight_floor = self
            .highlight_floor
            .get(obj.material as usize)
            .copied()
            .unwrap_or(0.0);
        c.shadow_skipped_light_left_out += self.lights_left_out;
        let level = (depth as usize).clamp(1, CACHE_LEVELS) - 1;
        for (k, &(light, intensity)) in self.lights.iter().enumerate() {
            let to_light = light - p;
            let dist = to_light.length();
            let l = to_light / dist;
            let cos = n.dot(l);
            if cos <= 0.0 {
                c.shadow_skipped_backfacing += 1;
                continue;
            }
            c.rays_shadow += 1;
            let shadow = Ray {
                origin: offset_origin(p, ng, l, magnitude),
                dir: l,
            };
            let cache = &self.occluders[k * CACHE_LEVELS + level];
            let listed = self.light_buffers.get(k).and_then(Option::as_ref);
            let pass = self.light_passing(&shadow, dist, (cache, here, listed), c);
            if pass == 0.0 {
                c.shadow_occluded += 1;
                continue;
            }
            let intensity = intensity * pass;
            color += m.color * intensity * (m.kd * cos);
            if m.ks > 0.0 {
                let spec = r_view.dot(l);
                if spec > 0.0 && spec < highlight_floor {
                    // spec^shine would be exactly 0.0 (see `plan`).
                    c.highlights_left_out += 1;
                } else if spec > 0.0 {
                    color += intensity * (m.ks * spec.powf(m.shine));
                }
            }
        }

        // 3. Mirror reflection, weighted by Ks.
        if m.ks > 0.0 && self.may_spawn(depth, weight * m.ks, c) {
            let mut dir = r_view;
            if dir.dot(ng) <= 0.0 {
                // An interpolated normal can send the mirror ray into the surface.
                dir = reflect(ray.dir, ng);
            }
            let r = Ray {
                origin: offset_origin(p, ng, dir, magnitude),
                dir,
            };
            let count: fn(&mut Counters) = |c| c.rays_reflected += 1;
            color += self.secondary(&r, depth, (weight * m.ks, m.ks), count, here, c);
        }

        // 4. Refraction, weighted by T; total internal reflection reflects instead.
        if m.t > 0.0 && self.may_spawn(depth, weight * m.t, c) {
            let eta = if front { 1.0 / m.ior } else { m.ior };
            let (dir, count): (DVec3, fn(&mut Counters)) = match refract(ray.dir, n, eta) {
                Some(d) => (d, |c| c.rays_refracted += 1),
                None => (r_view, |c| c.rays_total_internal += 1),
            };
            let r = Ray {
                origin: offset_origin(p, ng, dir, magnitude),
                dir,
            };
            color += self.secondary(&r, depth, (weight * m.t, m.t), count, here, c);
        }
        color
    }

    /// Fraction of a light's intensity that arrives along shadow ray `ray`
    /// (light at distance `dist`): 0 behind an opaque object, the product of
    /// the T of every transmitting surface crossed otherwise (no bending:
    /// Whitted's shadows are straight). The light's cached last occluder
    /// (`cache`, always opaque) is tested first; opaque-only scenes then
    /// take the any-hit early exit, through the light's buffer `listed`
    /// when it has one. Walks start from leaf `hint` when it holds the
    /// ray's origin.
    #[inline]
    fn light_passing(
        &self,
        ray: &Ray,
        dist: f64,
        (cache, hint, listed): (&Cell<u32>, u32, Option<&LightBuffer>),
        c: &mut Counters,
    ) -> f64 {
        let objects = &self.scene.objects;
        let q = Query::new(0.0, dist).from_leaf(hint);
        let last = cache.get();
        if last != NO_OCCLUDER && test_object(&objects[last as usize], ray, 0.0, dist, c).is_some()
        {
            c.shadow_cache_hits += 1;
            return 0.0;
        }
        if !self.filter_shadows {
            return match self.accel.occluder(objects, ray, &q, listed, c) {
                Some(j) => {
                    cache.set(j);
                    0.0
                }
                None => 1.0,
            };
        }
        let mut pass = 1.0;
        let mut q = q;
        loop {
            let (found, leaves) = self.accel.intersect(objects, ray, &q, c);
            let Some(hit) = found else { break };
            q.hint = leaves.end;
            let t = self.scene.material_of(hit.object).t;
            if t == 0.0 {
                // An opaque object blocks the light whatever else is crossed.
                cache.set(hit.object);
                return 0.0;
            }
            pass *= t;
            if pass == 0.0 {
                break;
            }
            // Same ray, past this surface: t > hit.t excludes it exactly.
            q.range.0 = hit.t;
        }
        pass
    }

    /// Whether a secondary ray of `weight` may leave a level-`depth` node.
    #[inline]
    fn may_spawn(&self, depth: u32, weight: f64, c: &mut Counters) -> bool {
        if depth >= self.params.max_depth {
            c.cut_by_depth += 1;
            false
        } else if weight < self.params.cutoff {
            c.cut_by_weight += 1;
            false
        } else {
            true
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflection_mirrors_about_the_normal() {
        let d = DVec3::new(1.0, -1.0, 0.0).normalize();
        let r = reflect(d, DVec3::Y);
        assert!((r - DVec3::new(1.0, 1.0, 0.0).normalize()).length() < 1e-15);
    }

    #[test]
    fn refraction_follows_snell() {
        // 45 degrees into glass (n = 1.5): sin(t) = sin(45)/1.5.
        let d = DVec3::new(1.0, -1.0, 0.0).normalize();
        let t = refract(d, DVec3::Y, 1.0 / 1.5).unwrap();
        let sin_t = (0.5f64).sqrt() / 1.5;
        let expect = DVec3::new(sin_t, -(1.0 - sin_t * sin_t).sqrt(), 0.0);
        assert!((t - expect).length() < 1e-15, "{t}");
        // Head-on rays pass straight through.
        assert!((refract(-DVec3::Y, DVec3::Y, 1.0 / 1.5).unwrap() - -DVec3::Y).length() < 1e-15);
    }

    #[test]
    fn total_internal_reflection_beyond_the_critical_angle() {
        // Leaving glass (eta = 1.5) at 45 degrees: sin 45 * 1.5 > 1.
        let d = DVec3::new(1.0, 1.0, 0.0).normalize();
        assert!(refract(d, -DVec3::Y, 1.5).is_none());
        // Just under the critical angle (41.8 degrees) it still refracts.
        let a = 41.0f64.to_radians();
        let d = DVec3::new(a.sin(), a.cos(), 0.0);
        assert!(refract(d, -DVec3::Y, 1.5).is_some());
    }
}
