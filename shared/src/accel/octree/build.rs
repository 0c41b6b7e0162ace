//! Building the octree: the bounding cube, level-by-level splitting of voxels
//! that list more than `max_objects` objects, and the six surround pointers
//! of every node, passed down from parent to children as the tree is built
//! (Map 1, the thesis' Table I) and refined to same-size neighbours where the
//! neighbour is subdivided (Map 2). Stored flat: one node array with u32
//! links, children of a node contiguous, every leaf's object indices in one
//! `Vec<u32>`, and per leaf the bounds of its objects' surfaces inside it.
//! Splitting stops where the limits of `budget` say (depth cap, separation
//! rule, node, reference and overlap-test budgets), so that no scene can
//! make the build run away. Owns storage and build statistics; must not
//! walk rays.

use super::budget::{Limits, UNSEPARATED_LEVELS};
use super::hull::Hull;
use super::overlap::{octant_mask, surface_bounds_in_box, surface_meets_box};
use super::params::{Maps, OctreeParams};
use crate::accel::prims::Prims;
use crate::geometry::Aabb;
use crate::scene::Scene;
use glam::DVec3;
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// "No node": a leaf's child link, or a surround pointer leading out of the cube.
pub const NONE: u32 = u32::MAX;

/// Relative enlargement of the bounding cube, so no object touches its boundary.
const CUBE_MARGIN: f64 = 1e-3;
/// Relative tolerance of "passes through the voxel": voxels are inflated by
/// this fraction of the cube (plus of its coordinates' magnitude, for scenes
/// far from the origin) so that a surface on a split plane, or a hit point a
/// rounding error outside its voxel, is listed on both sides. Intersection
/// points are off by ~1e-16 relative; 1e-9 clears that by far and stays far
/// below the smallest voxel of any tree we build (2^-20 = 1e-6 of the cube).
const TOLERANCE: f64 = 1e-9;

/// One octree node (72 bytes).
#[derive(Debug, Clone, Copy)]
pub struct Node {
    /// Empty leaf inside a larger empty box: its index in
    /// [`Tree::empty_boxes`]; else [`NONE`].
    pub skip: u32,
    /// Lower corner.
    pub min: DVec3,
    /// Side length (voxels are cubes).
    pub size: f64,
    /// Centre, `min + size / 2` computed once at the build: the descent's
    /// split planes, so a descent step is a load and three compares instead
    /// of a dependent add and multiply first.
    pub mid: DVec3,
    /// Index of the first of 8 contiguous children, or [`NONE`] for a leaf.
    pub child: u32,
    /// Leaf: first index into [`Tree::objects`].
    pub start: u32,
    /// Leaf: number of objects listed.
    pub len: u32,
}

impl Node {
    /// True when the node has no children.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.child == NONE
    }

    /// Centre point.
    #[inline]
    pub fn center(&self) -> DVec3 {
        self.mid
    }

    /// Upper corner.
    #[inline]
    pub fn max(&self) -> DVec3 {
        self.min + DVec3::splat(self.size)
    }

    /// True when `q` is in the node's closed box (as `inside(&self.aabb(), q)`).
    #[inline(always)]
    pub fn holds(&self, q: [f64; 3]) -> bool {
        let min = self.min.to_array();
        let mut ok = true;
        for a in 0..3 {
            ok &= q[a] >= min[a] && q[a] <= min[a] + self.size;
        }
        ok
    }

    /// The node's box.
    pub fn aabb(&self) -> Aabb {
        Aabb::new(self.min, self.max())
    }
}

/// Surround-pointer slot of a face: `2 * axis + (1 if the face is on the + side)`,
/// i.e. left (-x), right (+x), down (-y), up (+y), back (-z), front (+z).
#[inline]
pub fn face(axis: usize, positive: bool) -> usize {
    2 * axis + positive as usize
}

/// What building measured, for `--stats` (the thesis' Tables V and VI).
#[derive(Debug, Clone, Default)]
pub struct BuildStats {
    /// Nodes, leaves included.
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Leaves listing no object.
    pub empty_leaves: usize,
    /// Deepest level reached (root = 0).
    pub depth: u32,
    /// Side of the smallest voxel (Min_len).
    pub min_len: f64,
    /// Object references in all leaves.
    pub references: usize,
    /// Most objects listed by one leaf.
    pub max_leaf_objects: usize,
    /// Diagonal slabs of the scene's hull the walks clip rays to (see [`Hull`]).
    pub hull_slabs: usize,
    /// Objects kept apart from the tree (see `apart`).
    pub apart: usize,
    /// The limits the build worked under (see `budget`).
    pub limits: Limits,
    /// Voxels over `max_objects` left unsplit because their last splits
    /// separated nothing (see [`UNSEPARATED_LEVELS`]).
    pub refused_unseparated: usize,
    /// Most splits in a row on one path that separated nothing (the
    /// separation rule stops at [`UNSEPARATED_LEVELS`]).
    pub longest_unseparated: u32,
    /// Voxels over `max_objects` left unsplit by the node and reference
    /// budgets.
    pub refused_budget: usize,
    /// Object-against-child-box tests made choosing children's lists (the
    /// build's work), refused splits included.
    pub overlap_tests: u64,
    /// Bytes of the node array, object lists and surround pointers.
    pub memory_bytes: usize,
    /// Wall time of the build.
    pub build_time: Duration,
    /// Parameters it was built with.
    pub params: OctreeParams,
    /// Surround pointers built with these maps (`None`: no pointers).
    pub maps: Option<Maps>,
}

impl BuildStats {
    /// Mean objects per non-empty leaf.
    pub fn mean_leaf_objects(&self) -> f64 {
        let full = self.leaves - self.empty_leaves;
        if full == 0 {
            0.0
        } else {
            self.references as f64 / full as f64
        }
    }

    /// `(name, value)` rows for `--stats`.
    pub fn to_pairs(&self) -> Vec<(&'static str, String)> {
        vec![
            (
                "octree max objects per voxel",
                self.params.max_objects.to_string(),
            ),
            ("octree max tree depth", self.params.max_depth.to_string()),
            (
                "octree maps",
                self.maps.map_or("-".to_string(), |m| m.to_string()),
            ),
            ("octree nodes", self.nodes.to_string()),
            ("octree leaves", self.leaves.to_string()),
            ("octree empty leaves", self.empty_leaves.to_string()),
            ("octree depth reached", self.depth.to_string()),
            ("octree depth cap", self.limits.depth.to_string()),
            (
                "octree splits refused (unseparated)",
                self.refused_unseparated.to_string(),
            ),
            (
                "octree longest unseparated run",
                self.longest_unseparated.to_string(),
            ),
            ("octree overlap tests", self.overlap_tests.to_string()),
            (
                "octree splits refused (budget)",
                self.refused_budget.to_string(),
            ),
            (
                "octree smallest voxel side",
                format!("{:.6e}", self.min_len),
            ),
            ("octree object references", self.references.to_string()),
            (
                "octree mean objects per full leaf",
                format!("{:.2}", self.mean_leaf_objects()),
            ),
            (
                "octree max objects in a leaf",
                self.max_leaf_objects.to_string(),
            ),
            ("octree hull slabs", self.hull_slabs.to_string()),
            ("octree objects kept apart", self.apart.to_string()),
            ("octree memory (bytes)", self.memory_bytes.to_string()),
            (
                "octree build time (s)",
                format!("{:.4}", self.build_time.as_secs_f64()),
            ),
        ]
    }
}

/// The flattened octree.
#[derive(Debug, Clone)]
pub struct Tree {
    /// Nodes; 0 is the root.
    pub nodes: Vec<Node>,
    /// Object indices of every leaf, ascending within a leaf.
    pub objects: Vec<u32>,
    /// Six surround pointers per node (see [`face`]); empty when not built.
    pub surround: Vec<[u32; 6]>,
    /// The bounding cube.
    pub root: Aabb,
    /// Where the scene is (its bounding box and diagonal slabs, grown by
    /// [`Tree::tol`], inside the cube): every hit point lies in it, so a walk
    /// starts where a ray enters it and ends where the ray leaves it, not at
    /// the cube's faces (for a flat scene most of the cube is empty space).
    pub hull: Hull,
    /// Objects listed in no leaf, tested for every ray before the walk
    /// (see `apart`), ascending.
    pub apart: Vec<u32>,
    /// Absolute "passes through" tolerance (see [`TOLERANCE`]).
    pub tol: f64,
    /// Half the side of the smallest voxel: how far past an exit point the
    /// next voxel is looked up (Glassner's Min_len / 2).
    pub step: f64,
    /// Number of objects in the scene (mailbox size).
    pub object_count: usize,
    /// Spheres and triangles copied compactly for the leaf tests.
    pub prims: Prims,
    /// Boxes of empty space, each a union of empty leaves grown from one
    /// empty leaf (see [`Tree::grow_empty_boxes`]); the walks cross one in a
    /// single step.
    pub empty_boxes: Vec<EmptyBox>,
    /// Per node: true when its closed box, as [`Node::holds`] computes it,
    /// is inside [`Tree::root`], so a point it holds is in the cube and the
    /// walk may skip its cube test (checked compare by compare at the build:
    /// no rounding argument needed; an upper child's `min + size` can round
    /// an ulp past the cube's face, as in tetra-6 and teapot-12).
    pub in_root: Vec<bool>,
    /// Per node: for a leaf that lists objects, the bounds of their surfaces
    /// inside the leaf (grown by [`Tree::tol`]), as `[min, max]`; a ray that
    /// misses them has no hit point in the leaf, so the walks skip the
    /// leaf's tests (see `walk`). The node's grown box for other nodes.
    pub content: Vec<[DVec3; 2]>,
    stats: BuildStats,
}

/// An axis-aligned box no leaf with objects overlaps.
#[derive(Debug, Clone, Copy)]
pub struct EmptyBox {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

/// Rounds of growing an empty box by one leaf side on each of its six faces.
const EMPTY_GROW_ROUNDS: usize = 6;
/// Least volume, in leaves, of an empty box worth its search from the root
/// after it (smaller boxes: the walk hops leaf by leaf).
const EMPTY_MIN_GROWTH: f64 = 8.0;

/// A node of the level being built, with its object list.
struct Pending {
    node: u32,
    parent: u32,
    octant: usize,
    list: Vec<u32>,
    /// Splits in a row on the node's path that separated nothing (see
    /// [`UNSEPARATED_LEVELS`]).
    unseparated: u32,
}

/// Why [`Tree::build_within`] built nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OverBudget {
    /// The bound on the build's bytes ([`Limits::bytes`]).
    pub needed: u64,
    /// The budget it was given.
    pub budget: u64,
}

impl Tree {
    /// Build over `scene`; surround pointers with `maps` when given.
    pub fn build(scene: &Scene, params: &OctreeParams, maps: Option<Maps>) -> Tree {
        let limits = Limits::for_objects(scene.objects.len(), params);
        Tree::build_limited(scene, params, maps, limits)
    }

    /// [`Tree::build`] when its bound ([`Limits::bytes`]) is within
    /// `max_bytes`; else nothing is built.
    pub fn build_within(
        scene: &Scene,
        params: &OctreeParams,
        maps: Option<Maps>,
        max_bytes: u64,
    ) -> Result<Tree, OverBudget> {
        let n = scene.objects.len();
        let limits = Limits::for_objects(n, params);
        let needed = limits.bytes(n);
        if needed > max_bytes {
            return Err(OverBudget {
                needed,
                budget: max_bytes,
            });
        }
        Ok(Tree::build_limited(scene, params, maps, limits))
    }

    /// Build under `limits` (see `budget`).
    fn build_limited(
        scene: &Scene,
        params: &OctreeParams,
        maps: Option<Maps>,
        limits: Limits,
    ) -> Tree {
        let started = Instant::now();
        // 1. The objects kept apart (see `apart`), then the bounding cube of
        //    the others, slightly enlarged, centred on them.
        let all: Vec<Aabb> = scene.objects.iter().map(|o| o.shape.bounds()).collect();
        let apart = super::apart::choose(&all);
        let kept: Vec<u32> = (0..scene.objects.len() as u32)
            .filter(|j| apart.binary_search(j).is_err())
            .collect();
        let bounds: Vec<Aabb> = kept.iter().map(|&j| all[j as usize]).collect();
        let b = bounds.iter().fold(Aabb::EMPTY, |u, o| u.union(o));
        let (center, side) = if b.is_empty() {
            (DVec3::ZERO, 1.0)
        } else {
            let ext = (b.max - b.min).max_element();
            let side = (ext * (1.0 + CUBE_MARGIN))
                .max(b.center().abs().max_element() * 1e-6)
                .max(1e-300);
            (b.center(), side)
        };
        let min = center - DVec3::splat(side * 0.5);
        let root = Aabb::new(min, min + DVec3::splat(side));
        let tol = TOLERANCE * (side + root.min.abs().max(root.max.abs()).max_element());

        let mut tree = Tree {
            nodes: vec![Node {
                min,
                size: side,
                mid: min + DVec3::splat(side * 0.5),
                child: NONE,
                start: 0,
                len: 0,
                skip: NONE,
            }],
            objects: Vec::new(),
            surround: if maps.is_some() {
                vec![[NONE; 6]]
            } else {
                Vec::new()
            },
            root,
            hull: Hull::of(&bounds, root, tol),
            apart,
            tol,
            step: 0.0,
            object_count: scene.objects.len(),
            prims: Prims::new(&scene.objects),
            empty_boxes: Vec::new(),
            in_root: Vec::new(),
            content: Vec::new(),
            stats: BuildStats {
                params: *params,
                maps,
                limits,
                ..Default::default()
            },
        };

        // 2. Level by level: split every full voxel the limits let split,
        //    then thread the new level.
        let mut level = vec![Pending {
            node: 0,
            parent: NONE,
            octant: 0,
            list: kept,
            unseparated: 0,
        }];
        let mut depth = 0u32;
        let (mut refs_now, mut nodes_now) = (level[0].list.len(), 1usize);
        let mut tests_now = 0u64;
        loop {
            let split = depth < limits.depth;
            // 2a. The voxels that may split, most objects first.
            let mut candidates: Vec<usize> = Vec::new();
            for (k, p) in level.iter().enumerate() {
                if !split || p.list.len() <= params.max_objects {
                    continue;
                }
                if p.unseparated >= UNSEPARATED_LEVELS {
                    tree.stats.refused_unseparated += 1;
                } else {
                    candidates.push(k);
                }
            }
            candidates.sort_by_key(|&k| std::cmp::Reverse(level[k].list.len()));
            // 2b. Their children's lists, in batches computed in parallel. A
            //     split joins a batch while the budgets hold even if each of
            //     its objects goes to all 8 children (so the lists being made
            //     never exceed them either) and the build's overlap tests
            //     stay within theirs; one that does not fit with the tree as
            //     it is (an empty batch) is refused, and smaller ones after
            //     it may still fit.
            let mut children: Vec<Option<Vec<Vec<u32>>>> = (0..level.len()).map(|_| None).collect();
            let mut at = 0;
            while at < candidates.len() {
                let (mut batch, mut reserved) = (Vec::new(), refs_now);
                while at < candidates.len() {
                    let k = candidates[at];
                    let m = level[k].list.len();
                    let worst = reserved + 7 * m;
                    let tests = tests_now + 8 * m as u64;
                    if worst <= limits.refs
                        && nodes_now + 8 <= limits.nodes
                        && tests <= limits.tests
                    {
                        (reserved, nodes_now, tests_now) = (worst, nodes_now + 8, tests);
                        batch.push(k);
                    } else if batch.is_empty() {
                        tree.stats.refused_budget += 1;
                    } else {
                        break;
                    }
                    at += 1;
                }
                let lists: Vec<Vec<Vec<u32>>> = batch
                    .par_iter()
                    .map(|&k| tree.children_lists(scene, &all, &level[k].list, level[k].node))
                    .collect();
                for (&k, lists) in batch.iter().zip(lists) {
                    let m = level[k].list.len();
                    tree.stats.overlap_tests += 8 * m as u64;
                    refs_now = refs_now - m + lists.iter().map(Vec::len).sum::<usize>();
                    children[k] = Some(lists);
                }
            }
            // 2c. Allocate children, in level order; leaves keep their lists.
            let mut next = Vec::new();
            for (p, children) in level.into_iter().zip(children) {
                match children {
                    None => tree.finish_leaf(p.node, p.list),
                    Some(children) => {
                        // Separated nothing: every child lists all the
                        // objects or none. With two children or more listing
                        // all, a run grows; with one (the voxel shrank around
                        // them) it goes on as it was; it ends where a child
                        // lists some of them.
                        let m = p.list.len();
                        let full = children.iter().filter(|l| l.len() == m).count();
                        let apart = children.iter().any(|l| !l.is_empty() && l.len() < m);
                        let unseparated = match (apart, full) {
                            (true, _) => 0,
                            (false, 0 | 1) => p.unseparated,
                            (false, _) => p.unseparated + 1,
                        };
                        tree.stats.longest_unseparated =
                            tree.stats.longest_unseparated.max(unseparated);
                        let n = tree.nodes[p.node as usize];
                        let first = tree.nodes.len() as u32;
                        tree.nodes[p.node as usize].child = first;
                        let half = n.size * 0.5;
                        for (i, list) in children.into_iter().enumerate() {
                            let lo =
                                DVec3::select(octant_mask(i), n.min + DVec3::splat(half), n.min);
                            tree.nodes.push(Node {
                                min: lo,
                                size: half,
                                mid: lo + DVec3::splat(half * 0.5),
                                child: NONE,
                                start: 0,
                                len: 0,
                                skip: NONE,
                            });
                            next.push(Pending {
                                node: first + i as u32,
                                parent: p.node,
                                octant: i,
                                list,
                                unseparated,
                            });
                        }
                    }
                }
            }
            if next.is_empty() {
                break;
            }
            depth += 1;
            tree.stats.depth = depth;
            // 2c. Surround pointers of the new level: every node of the level
            //     above is now split or not, so Map 2 sees its final shape.
            if let Some(maps) = maps {
                tree.surround.resize(tree.nodes.len(), [NONE; 6]);
                for p in &next {
                    tree.surround[p.node as usize] = tree.child_surround(p.parent, p.octant, maps);
                }
            }
            level = next;
        }

        // 3. Empty boxes, then statistics.
        tree.grow_empty_boxes();
        let min_len = side / f64::powi(2.0, tree.stats.depth as i32);
        tree.step = min_len * 0.5;
        tree.in_root = tree.nodes.iter().map(|n| tree.root_contains(n)).collect();
        tree.content = tree
            .nodes
            .par_iter()
            .map(|n| tree.leaf_content(scene, n))
            .collect();
        let s = &mut tree.stats;
        s.nodes = tree.nodes.len();
        s.hull_slabs = tree.hull.slabs.len();
        s.apart = tree.apart.len();
        s.min_len = min_len;
        s.references = tree.objects.len();
        s.memory_bytes = tree.nodes.len() * std::mem::size_of::<Node>()
            + tree.objects.len() * 4
            + tree.surround.len() * std::mem::size_of::<[u32; 6]>()
            + tree.in_root.len()
            + tree.content.len() * std::mem::size_of::<[DVec3; 2]>()
            + tree.empty_boxes.len() * std::mem::size_of::<EmptyBox>();
        s.build_time = started.elapsed();
        tree
    }

    /// Grow, from every empty leaf, a box of empty leaves: rounds of adding
    /// a slab one leaf side thick on each face, kept when every leaf the slab
    /// overlaps lists no object (and the slab stays in the cube). A leaf
    /// lists every object whose surface comes within the tolerance of it, so
    /// no surface passes through such a box and a ray crosses it in one step.
    /// Leaves whose box does not grow keep `skip == NONE`.
    fn grow_empty_boxes(&mut self) {
        // Boxes are grown independently (in parallel), then numbered in node order.
        let boxes: Vec<Option<EmptyBox>> = (0..self.nodes.len() as u32)
            .into_par_iter()
            .map(|i| self.grow_empty_box(i))
            .collect();
        for (i, b) in boxes.into_iter().enumerate() {
            if let Some(b) = b {
                self.nodes[i].skip = self.empty_boxes.len() as u32;
                self.empty_boxes.push(b);
            }
        }
    }

    /// The empty box grown from leaf `i`, when it is an empty leaf whose box
    /// reaches [`EMPTY_MIN_GROWTH`] leaves.
    fn grow_empty_box(&self, i: u32) -> Option<EmptyBox> {
        let n = self.nodes[i as usize];
        if !n.is_leaf() || n.len != 0 || i == 0 {
            return None;
        }
        let root = (self.root.min.to_array(), self.root.max.to_array());
        let (mut lo, mut hi) = (n.min.to_array(), n.max().to_array());
        for _ in 0..EMPTY_GROW_ROUNDS {
            let mut any = false;
            for a in 0..3 {
                // Toward -a, then +a.
                let (mut slo, mut shi) = (lo, hi);
                slo[a] = lo[a] - n.size;
                shi[a] = lo[a];
                if slo[a] >= root.0[a] && self.region_empty(0, &slo, &shi) {
                    lo[a] = slo[a];
                    any = true;
                }
                let (mut slo, mut shi) = (lo, hi);
                slo[a] = hi[a];
                shi[a] = hi[a] + n.size;
                if shi[a] <= root.1[a] && self.region_empty(0, &slo, &shi) {
                    hi[a] = shi[a];
                    any = true;
                }
            }
            if !any {
                break;
            }
        }
        let volume: f64 = (0..3).map(|a| (hi[a] - lo[a]) / n.size).product();
        (volume >= EMPTY_MIN_GROWTH).then_some(EmptyBox { min: lo, max: hi })
    }

    /// True when no leaf under `node` that overlaps the open box `(lo, hi)`
    /// lists an object (`node` itself overlaps it). Children are entered
    /// only on the sides of the centre planes the box reaches.
    fn region_empty(&self, node: u32, lo: &[f64; 3], hi: &[f64; 3]) -> bool {
        let n = &self.nodes[node as usize];
        if n.is_leaf() {
            return n.len == 0;
        }
        let c = n.center().to_array();
        // Per axis: bit 0 = the lower half is reached, bit 1 = the upper.
        let side = |a: usize| (lo[a] < c[a]) as u32 | ((hi[a] > c[a]) as u32) << 1;
        let (sx, sy, sz) = (side(0), side(1), side(2));
        (0..8u32).all(|k| {
            let reached = sx >> (k & 1) & 1 == 1
                && sy >> (k >> 1 & 1) & 1 == 1
                && sz >> (k >> 2 & 1) & 1 == 1;
            !reached || self.region_empty(n.child + k, lo, hi)
        })
    }

    /// The bounds of the surfaces of `n`'s objects inside `n`'s box grown by
    /// the tolerance (the box that decided they are listed), grown by the
    /// tolerance again (for the rounding of the clip); the whole grown box
    /// when a clip finds nothing though the listing test did.
    fn leaf_content(&self, scene: &Scene, n: &Node) -> [DVec3; 2] {
        let bx = Aabb::new(n.min - self.tol, n.max() + self.tol);
        if !n.is_leaf() || n.len == 0 {
            return [bx.min, bx.max];
        }
        let mut u = Aabb::EMPTY;
        for &j in self.leaf_objects(n) {
            let b = surface_bounds_in_box(&scene.objects[j as usize].shape, &bx);
            u = u.union(if b.is_empty() { &bx } else { &b });
        }
        [u.min - self.tol, u.max + self.tol]
    }

    /// The lists of the eight children of `node`, which lists `list`: the
    /// objects whose surface meets the child's box grown by the tolerance.
    fn children_lists(
        &self,
        scene: &Scene,
        all: &[Aabb],
        list: &[u32],
        node: u32,
    ) -> Vec<Vec<u32>> {
        let n = self.nodes[node as usize];
        let (half, tol) = (n.size * 0.5, self.tol);
        (0..8)
            .into_par_iter()
            .map(|i| {
                let lo = DVec3::select(octant_mask(i), n.min + DVec3::splat(half), n.min);
                let bx = Aabb::new(lo - tol, lo + DVec3::splat(half) + tol);
                list.iter()
                    .copied()
                    .filter(|&j| {
                        all[j as usize].overlaps(&bx)
                            && surface_meets_box(&scene.objects[j as usize].shape, &bx)
                    })
                    .collect()
            })
            .collect()
    }

    /// Make `node` a leaf listing `list`.
    fn finish_leaf(&mut self, node: u32, list: Vec<u32>) {
        let n = &mut self.nodes[node as usize];
        n.start = self.objects.len() as u32;
        n.len = list.len() as u32;
        self.stats.leaves += 1;
        self.stats.empty_leaves += list.is_empty() as usize;
        self.stats.max_leaf_objects = self.stats.max_leaf_objects.max(list.len());
        self.objects.extend(list);
    }

    /// The six surround pointers of child `octant` of `parent`.
    ///
    /// Map 1 (Table I): on each axis, the face toward the sibling points to
    /// the sibling (the octant with that axis bit flipped); the other face
    /// points to the parent's neighbour on that side. Map 2: when that
    /// neighbour is itself split (it is then the parent's size), point to its
    /// child touching this one, which is again the octant with the bit flipped.
    fn child_surround(&self, parent: u32, octant: usize, maps: Maps) -> [u32; 6] {
        let first = self.nodes[parent as usize].child;
        let up = self.surround[parent as usize];
        let mut s = [NONE; 6];
        for axis in 0..3 {
            let upper = octant >> axis & 1 == 1;
            let mirror = (octant ^ (1 << axis)) as u32;
            // The face toward the sibling.
            s[face(axis, !upper)] = first + mirror;
            // The face toward the parent's neighbour.
            let f = face(axis, upper);
            let n = up[f];
            s[f] = if n != NONE && maps.two() && !self.nodes[n as usize].is_leaf() {
                self.nodes[n as usize].child + mirror
            } else {
                n
            };
        }
        s
    }

    /// Build statistics.
    pub fn stats(&self) -> &BuildStats {
        &self.stats
    }

    /// Objects listed by leaf `node`.
    #[inline]
    pub fn leaf_objects(&self, node: &Node) -> &[u32] {
        &self.objects[node.start as usize..(node.start + node.len) as usize]
    }

    /// Where the tree's objects are, as boxes: per node with objects below,
    /// the union of its leaves' content bounds ([`Tree::content`]), for the
    /// nodes at the deepest level down to `max_depth` (leaves above it count
    /// as theirs) that gives at most `max_boxes` boxes (the root's one box
    /// when none does). Every hit point of an object in the tree is in one
    /// of them: it is in a leaf that lists the object, inside that leaf's
    /// content bounds.
    pub fn content_boxes(&self, max_depth: u32, max_boxes: usize) -> Vec<Aabb> {
        // Each node's union, children before parents (they are numbered after them).
        let mut below = vec![Aabb::EMPTY; self.nodes.len()];
        for n in (0..self.nodes.len()).rev() {
            let node = &self.nodes[n];
            below[n] = if !node.is_leaf() {
                (0..8).fold(Aabb::EMPTY, |u, k| {
                    u.union(&below[(node.child + k) as usize])
                })
            } else if node.len == 0 {
                Aabb::EMPTY
            } else {
                let [lo, hi] = self.content[n];
                Aabb::new(lo, hi)
            };
        }
        let at = |depth: u32| -> Vec<Aabb> {
            let mut out = Vec::new();
            let mut stack = vec![(0u32, 0u32)];
            while let Some((n, d)) = stack.pop() {
                let node = &self.nodes[n as usize];
                if d < depth && !node.is_leaf() {
                    stack.extend((0..8).map(|k| (node.child + k, d + 1)));
                } else if !below[n as usize].is_empty() {
                    out.push(below[n as usize]);
                }
            }
            out
        };
        let mut best = at(0);
        for depth in 1..=max_depth {
            let boxes = at(depth);
            if boxes.len() > max_boxes {
                break;
            }
            best = boxes;
        }
        best
    }

    /// True when [`Tree::descend`] from the root would certainly end in
    /// `leaf` for `q`. On each axis `q` must be strictly above the leaf's
    /// lower face (which is, bit for bit, the split plane of the ancestor
    /// whose upper half the leaf is in, and the descent's `>` puts points on
    /// it below) and more than `tol` under its upper face (an ancestor's
    /// split plane to within rounding, far less than `tol`); a face on the
    /// cube's own face bounds nothing (the descent never compares against
    /// it, and eye rays from outside start exactly on it). Any other node
    /// index (an inner node, or none at all) is refused. Points it refuses
    /// are searched from the root, so a walk's start leaf is the same
    /// either way.
    #[inline]
    pub fn surely_holds(&self, leaf: u32, q: DVec3) -> bool {
        let Some(n) = self.nodes.get(leaf as usize).filter(|n| n.is_leaf()) else {
            return false;
        };
        let (q, min) = (q.to_array(), n.min.to_array());
        let top = n.size - self.tol;
        let mut inside = true;
        for a in 0..3 {
            inside &= q[a] > min[a] && q[a] < min[a] + top;
        }
        if inside {
            return true;
        }
        // Outside on some axis: fine only where that face is the cube's.
        let (cube_min, cube_max) = (self.root.min.to_array(), self.root.max.to_array());
        let mut ok = true;
        for a in 0..3 {
            let hi = min[a] + top;
            ok &= q[a] > min[a] || min[a] <= cube_min[a];
            ok &= q[a] < hi || hi >= cube_max[a] - 2.0 * self.tol;
        }
        ok
    }

    /// True when every point `n.holds` is in the closed cube: per axis
    /// `root.min <= n.min` and `n.min + n.size <= root.max`, the very sums
    /// [`Node::holds`] compares against.
    fn root_contains(&self, n: &Node) -> bool {
        let (lo, hi) = (self.root.min.to_array(), self.root.max.to_array());
        let min = n.min.to_array();
        (0..3).all(|a| lo[a] <= min[a] && min[a] + n.size <= hi[a])
    }

    /// Descend from `from` to the leaf holding `q` (child
    /// `(x>cx) + 2(y>cy) + 4(z>cz)` at each level), counting levels.
    #[inline]
    pub fn descend(&self, from: u32, q: DVec3, steps: &mut u64) -> u32 {
        let mut n = from;
        loop {
            let node = &self.nodes[n as usize];
            if node.is_leaf() {
                return n;
            }
            let c = node.center();
            let i = (q.x > c.x) as u32 | ((q.y > c.y) as u32) << 1 | ((q.z > c.z) as u32) << 2;
            n = node.child + i;
            *steps += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Shape, Sphere};
    use crate::scene::Object;

    fn spheres(centres: &[[f64; 3]], r: f64) -> Scene {
        let mut scene = crate::nff::parse_str(
            "v\nfrom 0 0 -10\nat 0 0 0\nup 0 1 0\nangle 45\nhither 0.01\nresolution 8 8\n",
            "t",
        )
        .expect("scene");
        scene.objects = centres
            .iter()
            .map(|c| Object {
                shape: Shape::Sphere(Sphere::new(DVec3::from(*c), r).unwrap()),
                material: 0,
            })
            .collect();
        scene
    }

    /// Points on `shape`'s surface: a latitude-longitude grid on a sphere,
    /// a barycentric grid on a triangle.
    fn surface_samples(shape: &Shape) -> Vec<DVec3> {
        let mut out = Vec::new();
        match shape {
            Shape::Sphere(s) => {
                for i in 0..=40 {
                    for k in 0..80 {
                        let (th, ph) = (
                            std::f64::consts::PI * i as f64 / 40.0,
                            std::f64::consts::TAU * k as f64 / 80.0,
                        );
                        let d = DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                        out.push(s.center + d * s.radius);
                    }
                }
            }
            Shape::Triangle(t) => {
                let v = t.vertices();
                for i in 0..=40 {
                    for k in 0..=40 - i {
                        let (a, b) = (i as f64 / 40.0, k as f64 / 40.0);
                        out.push(v[0] + (v[1] - v[0]) * a + (v[2] - v[0]) * b);
                    }
                }
            }
            _ => unreachable!("spheres and triangles only"),
        }
        out
    }

    #[test]
    fn content_boxes_hold_every_surface_point_in_the_tree() {
        // Proves: at every level, the content boxes (what the primary rays'
        // outline projects) hold every point of every object's surface in a
        // leaf listing it; deeper levels give more, smaller boxes, and a
        // budget of one box gives the root's. (Children are numbered after
        // their parents, which the boxes' bottom-up union relies on.)
        let c: Vec<[f64; 3]> = (0..27)
            .map(|k| {
                [
                    (k % 3) as f64 * 2.0,
                    (k / 3 % 3) as f64 * 1.7,
                    (k / 9) as f64 * 2.2,
                ]
            })
            .collect();
        let scene = spheres(&c, 0.5);
        let params = OctreeParams {
            max_objects: 2,
            max_depth: 6,
            maps: Maps::M123,
        };
        let t = Tree::build(&scene, &params, Some(Maps::M123));
        for (i, n) in t.nodes.iter().enumerate() {
            assert!(
                n.is_leaf() || n.child as usize > i,
                "node {i}'s children come first"
            );
        }
        let mut counts = Vec::new();
        for depth in 0..=5 {
            let boxes = t.content_boxes(depth, usize::MAX);
            let mut checked = 0;
            for (i, n) in t.nodes.iter().enumerate() {
                if !n.is_leaf() {
                    continue;
                }
                for &j in t.leaf_objects(n) {
                    for p in surface_samples(&scene.objects[j as usize].shape) {
                        if p.cmpge(n.min).all() && p.cmple(n.max()).all() {
                            checked += 1;
                            assert!(
                                boxes
                                    .iter()
                                    .any(|b| p.cmpge(b.min).all() && p.cmple(b.max).all()),
                                "depth {depth}: leaf {i}, object {j}: {p} in no box"
                            );
                        }
                    }
                }
            }
            assert!(checked > 1000, "only {checked} points");
            counts.push(boxes.len());
        }
        assert_eq!(counts[0], 1);
        assert!(counts.windows(2).all(|w| w[0] <= w[1]), "{counts:?}");
        assert!(counts[3] >= 27, "{counts:?}");
        assert_eq!(t.content_boxes(5, 1).len(), 1);
        assert_eq!(t.content_boxes(5, counts[2]).len(), counts[2]);
    }

    #[test]
    fn leaf_content_holds_every_surface_point_in_the_leaf() {
        // Proves: a leaf's content bounds hold every point of its objects'
        // surfaces inside the leaf (a ray that misses them hits none of its
        // objects there), and are tighter than the leaf in places.
        let mut c = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..4 {
                    c.push([i as f64, j as f64 * 1.1, k as f64 * 0.9]);
                }
            }
        }
        let mut scene = spheres(&c, 0.6);
        for i in 0..20 {
            let a = DVec3::new(i as f64 * 0.2, 0.1 + i as f64 * 0.1, 3.0 - i as f64 * 0.15);
            let v = [
                a,
                a + DVec3::new(1.3, 0.7, 0.2),
                a + DVec3::new(0.1, 1.1, 0.9),
            ];
            scene.objects.push(Object {
                shape: Shape::Triangle(crate::geometry::Triangle::new(v, None).unwrap()),
                material: 0,
            });
        }
        let params = OctreeParams {
            max_objects: 2,
            max_depth: 5,
            maps: Maps::M123,
        };
        let t = Tree::build(&scene, &params, Some(Maps::M123));
        let (mut tighter, mut checked) = (0, 0);
        for (i, n) in t.nodes.iter().enumerate() {
            if !n.is_leaf() || n.len == 0 {
                continue;
            }
            let [lo, hi] = t.content[i];
            let (min, max) = (n.min, n.max());
            for &j in t.leaf_objects(n) {
                for p in surface_samples(&scene.objects[j as usize].shape) {
                    if p.cmpge(min).all() && p.cmple(max).all() {
                        checked += 1;
                        assert!(
                            p.cmpge(lo).all() && p.cmple(hi).all(),
                            "leaf {i}, object {j}: {p} outside {lo}..{hi}"
                        );
                    }
                }
            }
            tighter += (hi - lo).cmplt((max - min) * 0.9).any() as usize;
        }
        assert!(checked > 10_000, "only {checked} surface points checked");
        assert!(tighter > 10, "content bounds tighter than {tighter} leaves");
    }

    #[test]
    fn surround_pointers_point_at_touching_same_size_nodes() {
        // A lattice dense enough to split two levels.
        let mut c = Vec::new();
        for i in 0..6 {
            for j in 0..6 {
                for k in 0..6 {
                    c.push([i as f64, j as f64, k as f64]);
                }
            }
        }
        let scene = spheres(&c, 0.3);
        let params = OctreeParams {
            max_objects: 8,
            max_depth: 3,
            maps: Maps::M12,
        };
        let t = Tree::build(&scene, &params, Some(Maps::M12));
        assert!(t.stats().depth >= 2);
        for (i, n) in t.nodes.iter().enumerate() {
            for axis in 0..3 {
                for positive in [false, true] {
                    let p = t.surround[i][face(axis, positive)];
                    if p == NONE {
                        // Only on the cube's boundary.
                        let edge = if positive { n.max()[axis] } else { n.min[axis] };
                        let cube = if positive {
                            t.root.max[axis]
                        } else {
                            t.root.min[axis]
                        };
                        assert_eq!(edge, cube);
                        continue;
                    }
                    let m = &t.nodes[p as usize];
                    // Touching across the face, at least as big, covering the face.
                    let (mine, theirs) = if positive {
                        (n.max()[axis], m.min[axis])
                    } else {
                        (n.min[axis], m.max()[axis])
                    };
                    assert_eq!(mine, theirs, "node {i} axis {axis}");
                    assert!(m.size >= n.size);
                    // Map 2: a split neighbour is never left pointed at coarser than needed.
                    if m.size > n.size {
                        assert!(
                            m.is_leaf(),
                            "node {i}: a coarser split neighbour should have been refined"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn objects_on_split_planes_are_listed_on_both_sides() {
        // Spheres centred on the cube's mid planes.
        let c: Vec<[f64; 3]> = (0..12).map(|i| [0.0, (i as f64) - 5.5, 0.0]).collect();
        let scene = spheres(&c, 0.25);
        let t = Tree::build(
            &scene,
            &OctreeParams {
                max_objects: 1,
                max_depth: 2,
                maps: Maps::M123,
            },
            None,
        );
        // Every sphere is listed by leaves on both sides of x = centre.
        let cx = t.root.center().x;
        for j in 0..12u32 {
            let mut sides = [false, false];
            for n in t.nodes.iter().filter(|n| n.is_leaf()) {
                if t.leaf_objects(n).contains(&j) {
                    sides[(n.min.x >= cx) as usize] = true;
                }
            }
            assert_eq!(sides, [true, true], "sphere {j}");
        }
    }
}
