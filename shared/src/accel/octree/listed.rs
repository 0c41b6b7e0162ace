//! Searches over lists instead of walks: the nearest hit of an eye ray
//! among the objects its pixel lists in the item buffer
//! ([`crate::accel::item_buffer`]), and any hit of a shadow ray among the objects
//! its direction from the light lists in the light buffer
//! ([`crate::accel::light_buffer`]), nearest first. The objects kept apart from
//! the tree come first (as in the walks), then the listed ones up to the
//! first whose `near` is past the best hit (or the light). Exactness: every
//! tree object the ray can hit is listed, an object's hits are no nearer
//! than its `near`, and the tests and the tie rule are the walk's
//! ([`Nearest`]), so the nearest hit is the brute-force one and a shadow
//! ray is blocked exactly when brute force says so. Owns those searches;
//! must not walk the tree or build the lists.

use super::apart;
use super::build::Tree;
use super::walk::Nearest;
use crate::accel::Hit;
use crate::accel::item_buffer::Entry;
use crate::accel::light_buffer::LightBuffer;
use crate::accel::prims::PreparedRay;
use crate::counters::Counters;
use crate::geometry::Ray;
use crate::geometry::float::next_up;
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

/// Some object hit with `tmin < t < tmax` by shadow ray `ray`, whose origin
/// the light buffer `lb` sees in a cell (`tmax` is the light's distance);
/// `None` when it cannot say (the origin is at the light: the caller walks).
pub(super) fn any(
    tree: &Tree,
    objects: &[Object],
    ray: &Ray,
    (tmin, tmax): (f64, f64),
    lb: &LightBuffer,
    c: &mut Counters,
) -> Option<Option<u32>> {
    let (always, cell, bound) = lb.listed(ray.origin, tmax)?;
    c.shadow_rays_listed += 1;
    if !tree.apart.is_empty()
        && let Some(j) = apart::any(&tree.apart, objects, ray, tmin, tmax, c)
    {
        return Some(Some(j));
    }
    let pr = PreparedRay::new(ray, tree.prims.has_triangles());
    let hits = |j: u32, c: &mut Counters| tree.prims.test(objects, j, &pr, tmin, tmax, c).is_some();
    for &j in always {
        if hits(j, c) {
            return Some(Some(j));
        }
    }
    for e in cell {
        // No point of this object, or of the ones after it, is between
        // the ray's origin and the light.
        if e.near > bound {
            break;
        }
        if hits(e.object, c) {
            return Some(Some(e.object));
        }
    }
    Some(None)
}
