//! A render given a memory budget: the bound on what its accelerator
//! builds is known before building, grows with the object count, holds
//! what the builds make, and a scene over the budget is refused with an
//! error naming the bound and the budget (nothing built, no abort).

use octofarm_shared::accel::memory::Estimate;
use octofarm_shared::accel::octree::{Limits, OverBudget, Tree};
use octofarm_shared::accel::{AccelKind, OctreeParams};
use octofarm_shared::measure::adversarial::{FAMILIES, Family, scene};
use octofarm_shared::{Error, RenderSettings, Renderer};

#[test]
fn the_bound_holds_every_family_tree_and_grows_with_n() {
    // Proves: each tree's bytes are within the estimate made before it was
    // built, and the estimate grows with the object count (not per pixel).
    let params = OctreeParams::default();
    for &family in FAMILIES {
        let mut last = 0;
        for n in [10, 1_000, 20_000] {
            let s = scene(family, n, 2);
            let e = Estimate::of(&s, AccelKind::Threaded, &params, 64, 64);
            let t = Tree::build(&s, &params, Some(params.maps));
            assert!(
                t.stats().memory_bytes as u64 + t.prims.memory_bytes() as u64 <= e.tree,
                "{family}, n {n}"
            );
            assert!(e.tree > last, "{family}: the bound grows with n");
            last = e.tree;
        }
    }
    // Brute force builds nothing.
    let s = scene(Family::Overlapping, 1_000, 2);
    assert_eq!(
        Estimate::of(&s, AccelKind::Brute, &params, 64, 64).total(),
        0
    );
}

#[test]
fn a_tree_over_its_budget_is_refused_before_it_is_built() {
    // Proves: `Tree::build_within` says which bound exceeded which budget,
    // and builds the same tree as `Tree::build` when it fits.
    let params = OctreeParams::default();
    let s = scene(Family::Overlapping, 2_000, 4);
    let needed = Limits::for_objects(2_000, &params).bytes(2_000);
    let refused = Tree::build_within(&s, &params, None, needed - 1).unwrap_err();
    assert_eq!(
        refused,
        OverBudget {
            needed,
            budget: needed - 1
        }
    );
    let t = Tree::build_within(&s, &params, None, needed).unwrap();
    assert_eq!(t.nodes.len(), Tree::build(&s, &params, None).nodes.len());
}

#[test]
fn a_render_over_its_budget_fails_with_a_clear_error() {
    // Proves: `Renderer::new_within` refuses a scene whose bound exceeds
    // the budget with `Error::Memory` (its message names both figures),
    // and renders one within it exactly as `Renderer::new`.
    let s = scene(Family::ThroughPoint, 5_000, 6);
    let settings = RenderSettings {
        accel: AccelKind::Threaded,
        width: Some(32),
        height: Some(32),
        ..Default::default()
    };
    let bound = Estimate::of(&s, settings.accel, &settings.octree, 32, 32).total();
    let err = Renderer::new_within(s.clone(), &settings, bound / 2)
        .err()
        .expect("refused");
    match &err {
        Error::Memory {
            objects,
            needed,
            budget,
        } => {
            assert_eq!((*objects, *needed, *budget), (5_000, bound, bound / 2));
        }
        other => panic!("wrong error: {other}"),
    }
    let text = err.to_string();
    assert!(
        text.contains(&bound.to_string()) && text.contains(&(bound / 2).to_string()),
        "{text}"
    );
    let within = Renderer::new_within(s.clone(), &settings, bound).unwrap();
    let plain = Renderer::new(s, &settings).unwrap();
    assert!(within.render_rows(0..32).pixels == plain.render_rows(0..32).pixels);
}
