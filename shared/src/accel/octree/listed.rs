//! The nearest hit of an eye ray among the objects its pixel lists in the
//! item buffer ([`crate::item_buffer`]), nearest first, instead of a walk:
//! the objects kept apart from the tree first (as the walk does), then the
//! listed ones up to the first whose `near` is past the best hit. Exactness:
//! every tree object the ray can hit is listed, an object's hits are no
//! nearer than its `near`, and the tests and the tie rule are the walk's
//! ([`Nearest`]), so the answer is the brute-force one. Owns that search;
//! must not walk the tree or build the lists.

use super::apart;
use super::build::Tree;
use super::walk::{Nearest, next_up};
use crate::accel::Hit;
use crate::accel::prims::PreparedRay;
use crate::counters::Counters;
use crate::geometry::Ray;
use crate::item_buffer::Entry;
use crate::scene::Object;

/// Nearest hit with `tmin < t < tmax` of `ray`, whose pixel lists `listed`
/// (nearest first) of the tree's objects.
pub(super) fn nearest<'e>(
    tree: &Tree,
    objects: &[Object],
    ray: &Ray,
    (tmin, tmax): (f64, f64),
    listed: impl Iterator<Item = &'e Entry>,
    c: &mut Counters,
) -> Option<Hit> {
    c.rays_listed += 1;
    let outside = if tree.apart.is_empty() {
        None
    } else {
        apart::nearest(&tree.apart, objects, ray, tmin, tmax, c)
    };
    let mut listed = listed.peekable();
    if listed.peek().is_none() {
        return outside;
    }
    // Up to and including the apart hit's `t`: a listed object as near with
    // a lower index still wins.
    let until = outside.map_or(tmax, |h| next_up(h.t).min(tmax));
    let pr = PreparedRay::new(ray, tree.prims.has_triangles());
    let mut st = Nearest::new(until);
    for e in listed {
        // Every hit of this object, and of the ones after it, is at least
        // `near` away: past the best hit (or `until`), none can win or tie.
        if e.near > st.far {
            break;
        }
        st.consider(tree, objects, e.object, &pr, (tmin, until), c);
    }
    apart::nearer(st.best, outside)
}
