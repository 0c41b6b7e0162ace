//! The octree accelerators of the thesis' chapter III: one adaptive octree
//! over the scene's bounding cube, walked voxel by voxel either with
//! Glassner's top-down search ([`glassner`]) or with the thesis' threaded
//! surround pointers ([`threaded`]).
//!
//! | module | owns |
//! |---|---|
//! | [`params`] | `max_objects`, `max_depth`, `maps` and their defaults |
//! | [`budget`] | how far a build may go: depth cap, node and reference budgets, the separation rule, the memory bound |
//! | [`apart`] | the few objects far larger than the rest, kept out of the tree and tested first |
//! | [`build`] | the flattened node arrays, object lists, surround pointers (Maps 1 and 2), leaf content bounds |
//! | [`hull`] | where the scene is (box and diagonal slabs) and clipping rays to it |
//! | [`overlap`] | "does this object's surface pass through this box" per shape |
//! | [`walk`] | the voxel walk both searches share: clip, exit point, leaf tests, candidates |
//! | [`glassner`] | next voxel by descending from the root |
//! | [`threaded`] | next voxel by surround pointers (Map 3 hops for edges and corners) |
//! | [`packet`] | 2x2 packets of nearest-hit rays walked together while they share a leaf |
//! | [`listed`] | an eye ray's nearest hit among what its pixel lists in the item buffer, a shadow ray's any hit among what the light buffer lists, without a walk |
//! | [`mailbox`] | per-thread "already tested by this ray" stamps |
//!
//! Owns octree storage and traversal; must not shade, change geometry, or
//! decide which accelerator a scene gets (see `accel::Accel::build`).

mod apart;
pub mod budget;
pub mod build;
mod glassner;
pub mod hull;
mod listed;
pub mod mailbox;
pub mod overlap;
mod packet;
pub mod params;
mod threaded;
mod walk;

pub use budget::Limits;
pub use build::{BuildStats, NONE, OverBudget, Tree};
pub use params::{Maps, OctreeParams};
pub use walk::Leaves;

use super::{Hit, Query};
use crate::counters::Counters;
use crate::geometry::Ray;
use crate::scene::{Object, Scene};
use walk::Scope;

/// How the walk finds the next voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// Glassner (1984): every next voxel by a descent from the root.
    Glassner,
    /// The thesis: surround pointers, with the given maps.
    Threaded(Maps),
}

/// What [`Octree::outline`] projects: the content boxes of the nodes at
/// the deepest level down to `OUTLINE_DEPTH` that gives at most
/// `OUTLINE_BOXES` boxes (see [`Tree::content_boxes`]). Deeper boxes fit
/// the objects closer, so fewer pixels walk and walks start nearer their
/// hits, but every band of rows looks at more of them. Measured (bench
/// instructions, primary rays, 512x512, each level fixed in turn):
/// level 3 for gears-4 (2048 boxes at level 4 cost more than they save),
/// 4 for tetra-6, balls-4, teapot-12, mount-6 and rings-7, 5 for tree-11.
pub const OUTLINE_DEPTH: u32 = 5;
/// See [`OUTLINE_DEPTH`].
pub const OUTLINE_BOXES: usize = 1200;

/// A built octree and the search that walks it.
#[derive(Debug, Clone)]
pub struct Octree {
    tree: Tree,
    search: Search,
    seen: Seen,
    /// The largest [`crate::geometry::Shape::magnitude`] of the scene's
    /// objects (what bounds a shadow ray's origin offset, see
    /// [`Octree::light_buffer`]).
    magnitude: f64,
}

/// What [`Octree::outline`] projects, found once at the build: the hull's
/// corners ([`hull::Hull::corners`]) and the corners of the tree's content
/// boxes at [`OUTLINE_DEPTH`] ([`Tree::content_boxes`]).
#[derive(Debug, Clone)]
struct Seen {
    hull: Vec<glam::DVec3>,
    boxes: Vec<Vec<glam::DVec3>>,
}

impl Seen {
    fn of(tree: &Tree) -> Seen {
        let boxes = tree
            .content_boxes(OUTLINE_DEPTH, OUTLINE_BOXES)
            .iter()
            .map(|b| b.corners().to_vec())
            .collect();
        Seen {
            hull: tree.hull.corners(),
            boxes,
        }
    }
}

impl Octree {
    /// Build over `scene`; surround pointers only for the threaded search.
    pub fn new(scene: &Scene, params: &OctreeParams, search: Search) -> Self {
        let maps = match search {
            Search::Glassner => None,
            Search::Threaded(m) => Some(m),
        };
        let tree = Tree::build(scene, params, maps);
        Octree {
            seen: Seen::of(&tree),
            tree,
            search,
            magnitude: scene
                .objects
                .iter()
                .map(|o| o.shape.magnitude())
                .fold(0.0, f64::max),
        }
    }

    /// The search this octree walks with.
    pub fn search(&self) -> Search {
        self.search
    }

    /// The tree.
    pub fn tree(&self) -> &Tree {
        &self.tree
    }

    /// Short name for `--stats`.
    pub fn name(&self) -> &'static str {
        match self.search {
            Search::Glassner => "glassner",
            Search::Threaded(Maps::M1) => "threaded (map 1)",
            Search::Threaded(Maps::M12) => "threaded (maps 1+2)",
            Search::Threaded(Maps::M123) => "threaded (maps 1+2+3)",
        }
    }

    /// Nearest hit in `q.range`, trying leaf `q.hint` first as the start
    /// leaf (see [`walk::Leaves`]; Glassner's search takes none), for a ray
    /// that hits nothing in the tree up to `from` (the walk starts there;
    /// pass `q.range.0` when nothing is known): exactly the brute-force
    /// answer; also returns where the walk started and ended.
    #[inline]
    pub fn intersect(
        &self,
        objects: &[Object],
        ray: &Ray,
        q: &Query,
        from: f64,
        c: &mut Counters,
    ) -> (Option<Hit>, Leaves) {
        let tree = &self.tree;
        match self.search {
            Search::Glassner => {
                let s = Scope {
                    tree,
                    search: &glassner::TopDown,
                    objects,
                };
                walk::nearest(&s, ray, q, from, c)
            }
            Search::Threaded(maps) => {
                let s = Scope {
                    tree,
                    search: &threaded::Surround { maps },
                    objects,
                };
                walk::nearest(&s, ray, q, from, c)
            }
        }
    }

    /// Nearest hits of four rays (a 2x2 quad of primary rays), walked as a
    /// packet while they share leaves: exactly [`Octree::intersect`] of each.
    /// Each ray tries the previous one's start leaf first (the first ray
    /// `q.hint`); also returns the last start leaf. Glassner's search takes
    /// no hint. None of the rays hits anything in the tree up to `from`
    /// (see [`Octree::intersect`]).
    pub fn intersect4(
        &self,
        objects: &[Object],
        rays: &[Ray; 4],
        q: &Query,
        from: f64,
        c: &mut Counters,
    ) -> ([Option<Hit>; 4], u32) {
        let tree = &self.tree;
        match self.search {
            Search::Glassner => {
                let s = Scope {
                    tree,
                    search: &glassner::TopDown,
                    objects,
                };
                packet::nearest4(&s, rays, q, from, c)
            }
            Search::Threaded(maps) => {
                let s = Scope {
                    tree,
                    search: &threaded::Surround { maps },
                    objects,
                };
                packet::nearest4(&s, rays, q, from, c)
            }
        }
    }

    /// Some object hit in `q.range` by a shadow ray: what `lights` (the
    /// light buffer of the light at `q.range.1`, see
    /// [`Octree::light_buffer`]) lists, where it can answer, else the first
    /// object the walk finds, trying leaf `q.hint` first as the start leaf
    /// (not with Glassner's search). Blocked exactly when brute force says
    /// so (which object may differ).
    #[inline]
    pub fn occluder(
        &self,
        objects: &[Object],
        ray: &Ray,
        q: &Query,
        lights: Option<&crate::accel::light_buffer::LightBuffer>,
        c: &mut Counters,
    ) -> Option<u32> {
        let tree = &self.tree;
        if let Some(lb) = lights
            && let Some(found) = listed::any(tree, objects, ray, q.range, lb, c)
        {
            return found;
        }
        match self.search {
            Search::Glassner => {
                let s = Scope {
                    tree,
                    search: &glassner::TopDown,
                    objects,
                };
                walk::any(&s, ray, q, c)
            }
            Search::Threaded(maps) => {
                let s = Scope {
                    tree,
                    search: &threaded::Surround { maps },
                    objects,
                };
                walk::any(&s, ray, q, c)
            }
        }
    }

    /// Where `cam` sees the tree's objects: inside the outline of the hull
    /// and of one of the content boxes (see [`OUTLINE_DEPTH`]). An eye ray
    /// through a pixel outside it hits nothing in the tree. `None` when the
    /// hull or a box reaches from in front of the eye to behind it.
    pub fn outline(&self, cam: &crate::camera::Camera) -> Option<crate::accel::outline::Outline> {
        crate::accel::outline::Outline::of(cam, &self.seen.hull, &self.seen.boxes)
    }

    /// The item buffer of `cam` over the objects in the tree (those kept
    /// apart are tested by every ray, see [`Octree::intersect_listed`]):
    /// each object's box is its bounds grown by the tree's tolerance, as
    /// the leaves' content bounds are. `None` where
    /// [`ItemBuffer::of`](crate::accel::item_buffer::ItemBuffer::of) says.
    pub fn items(
        &self,
        objects: &[Object],
        cam: &crate::camera::Camera,
    ) -> Option<crate::accel::item_buffer::ItemBuffer> {
        crate::accel::item_buffer::ItemBuffer::of(cam, self.tree_boxes(objects))
    }

    /// Nearest hit in `range` of an eye ray through a point of the pixel
    /// square whose entries in [`Octree::items`] are `listed`: exactly
    /// [`Octree::intersect`]'s, without a walk. Out of line: inlined into
    /// [`crate::accel::Accel::intersect_eye`], listed eye rays took ~8 %
    /// more instructions (teapot-12).
    #[inline(never)]
    pub fn intersect_listed<'e>(
        &self,
        objects: &[Object],
        ray: &Ray,
        range: (f64, f64),
        listed: impl Iterator<Item = &'e crate::accel::item_buffer::Entry>,
        c: &mut Counters,
    ) -> Option<Hit> {
        listed::nearest(&self.tree, objects, ray, range, listed, c)
    }

    /// The light buffer of a light at `light` over the objects in the tree
    /// (those kept apart are tested by every shadow ray, see
    /// [`Octree::occluder`]): each object's box is its bounds grown
    /// by the tree's tolerance; at most `max_entries` entries. `None` where
    /// [`LightBuffer::of`](crate::accel::light_buffer::LightBuffer::of) says.
    pub fn light_buffer(
        &self,
        objects: &[Object],
        light: glam::DVec3,
        max_entries: usize,
    ) -> Option<crate::accel::light_buffer::LightBuffer> {
        let boxes = self.tree_boxes(objects);
        crate::accel::light_buffer::LightBuffer::of(light, self.magnitude, boxes, max_entries)
    }

    /// The objects in the tree (not kept apart), each with its bounds grown
    /// by the tree's tolerance, as the leaves' content bounds are: every
    /// point where a ray can hit it lies inside.
    fn tree_boxes<'o>(
        &'o self,
        objects: &'o [Object],
    ) -> impl Iterator<Item = (u32, crate::geometry::Aabb)> + 'o {
        let (tol, apart) = (self.tree.tol, &self.tree.apart);
        objects
            .iter()
            .enumerate()
            .filter(|(j, _)| apart.binary_search(&(*j as u32)).is_err())
            .map(move |(j, o)| {
                let b = o.shape.bounds();
                (
                    j as u32,
                    crate::geometry::Aabb::new(b.min - tol, b.max + tol),
                )
            })
    }

    /// True when some objects are kept apart from the tree (tested for
    /// every ray before the walk, see [`apart`]).
    pub fn has_apart(&self) -> bool {
        !self.tree.apart.is_empty()
    }

    /// Nearest hit in `(tmin, tmax)` among the objects kept apart from the
    /// tree only: [`Octree::intersect`] of a ray known to miss the tree's
    /// hull (it would find nothing in the walk).
    pub fn intersect_apart(
        &self,
        objects: &[Object],
        ray: &Ray,
        (tmin, tmax): (f64, f64),
        c: &mut Counters,
    ) -> Option<Hit> {
        apart::nearest(&self.tree.apart, objects, ray, tmin, tmax, c)
    }

    /// Build statistics, in the thesis' terms.
    pub fn build_stats(&self) -> Vec<(&'static str, String)> {
        self.tree.stats().to_pairs()
    }
}
