//! Objects kept apart from the octree: the few objects so much larger than
//! the rest of the scene that their bounds alone would size the cube (the
//! SPD `balls` floor is 24 units wide, the sphereflake on it 1.9), which
//! makes the tree deep and every ray that misses the small part walk leaf by
//! leaf down to the big one. They are chosen at the build from the objects'
//! bounds, listed in no leaf, and tested (brute force, in index order) for
//! every ray before the walk; a nearest-hit walk then runs only up to their
//! nearest hit. Exactness: the answer is the nearer, by `(t, index)`, of
//! their nearest hit and the walk's over the other objects with `t` up to
//! it, which is the brute-force answer over all. Owns choosing and testing
//! them; must not walk the tree.

use crate::accel::{Hit, brute};
use crate::counters::Counters;
use crate::geometry::{Aabb, Ray};
use crate::scene::Object;

/// At most this many objects are kept apart (each costs every ray a test).
pub const MAX_APART: usize = 4;
/// An object is kept apart when the bounds of the objects left in the tree
/// are at most this fraction of the current bounds' largest side: a cube
/// half as wide needs a level fewer for the same leaf size. Measured on the
/// SPD floors (primary rays, 512x512, best of 5 interleaved): gears-4's,
/// which halves the bounds, +6 % (1/8 would have left it in the tree);
/// balls-4's (1/12.6) +15 %, tree-11's +58 %.
pub const SHRINK: f64 = 0.5;

/// The objects to keep apart, ascending: greedily, the object with the
/// largest box (largest side) while leaving it out shrinks the bounds of
/// the rest by [`SHRINK`], at most [`MAX_APART`], never all of them.
pub fn choose(bounds: &[Aabb]) -> Vec<u32> {
    let side = |b: &Aabb| (b.max - b.min).max_element();
    let mut by_size: Vec<u32> = (0..bounds.len() as u32).collect();
    by_size.sort_by(|&a, &b| side(&bounds[b as usize]).total_cmp(&side(&bounds[a as usize])));
    let mut apart: Vec<u32> = Vec::new();
    let union_without = |apart: &[u32]| {
        bounds
            .iter()
            .enumerate()
            .filter(|(j, _)| !apart.contains(&(*j as u32)))
            .fold(Aabb::EMPTY, |u, (_, b)| u.union(b))
    };
    let mut now = union_without(&apart);
    for &j in by_size.iter().take(MAX_APART) {
        if apart.len() + 1 >= bounds.len() {
            break;
        }
        let mut with = apart.clone();
        with.push(j);
        let rest = union_without(&with);
        // (False for a NaN side: such an object stays in the tree.)
        let shrinks = side(&rest) <= SHRINK * side(&now);
        if rest.is_empty() || !shrinks {
            break;
        }
        apart = with;
        now = rest;
    }
    apart.sort_unstable();
    apart
}

/// Nearest hit among `apart` (ascending) with `tmin < t < tmax`, the first
/// index winning a tie (as brute force).
#[inline]
pub fn nearest(
    apart: &[u32],
    objects: &[Object],
    ray: &Ray,
    tmin: f64,
    tmax: f64,
    c: &mut Counters,
) -> Option<Hit> {
    brute::nearest_of(listed(apart, objects), ray, (tmin, tmax), c)
}

/// The first of `apart` hit with `tmin < t < tmax`.
#[inline]
pub fn any(
    apart: &[u32],
    objects: &[Object],
    ray: &Ray,
    tmin: f64,
    tmax: f64,
    c: &mut Counters,
) -> Option<u32> {
    brute::first_of(listed(apart, objects), ray, (tmin, tmax), c)
}

/// The objects `apart` with their indices.
#[inline]
fn listed<'a>(apart: &'a [u32], objects: &'a [Object]) -> impl Iterator<Item = (u32, &'a Object)> {
    apart.iter().map(move |&j| (j, &objects[j as usize]))
}

/// The nearer of two hits by `(t, object index)`.
#[inline]
pub fn nearer(a: Option<Hit>, b: Option<Hit>) -> Option<Hit> {
    match (a, b) {
        (Some(x), Some(y)) => Some(if x.is_beaten_by(y.t, y.object) { y } else { x }),
        (x, None) => x,
        (None, y) => y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn cube(c: f64, half: f64) -> Aabb {
        Aabb::new(DVec3::splat(c - half), DVec3::splat(c + half))
    }

    #[test]
    fn a_floor_far_wider_than_the_rest_is_kept_apart() {
        // Ten small boxes near the origin and one 24-wide floor.
        let mut b: Vec<Aabb> = (0..10).map(|i| cube(i as f64 * 0.1, 0.5)).collect();
        b.insert(
            3,
            Aabb::new(DVec3::new(-12.0, -12.0, -0.5), DVec3::new(12.0, 12.0, -0.5)),
        );
        assert_eq!(choose(&b), vec![3]);
    }

    #[test]
    fn objects_of_like_size_all_stay_in_the_tree() {
        let b: Vec<Aabb> = (0..10)
            .map(|i| cube(i as f64, 0.5 + 0.1 * i as f64))
            .collect();
        assert!(choose(&b).is_empty());
        // Two objects, one huge: the other one is never left alone in the tree
        // by taking both, and one of two may go.
        let two = [cube(0.0, 100.0), cube(0.0, 0.1)];
        assert_eq!(choose(&two), vec![0]);
        assert!(choose(&[cube(0.0, 1.0)]).is_empty());
    }
}
