//! Statistics counters in the thesis' terms, kept per thread (or per task)
//! and merged once. Owns the names and merging; must not time or print.

use serde::{Deserialize, Serialize};

macro_rules! counters {
    ($($(#[doc = $doc:literal])* $name:ident,)*) => {
        /// Event counts of a render (or part of one). All fields add up under [`Counters::merge`].
        #[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
        #[serde(default)]
        pub struct Counters {
            $($(#[doc = $doc])* pub $name: u64,)*
        }

        impl Counters {
            /// Every counter's name, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($name)),*];

            /// Add `other` into `self`.
            pub fn merge(&mut self, other: &Counters) {
                $(self.$name += other.$name;)*
            }

            /// `(name, value)` for every counter, in declaration order.
            pub fn to_pairs(&self) -> Vec<(&'static str, u64)> {
                vec![$((stringify!($name), self.$name)),*]
            }

            /// Counters from `(name, value)` pairs; unknown names are ignored
            /// (a newer peer may count more things).
            pub fn from_pairs<S: AsRef<str>>(pairs: &[(S, u64)]) -> Counters {
                let mut c = Counters::default();
                for (k, v) in pairs {
                    match k.as_ref() {
                        $(stringify!($name) => c.$name = *v,)*
                        _ => {}
                    }
                }
                c
            }
        }
    };
}

counters! {
    /// Eye rays cast.
    rays_primary,
    /// Shadow rays cast (toward a light in front of the surface).
    rays_shadow,
    /// Mirror-reflection rays cast.
    rays_reflected,
    /// Refraction rays cast.
    rays_refracted,
    /// Refraction rays turned into reflections by total internal reflection.
    rays_total_internal,
    /// Secondary rays not cast because the ray tree reached `--max-depth`.
    cut_by_depth,
    /// Secondary rays not cast because their weight fell under `--cutoff`.
    cut_by_weight,
    /// Shadow rays not cast because the light is behind the surface.
    shadow_skipped_backfacing,
    /// Shadow rays that found an occluder.
    shadow_occluded,
    /// Shadow rays whose light's last occluder at the same ray-tree level
    /// blocked them again (the shadow cache: one object test, no walk).
    shadow_cache_hits,
    /// Rays (of any kind but shadow) that hit something.
    hits,
    /// Ray-sphere intersection tests.
    tests_sphere,
    /// Ray-triangle intersection tests.
    tests_triangle,
    /// Ray-polygon (more than 3 vertices) intersection tests.
    tests_polygon,
    /// Ray-cone/cylinder intersection tests.
    tests_cone,
    /// Eye rays left without an octree walk (their accelerator's
    /// `Accel::outline`): their pixel is more than a pixel from where the
    /// camera sees the scene's bounds, so they miss everything in the tree.
    rays_outside_outline,
    /// Eye rays answered from the item buffer (`crate::accel::item_buffer`):
    /// tested only against the objects their pixel lists, nearest first,
    /// with no walk.
    rays_listed,
    /// Shadow rays answered from the light buffer (`crate::accel::light_buffer`):
    /// tested only against the objects their direction from the light
    /// lists, nearest the light first, with no walk.
    shadow_rays_listed,
    /// Octree leaves visited by rays.
    voxel_visits,
    /// Octree searches from the root that find a ray's first voxel (every
    /// octree walk but those counted in `start_hints`).
    tree_searches_start,
    /// Octree walks started without a search: the leaf an earlier walk of
    /// the same shading point started or ended in surely holds the start
    /// point (a shadow or mirror ray from a hit, the next pixel's eye ray).
    start_hints,
    /// Octree searches descending from the root for the next voxel (Glassner's
    /// top-down search; threaded edge/corner exits without Map 3).
    tree_searches_root,
    /// Octree searches descending from a neighbour reached by a pointer (threaded).
    tree_searches_neighbour,
    /// Octree node levels descended in all searches.
    descent_steps,
    /// Neighbour (surround) pointer hops taken.
    pointer_hops,
    /// Voxel exits through a face.
    exits_face,
    /// Voxel exits through an edge (two exit planes tie).
    exits_edge,
    /// Voxel exits through a corner (three exit planes tie).
    exits_corner,
    /// Object tests saved by mailboxing (object already tested by this ray).
    mailbox_skips,
    /// Octree leaves with objects whose objects were not tested because the
    /// ray misses the bounds of their surfaces in the leaf.
    content_misses,
    /// Empty boxes crossed in one step (runs of empty leaves; each is one
    /// voxel visit, and the leaf past it is searched from the root).
    empty_skips,
    /// Octree walks abandoned for brute force after too many steps (numerical
    /// trouble; 0 in every test and benchmark).
    octree_fallbacks,
    /// Pixel squares split in four by adaptive antialiasing (`--aa adaptive`).
    aa_squares_split,
    /// Shadow rays not cast toward a light the scene plan left out (it reaches nothing seen).
    shadow_skipped_light_left_out,
    /// Highlight `powf` calls left out where the term is exactly 0 (`spec^shine` underflows).
    highlights_left_out,
}

impl Counters {
    /// Object intersection tests of every shape.
    pub fn object_tests(&self) -> u64 {
        self.tests_sphere + self.tests_triangle + self.tests_polygon + self.tests_cone
    }

    /// Rays of every kind.
    pub fn rays(&self) -> u64 {
        self.rays_primary
            + self.rays_shadow
            + self.rays_reflected
            + self.rays_refracted
            + self.rays_total_internal
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_adds_and_pairs_round_trip() {
        let mut a = Counters {
            rays_primary: 2,
            tests_cone: 5,
            ..Default::default()
        };
        let b = Counters {
            rays_primary: 3,
            exits_corner: 1,
            ..Default::default()
        };
        a.merge(&b);
        assert_eq!((a.rays_primary, a.tests_cone, a.exits_corner), (5, 5, 1));
        let pairs: Vec<(String, u64)> = a
            .to_pairs()
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        assert_eq!(Counters::from_pairs(&pairs), a);
        assert_eq!(Counters::NAMES.len(), pairs.len());
    }
}
