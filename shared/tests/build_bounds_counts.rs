//! Every adversarial family (duplicates, near coincidence from 1e-9 to
//! 1e-2 of the objects' size, nested, through one point, mutually
//! overlapping, needles and slivers, a few huge among many tiny), from 2 to
//! 100,000 objects, builds both octrees within the build's limits: nodes
//! and leaf references within a small multiple of the object count, depth
//! within `8 + 1.3 log2 n`, and a number of overlap tests (the build's
//! work) within a multiple of the reference budget per level.

use octofarm_shared::accel::OctreeParams;
use octofarm_shared::accel::octree::budget::{
    Limits, NODES_FLOOR, NODES_PER_OBJECT, REFS_FLOOR, REFS_PER_OBJECT, depth_cap,
};
use octofarm_shared::accel::octree::{Maps, Tree};
use octofarm_shared::measure::adversarial::{FAMILIES, Family, scene};

/// Build `family` with `n` objects with both searches' trees and check
/// every count against the limits; returns the threaded tree.
fn check(family: Family, n: usize, params: &OctreeParams) -> Tree {
    let s = scene(family, n, 11);
    let limits = Limits::for_objects(n, params);
    let mut built = Vec::new();
    for maps in [Some(Maps::M123), None] {
        let t = Tree::build(&s, params, maps);
        let st = t.stats();
        let what = format!("{family}, n {n}, maps {maps:?}");
        assert!(
            st.nodes <= NODES_PER_OBJECT * n + NODES_FLOOR,
            "{what}: {} nodes",
            st.nodes
        );
        assert!(
            st.references <= REFS_PER_OBJECT * n + REFS_FLOOR,
            "{what}: {} refs",
            st.references
        );
        assert!(
            st.depth <= depth_cap(n).min(params.max_depth),
            "{what}: depth {}",
            st.depth
        );
        let per_level = 8 * limits.refs as u64;
        assert!(
            st.overlap_tests <= per_level * (st.depth as u64 + 1),
            "{what}: {} overlap tests",
            st.overlap_tests
        );
        assert!(
            st.memory_bytes as u64 <= limits.bytes(n),
            "{what}: {} bytes",
            st.memory_bytes
        );
        built.push(t);
    }
    // Both searches walk the same tree.
    let (a, b) = (&built[0], &built[1]);
    assert_eq!(
        (a.nodes.len(), a.objects.len()),
        (b.nodes.len(), b.objects.len())
    );
    built.swap_remove(0)
}

#[test]
fn every_family_stays_within_the_limits_up_to_ten_thousand_objects() {
    // Proves: counts stay bounded at every size for every family, with the
    // default parameters.
    for &family in FAMILIES {
        for n in [2, 9, 17, 100, 1_000, 10_000] {
            check(family, n, &OctreeParams::default());
        }
    }
}

#[test]
fn a_hundred_thousand_objects_stay_within_the_limits() {
    // Proves: the bound holds where the budget, not the depth, has to stop
    // the build (each family once at n = 1e5).
    for &family in FAMILIES {
        check(family, 100_000, &OctreeParams::default());
    }
}

#[test]
fn the_deepest_parameters_stay_within_the_limits() {
    // Proves: `--max-objects 1 --max-tree-depth 20`, the most a user can
    // ask for, is bounded the same way (the depth cap now binds).
    let params = OctreeParams {
        max_objects: 1,
        max_depth: 20,
        ..Default::default()
    };
    for &family in FAMILIES {
        let t = check(family, 1_000, &params);
        assert!(t.stats().depth <= depth_cap(1_000));
    }
}

#[test]
fn coincident_objects_stop_splitting_once_splits_separate_nothing() {
    // Proves: where splitting never tells objects apart (copies, shared
    // points, near coincidence far below the voxel), the separation rule
    // stops the split before the depth limit and well inside the budget.
    for family in [
        Family::DuplicateSpheres,
        Family::DuplicateTriangles,
        Family::Near(1e-9),
    ] {
        let t = check(family, 17, &OctreeParams::default());
        let st = t.stats();
        assert!(st.refused_unseparated > 0, "{family}: {st:?}");
        assert_eq!(st.refused_budget, 0, "{family}");
        assert!(
            st.depth < OctreeParams::default().max_depth,
            "{family}: depth {}",
            st.depth
        );
        assert!(
            st.max_leaf_objects == 17,
            "{family}: the copies stay together"
        );
    }
}
