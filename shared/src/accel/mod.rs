//! Acceleration structures: which objects a ray is tested against. The closed
//! set of accelerators is the [`Accel`] enum; every one answers one entry
//! per ray kind, each taking the ray and a small [`Query`] (range, start
//! hint): the nearest hit of an eye ray ([`Accel::intersect_eye`], with what
//! its pixel is known to see, [`Sight`]), of any other ray
//! ([`Accel::intersect`]), and any hit of a shadow ray ([`Accel::occluder`]),
//! as pbrt's `Intersect` and `IntersectP`. Owns traversal and its counters;
//! must not shade or change geometry.
//!
//! | module | owns |
//! |---|---|
//! | [`octree`] | the thesis' octrees: build, surround pointers, walks |
//! | [`prims`] | spheres and triangles copied compactly for leaf tests |
//! | [`outline`] | where in the image a convex body can be seen: the pixels a primary ray may meet it through |
//! | [`item_buffer`] | per screen tile, the objects an eye ray through it may hit, nearest first |
//! | [`light_buffer`] | per direction from a light, the objects a shadow ray may meet, nearest the light first |
//! | [`memory`] | a bound on what an accelerator's build may take, known before it builds |
//! | `packed` | lists per bucket in one array (the item and light buffers' storage) |
//! | `brute` | every object tested: the oracle |

mod brute;
pub mod item_buffer;
pub mod light_buffer;
pub mod memory;
pub mod octree;
pub mod outline;
mod packed;
pub mod prims;
mod query;

pub use brute::Brute;
pub use octree::{Leaves, Maps, NONE, Octree, OctreeParams};
pub use query::{Query, Sight};

use crate::counters::Counters;
use crate::geometry::{Ray, ShapeKind, SurfaceHit};
use crate::scene::{Object, Scene};
use item_buffer::ItemBuffer;
use light_buffer::LightBuffer;
use serde::{Deserialize, Serialize};

/// The nearest hit of a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray.
    pub t: f64,
    /// Index of the object hit.
    pub object: u32,
    /// Shape-specific surface parameters (triangle barycentrics).
    pub surface: SurfaceHit,
}

impl Hit {
    /// True when a hit at `t` on `object` comes before this one in brute
    /// force's order: nearer, or as near with a lower index. Every
    /// accelerator that merges hits found apart keeps the first by this.
    #[inline(always)]
    pub fn is_beaten_by(&self, t: f64, object: u32) -> bool {
        t < self.t || (t == self.t && object < self.object)
    }
}

/// Which accelerator to build (the `--accel` flag).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AccelKind {
    /// Choose from the scene.
    #[default]
    Auto,
    /// Test every object (the oracle).
    Brute,
    /// Octree walked with Glassner's top-down search (the thesis' baseline).
    Glassner,
    /// The thesis' threaded octree (surround pointers, `--maps`).
    Threaded,
}

impl AccelKind {
    /// Every accepted name, for help and error messages.
    pub const NAMES: &'static [&'static str] = &["auto", "brute", "glassner", "threaded"];
}

impl std::fmt::Display for AccelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            AccelKind::Auto => "auto",
            AccelKind::Brute => "brute",
            AccelKind::Glassner => "glassner",
            AccelKind::Threaded => "threaded",
        })
    }
}

impl std::str::FromStr for AccelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(AccelKind::Auto),
            "brute" => Ok(AccelKind::Brute),
            "glassner" => Ok(AccelKind::Glassner),
            "threaded" => Ok(AccelKind::Threaded),
            _ => Err(format!(
                "unknown accelerator `{s}`: expected one of {}",
                AccelKind::NAMES.join(", ")
            )),
        }
    }
}

/// A built accelerator over a scene's objects.
#[derive(Debug, Clone)]
pub enum Accel {
    /// Every object, every ray.
    Brute(Brute),
    /// An octree, walked by Glassner's search or by surround pointers.
    Octree(Box<Octree>),
}

/// `auto` builds an octree for scenes with more objects than this, brute
/// force otherwise. Measured in `docs/octree-benchmark.md` section 4 (random
/// sphere scenes, one thread): whole 512x512
/// renders, best of 5, brute against threaded: 12 spheres 0.057 / 0.064 s,
/// 14: 0.058 / 0.056, 16: 0.072 / 0.075, 20: 0.101 / 0.088, 24: 0.121 /
/// 0.095; primary rays tie at 12 and the octree wins from 14. So brute force
/// up to 16 (at 32, scenes of 20-32 objects would render
/// 13-30 % slower); the thesis saw only 5-10 % under 20 objects.
pub const AUTO_OCTREE_MIN_OBJECTS: usize = 16;

impl Accel {
    /// Build the accelerator `kind` asks for over `scene`, octrees with `params`.
    pub fn build(scene: &Scene, kind: AccelKind, params: &OctreeParams) -> Accel {
        match kind {
            AccelKind::Brute => Accel::Brute(Brute::new(scene)),
            AccelKind::Auto if scene.objects.len() <= AUTO_OCTREE_MIN_OBJECTS => {
                Accel::Brute(Brute::new(scene))
            }
            AccelKind::Auto | AccelKind::Threaded => Accel::Octree(Box::new(Octree::new(
                scene,
                params,
                octree::Search::Threaded(params.maps),
            ))),
            AccelKind::Glassner => Accel::Octree(Box::new(Octree::new(
                scene,
                params,
                octree::Search::Glassner,
            ))),
        }
    }

    /// Short name of what was built (for `--stats`).
    pub fn name(&self) -> &'static str {
        match self {
            Accel::Brute(_) => "brute",
            Accel::Octree(o) => o.name(),
        }
    }

    /// Build statistics (name, value) for `--stats`: nodes, leaves, depth, memory.
    pub fn build_stats(&self) -> Vec<(&'static str, String)> {
        match self {
            Accel::Brute(_) => Vec::new(),
            Accel::Octree(o) => o.build_stats(),
        }
    }

    /// Nearest hit of a secondary ray (or any ray nothing is known of)
    /// in `q.range`; an octree tries leaf `q.hint` first as its start leaf
    /// and says where its walk started and ended ([`Leaves`], fed back as
    /// the hint of a walk from near there). The hit is the same whatever
    /// the hint: brute force's.
    #[inline]
    pub fn intersect(
        &self,
        objects: &[Object],
        ray: &Ray,
        q: &Query,
        c: &mut Counters,
    ) -> (Option<Hit>, Leaves) {
        match self {
            Accel::Brute(b) => {
                let hit = b.intersect(objects, ray, q.range.0, q.range.1, c);
                (hit, Leaves::NONE)
            }
            Accel::Octree(o) => o.intersect(objects, ray, q, q.range.0, c),
        }
    }

    /// [`Accel::intersect`] of an eye ray whose pixel sees the tree as
    /// `sight` says (from [`Accel::outline`] or [`Accel::items`] of the same
    /// camera): the same hit, with the walk started later
    /// ([`Sight::Beyond`]), left out ([`Sight::Apart`]) or replaced by the
    /// pixel's list ([`Sight::Listed`]; no leaves then).
    #[inline]
    pub fn intersect_eye(
        &self,
        objects: &[Object],
        ray: &Ray,
        q: &Query,
        sight: Sight<'_>,
        c: &mut Counters,
    ) -> (Option<Hit>, Leaves) {
        let (tmin, tmax) = q.range;
        if let Sight::Apart = sight {
            c.rays_outside_outline += 1;
        }
        match self {
            Accel::Brute(b) => (b.intersect(objects, ray, tmin, tmax, c), Leaves::NONE),
            Accel::Octree(o) => match sight {
                Sight::Anywhere => o.intersect(objects, ray, q, tmin, c),
                Sight::Beyond(near) => o.intersect(objects, ray, q, near, c),
                Sight::Apart => (o.intersect_apart(objects, ray, q.range, c), Leaves::NONE),
                Sight::Listed(items, i, j) => {
                    let hit = o.intersect_listed(objects, ray, q.range, items.listed(i, j), c);
                    (hit, Leaves::NONE)
                }
            },
        }
    }

    /// Nearest hits of four eye rays (a 2x2 quad), none of which hits
    /// anything the tree holds before `near` (`q.range.0` when nothing is
    /// known): exactly [`Accel::intersect`] of each; the octree walks them
    /// as a packet. Each ray tries the previous ray's start leaf first (the
    /// first ray `q.hint`); also returns the last start leaf, the hint of
    /// the next quad of a row.
    pub fn intersect4(
        &self,
        objects: &[Object],
        rays: &[Ray; 4],
        q: &Query,
        near: f64,
        c: &mut Counters,
    ) -> ([Option<Hit>; 4], u32) {
        let (tmin, tmax) = q.range;
        match self {
            Accel::Brute(b) => (
                std::array::from_fn(|k| b.intersect(objects, &rays[k], tmin, tmax, c)),
                q.hint,
            ),
            Accel::Octree(o) => o.intersect4(objects, rays, q, near, c),
        }
    }

    /// An object hit in `q.range` by a shadow ray (the first one found:
    /// which one depends on the accelerator, whether there is one does
    /// not). An octree tests what `lights` lists first when it can answer
    /// (the light buffer of the light the ray goes to, `q.range.1` its
    /// distance, from [`Accel::light_buffer`]), else walks from leaf
    /// `q.hint` as [`Accel::intersect`] does.
    #[inline]
    pub fn occluder(
        &self,
        objects: &[Object],
        ray: &Ray,
        q: &Query,
        lights: Option<&LightBuffer>,
        c: &mut Counters,
    ) -> Option<u32> {
        match self {
            Accel::Brute(b) => b.occluder(objects, ray, q.range.0, q.range.1, c),
            Accel::Octree(o) => o.occluder(objects, ray, q, lights, c),
        }
    }

    /// Where `cam` sees what this accelerator walks, for primary rays that
    /// look past it (see [`crate::accel::outline`]): an eye ray through a pixel
    /// that [`Outline::spans`](crate::accel::outline::Outline::spans) leaves out
    /// hits nothing but what [`Sight::Apart`] tests, and one through a
    /// piece of them nothing the tree holds before the piece's `near`
    /// ([`Sight::Beyond`]). `None` (every pixel walks) for brute force, and
    /// when the scene's bounds reach from in front of the eye to behind it.
    pub fn outline(&self, cam: &crate::camera::Camera) -> Option<crate::accel::outline::Outline> {
        match self {
            Accel::Brute(_) => None,
            Accel::Octree(o) => o.outline(cam),
        }
    }

    /// The item buffer of `cam` (`crate::accel::item_buffer`): per pixel, the
    /// tree's objects its eye rays may meet, nearest first ([`Sight::Listed`]);
    /// `None` for brute force (it stays the oracle) and where the octree
    /// gives none.
    pub fn items(&self, objects: &[Object], cam: &crate::camera::Camera) -> Option<ItemBuffer> {
        match self {
            Accel::Brute(_) => None,
            Accel::Octree(o) => o.items(objects, cam),
        }
    }

    /// The light buffer of a light at `light` (`crate::accel::light_buffer`):
    /// per direction from it, the tree's objects a shadow ray may meet,
    /// nearest the light first, in at most `max_entries` entries; `None`
    /// for brute force (it stays the oracle) and where the octree gives none.
    pub fn light_buffer(
        &self,
        objects: &[Object],
        light: glam::DVec3,
        max_entries: usize,
    ) -> Option<LightBuffer> {
        match self {
            Accel::Brute(_) => None,
            Accel::Octree(o) => o.light_buffer(objects, light, max_entries),
        }
    }

    /// True when a ray outside [`Accel::outline`] may still hit something
    /// (objects kept apart from the octree), so it must be cast.
    pub fn tests_outside(&self) -> bool {
        match self {
            Accel::Brute(_) => true,
            Accel::Octree(o) => o.has_apart(),
        }
    }
}

/// Test one object, counting the test by shape. Every accelerator tests
/// objects through here, so counts are comparable across accelerators.
#[inline]
pub fn test_object(
    obj: &Object,
    ray: &Ray,
    tmin: f64,
    tmax: f64,
    c: &mut Counters,
) -> Option<SurfaceHit> {
    match obj.shape.kind() {
        ShapeKind::Sphere => c.tests_sphere += 1,
        ShapeKind::Triangle => c.tests_triangle += 1,
        ShapeKind::Polygon => c.tests_polygon += 1,
        ShapeKind::Cone => c.tests_cone += 1,
    }
    obj.shape.intersect(ray, tmin, tmax)
}
