//! Coherent 2x2 packets of nearest-hit rays (primary rays of a pixel quad:
//! same eye, nearly the same direction). The rays walk together while they
//! are in the same leaf: the leaf's object list is read and mailboxed once
//! for all of them (while in lockstep they have tested exactly the same
//! objects), each ray tests the objects, computes its own exit, its own
//! termination (`best.t + tol <= exit`) and its own next leaf with the
//! single-ray code; when all go on into the same leaf the packet hops once.
//! When they part, each ray goes on alone from its current leaf with the
//! single-ray walk and a fresh mailbox stamp (it may test an object again:
//! the same hit, never better than itself under the tie rule).
//!
//! Exactness: every ray visits exactly the leaves its single-ray walk visits
//! (the next leaf comes from the same code on the same values) and keeps its
//! own best hit, so its answer is the single-ray walk's, hence brute force's.
//! Rays of different direction octants are walked one by one. Owns the
//! packet walk; must not shade or build.

use super::apart;
use super::build::NONE;
use super::mailbox;
use super::walk::{
    Nearest, NextLeaf, Scope, Step, Walker, nearest_in_tree, reciprocal, to_test, walk_alone,
};
use crate::accel::prims::PreparedRay;
use crate::accel::{Hit, Query};
use crate::counters::Counters;
use crate::geometry::Ray;
use glam::DVec3;

/// Nearest hits of four rays in `q.range`: exactly what
/// [`super::walk::nearest`] returns for each (with the same `from`: none of
/// them hits anything in the tree up to it). Each ray tries the previous
/// one's start leaf as its start hint (the first tries `q.hint`: see
/// [`super::walk::Leaves`]); also returns the last start leaf.
pub fn nearest4<N: NextLeaf>(
    s: &Scope<'_, N>,
    rays: &[Ray; 4],
    q: &Query,
    from: f64,
    c: &mut Counters,
) -> ([Option<Hit>; 4], u32) {
    let (tree, objects, (tmin, tmax)) = (s.tree, s.objects, q.range);
    let walk = (tmin.max(from), tmax);
    let mut hint = q.hint;
    if tree.apart.is_empty() {
        return (nearest4_in_tree(s, rays, walk, &mut hint, c), hint);
    }
    // The objects kept apart from the tree first (see `apart`); the packet
    // walks the whole range (its rays share it: walking each ray only up to
    // its own apart hit measured 2 % slower on balls-4 and tree-11), and
    // each ray keeps the nearer answer.
    let outside = rays
        .each_ref()
        .map(|r| apart::nearest(&tree.apart, objects, r, tmin, tmax, c));
    let inside = nearest4_in_tree(s, rays, walk, &mut hint, c);
    let hits = std::array::from_fn(|k| apart::nearer(inside[k], outside[k]));
    (hits, hint)
}

/// [`nearest4`] among the objects in the tree; `*hint` in and out.
fn nearest4_in_tree<N: NextLeaf>(
    s: &Scope<'_, N>,
    rays: &[Ray; 4],
    (tmin, tmax): (f64, f64),
    hint: &mut u32,
    c: &mut Counters,
) -> [Option<Hit>; 4] {
    let octant = |r: &Ray| (r.dir.x > 0.0, r.dir.y > 0.0, r.dir.z > 0.0);
    let o = octant(&rays[0]);
    if rays.iter().any(|r| octant(r) != o) {
        return std::array::from_fn(|k| {
            let range = (tmin, tmax);
            let (hit, leaves) = nearest_in_tree(s, &rays[k], range, *hint, c);
            if leaves.start != NONE {
                *hint = leaves.start;
            }
            hit
        });
    }
    let args = (s, rays, (tmin, tmax), hint, c);
    match o {
        (false, false, false) => nearest4_in::<N, false, false, false>(args),
        (true, false, false) => nearest4_in::<N, true, false, false>(args),
        (false, true, false) => nearest4_in::<N, false, true, false>(args),
        (true, true, false) => nearest4_in::<N, true, true, false>(args),
        (false, false, true) => nearest4_in::<N, false, false, true>(args),
        (true, false, true) => nearest4_in::<N, true, false, true>(args),
        (false, true, true) => nearest4_in::<N, false, true, true>(args),
        (true, true, true) => nearest4_in::<N, true, true, true>(args),
    }
}

/// The four rays of a packet, by field (a lane is one ray: its walk, its
/// prepared form, its search state). Kept apart and built by array literals:
/// a ~260-byte lane struct was moved through `memcpy` calls.
struct Lanes<const PX: bool, const PY: bool, const PZ: bool> {
    /// The walks; `None` for a ray that missed the cube or is finished.
    w: [Option<Walker<PX, PY, PZ>>; 4],
    pr: [PreparedRay; 4],
    st: [Nearest; 4],
}

/// A packet query: the walks' scope, the rays, `(tmin, tmax)`, the start hint.
type Packet<'a, N> = (
    &'a Scope<'a, N>,
    &'a [Ray; 4],
    (f64, f64),
    &'a mut u32,
    &'a mut Counters,
);

/// [`nearest4`] for four rays of one direction octant.
// Lanes are indexed by `k` in several arrays at once.
#[allow(clippy::needless_range_loop)]
#[inline(never)]
fn nearest4_in<N: NextLeaf, const PX: bool, const PY: bool, const PZ: bool>(
    (s, rays, range, hint, c): Packet<'_, N>,
) -> [Option<Hit>; 4] {
    let (tree, objects) = (s.tree, s.objects);
    // 1. Each ray clipped to the scene's bounds and started in its first leaf.
    let tri = tree.prims.has_triangles();
    let mut start = |ray: &Ray| {
        let inv = reciprocal(ray);
        let (t0, t1) = tree.hull.clip(ray, inv, range.0, range.1)?;
        let w = Walker::<PX, PY, PZ>::new::<N>(tree, ray, inv, (t0, t1), *hint, c);
        *hint = w.leaf;
        Some(w)
    };
    let w = [
        start(&rays[0]),
        start(&rays[1]),
        start(&rays[2]),
        start(&rays[3]),
    ];
    // No ray meets the scene's bounds (most packets of a sparse scene):
    // nothing to set up (tetra-6, primary rays: +3 % Mrays/s).
    if w.iter().all(Option::is_none) {
        return [None; 4];
    }
    // The triangle shear (three divisions) only for rays that walk.
    let shear = |k: usize| tri && w[k].is_some();
    let mut l = Lanes {
        pr: [
            PreparedRay::new(&rays[0], shear(0)),
            PreparedRay::new(&rays[1], shear(1)),
            PreparedRay::new(&rays[2], shear(2)),
            PreparedRay::new(&rays[3], shear(3)),
        ],
        w,
        st: [const { Nearest::new(f64::INFINITY) }; 4],
    };
    for st in &mut l.st {
        *st = Nearest::new(range.1);
    }
    let mut gave_up = [false; 4];
    // 2. Together while every ray still walking is in the same leaf; then
    //    the first ray left goes on alone with the packet's mailbox (its
    //    stamps are exactly the objects it tested), the others with fresh ones.
    let first = l.w.iter().flatten().map(|w| w.leaf).next();
    if let Some(leaf) = first {
        let together = l.w.iter().flatten().all(|w| w.leaf == leaf);
        mailbox::with(objects.len(), |mb| {
            if together {
                lockstep(s, leaf, &mut l, range, &mut gave_up, mb, c);
            }
            if let Some(k) = (0..4).find(|&k| l.w[k].is_some()) {
                gave_up[k] = !finish(s, &mut l, (k, range), mb, c);
            }
        });
    }
    // 3. The others alone, each with a fresh mailbox stamp.
    for k in 0..4 {
        if l.w[k].is_some() {
            gave_up[k] = !mailbox::with(objects.len(), |mb| finish(s, &mut l, (k, range), mb, c));
        }
    }
    let mut out = [l.st[0].best, l.st[1].best, l.st[2].best, l.st[3].best];
    for k in 0..4 {
        if gave_up[k] {
            c.octree_fallbacks += 1;
            out[k] = crate::accel::Brute.intersect(objects, &rays[k], range.0, range.1, c);
        }
    }
    out
}

/// Lane `k`'s walk alone from its current leaf to the end (the lane is
/// emptied) in `range`; false when it gave up.
#[inline(always)]
fn finish<N: NextLeaf, const PX: bool, const PY: bool, const PZ: bool>(
    s: &Scope<'_, N>,
    l: &mut Lanes<PX, PY, PZ>,
    (k, range): (usize, (f64, f64)),
    mb: &mut mailbox::Mailbox,
    c: &mut Counters,
) -> bool {
    let Some(w) = &mut l.w[k] else { return true };
    let done = walk_alone(s, &l.pr[k], range, w, &mut l.st[k], mb, c);
    l.w[k] = None;
    done
}

/// The packet's walk from `leaf`, where every lane is: lanes that finish
/// are emptied (marked in `gave_up` when they gave up); returns when at most
/// one is left or the rest part (each lane then at its own next leaf).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn lockstep<N: NextLeaf, const PX: bool, const PY: bool, const PZ: bool>(
    s: &Scope<'_, N>,
    mut leaf: u32,
    l: &mut Lanes<PX, PY, PZ>,
    range: (f64, f64),
    gave_up: &mut [bool; 4],
    mb: &mut mailbox::Mailbox,
    c: &mut Counters,
) {
    let (tree, search, objects) = (s.tree, s.search, s.objects);
    let mut live = l.w.iter().flatten().count();
    loop {
        let node = &tree.nodes[leaf as usize];
        // 1. The leaf's objects not yet tested by the packet, for each ray,
        //    unless every ray misses their bounds in the leaf (all test or
        //    none: the rays share the mailbox).
        let meets = |b: &[DVec3; 2]| {
            (0..4).any(|k| {
                l.w[k]
                    .as_ref()
                    .is_some_and(|w| w.meets(b, (range.0, l.st[k].far)))
            })
        };
        for &j in to_test(tree, leaf, live as u64, meets, c) {
            if mb.seen(j) {
                c.mailbox_skips += live as u64;
                continue;
            }
            for k in 0..4 {
                if l.w[k].is_some() {
                    l.st[k].consider(tree, objects, j, &l.pr[k], range, c);
                }
            }
        }
        // 2. Each ray's exit: finished, or its next leaf.
        let mut next = NONE;
        let mut parted = false;
        for k in 0..4 {
            let Some(w) = &mut l.w[k] else { continue };
            c.voxel_visits += 1;
            let exit = w.exit(tree, node);
            let step = if l.st[k].settled(tree, exit.0) {
                Step::Done
            } else {
                w.advance_lane(tree, search, exit, c)
            };
            match step {
                Step::Next => {
                    parted |= next != NONE && next != w.leaf;
                    next = w.leaf;
                    continue;
                }
                Step::Done => {}
                Step::GaveUp => gave_up[k] = true,
            }
            l.w[k] = None;
            live -= 1;
        }
        // 3. One hop for all, unless they part (or one or none is left).
        if live < 2 || parted {
            return;
        }
        leaf = next;
    }
}
