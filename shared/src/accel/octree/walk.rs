//! The voxel walk both octree searches share: clip the ray to the cube, find
//! the first leaf, and per leaf: test its objects (mailboxed), compute the
//! exit point from the three candidate planes, classify the exit (face, edge,
//! corner), step past it by Min_len / 2 along the exit normal(s), and ask the
//! search ([`NextLeaf`]) for the leaf holding that point.
//!
//! Exactness against brute force: a hit beyond the current leaf's exit does
//! not end the walk; it stays a candidate until the walk has passed its `t`.
//! Objects are tested with `tmax` just above the best `t` so an equal-`t` hit
//! of a lower index (in a later voxel) still wins, as it does in brute force.
//! Must not shade or build.

use super::build::{Node, Tree};
use super::mailbox;
use crate::accel::Hit;
use crate::accel::prims::PreparedRay;
use crate::counters::Counters;
use crate::geometry::Ray;
use crate::scene::Object;
use glam::DVec3;

/// Leaves a walk may visit per leaf a straight line can cross (3 * 2^depth)
/// before it is abandoned for brute force (counted in `octree_fallbacks`).
/// Never reached by a sound walk; it only bounds the damage of a numerical
/// surprise.
const STEP_FACTOR: u64 = 4;

/// Where the walk goes after a leaf.
pub trait NextLeaf {
    /// The leaf holding `q`, a point just past `leaf`'s exit; `exits` has bit
    /// `a` set for every axis `a` the ray exits across (1 bit: face, 2: edge,
    /// 3: corner); `positive[a]` is the sign of the ray direction.
    fn next(
        &self,
        tree: &Tree,
        leaf: u32,
        exits: u32,
        positive: [bool; 3],
        q: DVec3,
        c: &mut Counters,
    ) -> u32;
}

/// A ray prepared for plane tests: components as arrays (a runtime
/// `DVec3[a]` is a branchy match per access), reciprocal direction.
struct Prepared {
    origin: [f64; 3],
    dir: [f64; 3],
    inv: [f64; 3],
    positive: [bool; 3],
}

/// What a leaf visit tells the walk.
enum Visit {
    /// Go on to the next leaf.
    Continue,
    /// The answer is known.
    Stop,
}

/// Walk the leaves `ray` crosses in `(tmin, tmax)`, in order, calling `visit`
/// with each leaf and its exit distance. Returns false when the walk gave up
/// (the caller then answers by brute force).
#[inline]
fn walk<N: NextLeaf>(
    tree: &Tree,
    search: &N,
    ray: &Ray,
    tmin: f64,
    tmax: f64,
    c: &mut Counters,
    mut visit: impl FnMut(&Node, f64, &mut Counters) -> Visit,
) -> bool {
    // 1. Clip to the cube; rays that miss it hit nothing.
    let Some((t0, t1)) = tree.root.clip(ray, tmin, tmax) else {
        return true;
    };
    let prep = Prepared {
        origin: ray.origin.to_array(),
        dir: ray.dir.to_array(),
        inv: (DVec3::ONE / ray.dir).to_array(),
        positive: [ray.dir.x > 0.0, ray.dir.y > 0.0, ray.dir.z > 0.0],
    };
    // 2. The first leaf, from the root.
    c.tree_searches_start += 1;
    let mut leaf = tree.descend(0, ray.at(t0), &mut c.descent_steps);
    let mut t = t0;
    let max_steps = STEP_FACTOR * 3 * (2u64 << tree.stats().depth) + 64;
    for _ in 0..max_steps {
        c.voxel_visits += 1;
        let node = &tree.nodes[leaf as usize];
        // 3. Exit distance and point.
        let (t_exit, exits, q) = exit(tree, node, ray, &prep, t);
        if let Visit::Stop = visit(node, t_exit, c) {
            return true;
        }
        if t_exit >= t1 || !inside(&tree.root, q) {
            return true;
        }
        match exits.count_ones() {
            1 => c.exits_face += 1,
            2 => c.exits_edge += 1,
            _ => c.exits_corner += 1,
        }
        // 4. The next leaf, from the search.
        leaf = search.next(tree, leaf, exits, prep.positive, q, c);
        t = t_exit;
    }
    false
}

/// Exit of `node` for a ray inside it from `t`: the nearest of the three
/// candidate planes (chosen by direction sign; one subtraction and one
/// multiplication each), the axes whose exit plane the exit point is on (or
/// past, within the tolerance), and the point `Min_len / 2` past the exit
/// along those axes' normals.
#[inline]
fn exit(tree: &Tree, node: &Node, ray: &Ray, prep: &Prepared, t: f64) -> (f64, u32, DVec3) {
    // 1. The three candidate planes and their distances (straight-line code
    //    per axis: the compiler keeps everything in registers).
    let min = node.min.to_array();
    let max = node.max().to_array();
    let plane = |a: usize| if prep.positive[a] { max[a] } else { min[a] };
    let dist = |a: usize| {
        if prep.dir[a] != 0.0 {
            (plane(a) - prep.origin[a]) * prep.inv[a]
        } else {
            f64::INFINITY
        }
    };
    let (t0, t1, t2) = (dist(0), dist(1), dist(2));
    // The first strictly smallest wins, as a scan with `<` from +inf picks
    // (a NaN, from a subnormal direction on the plane, never wins).
    let (mut t_exit, mut nearest) = (f64::INFINITY, 0);
    if t0 < t_exit {
        t_exit = t0;
    }
    if t1 < t_exit {
        (t_exit, nearest) = (t1, 1);
    }
    if t2 < t_exit {
        (t_exit, nearest) = (t2, 2);
    }
    // 2. Never behind the walk (a rounding error can put the ray a hair outside).
    let t_exit = t_exit.max(t);
    let p = ray.at(t_exit).to_array();
    // 3. Every axis whose exit plane the point is on is crossed; step past them.
    //    The other coordinates stay on the voxel's face (clamped as
    //    `DVec3::clamp` does: a rounding error must not put the point outside
    //    the voxel, or the cube), nudged a quarter tolerance the way the ray
    //    goes: a point exactly on a neighbour's split plane then lands on the
    //    side the ray continues into (the `>` of the descent would otherwise
    //    pick one side for every direction, and a ray through a voxel edge
    //    could step back and forth).
    let tau = tree.tol * 0.25;
    let step = |a: usize| -> (u32, f64) {
        let lo = if p[a] > min[a] { p[a] } else { min[a] };
        let clamped = if lo < max[a] { lo } else { max[a] };
        if prep.dir[a] == 0.0 {
            return (0, clamped);
        }
        let pl = plane(a);
        let beyond = if prep.positive[a] {
            p[a] - pl
        } else {
            pl - p[a]
        };
        if a == nearest || beyond >= -tau {
            let q = if prep.positive[a] {
                pl + tree.step
            } else {
                pl - tree.step
            };
            (1 << a, q)
        } else {
            (0, clamped + if prep.positive[a] { tau } else { -tau })
        }
    };
    let ((e0, q0), (e1, q1), (e2, q2)) = (step(0), step(1), step(2));
    (t_exit, 1 << nearest | e0 | e1 | e2, DVec3::new(q0, q1, q2))
}

/// True when `q` is in the closed box.
#[inline]
pub fn inside(b: &crate::geometry::Aabb, q: DVec3) -> bool {
    q.cmpge(b.min).all() && q.cmple(b.max).all()
}

/// The next representable value above `t` (so `t' < next_up(t)` accepts `t' == t`).
#[inline]
fn next_up(t: f64) -> f64 {
    if t.is_nan() || t == f64::INFINITY {
        t
    } else if t == 0.0 {
        f64::from_bits(1)
    } else if t > 0.0 {
        f64::from_bits(t.to_bits() + 1)
    } else {
        f64::from_bits(t.to_bits() - 1)
    }
}

/// Nearest hit with `tmin < t < tmax`: exactly the brute-force answer.
pub fn nearest<N: NextLeaf>(
    tree: &Tree,
    search: &N,
    objects: &[Object],
    ray: &Ray,
    tmin: f64,
    tmax: f64,
    c: &mut Counters,
) -> Option<Hit> {
    // A hit this close to a leaf's exit may still be beaten (or tied by a
    // lower index) in the next leaf: go on until the walk is past it.
    let slack = tree.tol;
    let pr = PreparedRay::new(ray);
    let done = mailbox::with(objects.len(), |mb| {
        let mut best: Option<Hit> = None;
        let ok = walk(tree, search, ray, tmin, tmax, c, |node, t_exit, c| {
            for &j in tree.leaf_objects(node) {
                if mb.seen(j) {
                    c.mailbox_skips += 1;
                    continue;
                }
                let far = best.map_or(tmax, |b| next_up(b.t).min(tmax));
                if let Some(s) = tree.prims.test(objects, j, &pr, tmin, far, c) {
                    let better = match best {
                        None => true,
                        Some(b) => s.t < b.t || (s.t == b.t && j < b.object),
                    };
                    if better {
                        best = Some(Hit {
                            t: s.t,
                            object: j,
                            surface: s,
                        });
                    }
                }
            }
            match best {
                Some(b) if b.t + slack <= t_exit => Visit::Stop,
                _ => Visit::Continue,
            }
        });
        ok.then_some(best)
    });
    match done {
        Some(best) => best,
        None => {
            c.octree_fallbacks += 1;
            crate::accel::Brute.intersect(objects, ray, tmin, tmax, c)
        }
    }
}

/// True when anything is hit with `tmin < t < tmax` (stops at the first).
pub fn any<N: NextLeaf>(
    tree: &Tree,
    search: &N,
    objects: &[Object],
    ray: &Ray,
    tmin: f64,
    tmax: f64,
    c: &mut Counters,
) -> bool {
    let pr = PreparedRay::new(ray);
    let done = mailbox::with(objects.len(), |mb| {
        let mut hit = false;
        let ok = walk(tree, search, ray, tmin, tmax, c, |node, _, c| {
            for &j in tree.leaf_objects(node) {
                if mb.seen(j) {
                    c.mailbox_skips += 1;
                    continue;
                }
                if tree.prims.test(objects, j, &pr, tmin, tmax, c).is_some() {
                    hit = true;
                    return Visit::Stop;
                }
            }
            Visit::Continue
        });
        ok.then_some(hit)
    });
    match done {
        Some(hit) => hit,
        None => {
            c.octree_fallbacks += 1;
            crate::accel::Brute.occluded(objects, ray, tmin, tmax, c)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn next_up_is_the_next_float() {
        assert!(next_up(1.0) > 1.0);
        assert_eq!(next_up(1.0), 1.0 + f64::EPSILON);
        assert!(next_up(0.0) > 0.0);
        assert!(next_up(-1.0) > -1.0);
        assert_eq!(next_up(f64::INFINITY), f64::INFINITY);
    }
}
