//! The build's limits leave every shipped scene's octree as the thesis'
//! rule alone builds it: no shipped scene but shells-2 (721 nested spheres)
//! meets the separation rule, a budget or the depth cap, for either search;
//! shells-2's tree stays within the budgets.

use octofarm_shared::accel::AccelKind;
use octofarm_shared::{RenderSettings, Renderer, nff};
use std::path::PathBuf;

fn stat(pairs: &[(&'static str, String)], key: &str) -> f64 {
    let (_, v) = pairs
        .iter()
        .find(|(k, _)| *k == key)
        .unwrap_or_else(|| panic!("no stat `{key}`"));
    v.parse().unwrap()
}

#[test]
fn shipped_scenes_meet_no_build_limit_but_the_shells_budget() {
    // Proves: the new limits change no shipped tree (nothing refused, the
    // depth cap above max_depth), and bound the one family that needs it.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut checked = 0;
    for sub in ["spd", "thesis"] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(root.join(sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "nff"))
            .collect();
        files.sort();
        for path in files {
            let name = path.file_stem().unwrap().to_string_lossy().to_string();
            let scene = nff::load(&path).unwrap();
            let n = scene.objects.len() as f64;
            for accel in [AccelKind::Threaded, AccelKind::Glassner] {
                let settings = RenderSettings {
                    accel,
                    ..Default::default()
                };
                let r = Renderer::new(scene.clone(), &settings).unwrap();
                let s = r.build_stats();
                let (refused_sep, refused_budget) = (
                    stat(&s, "octree splits refused (unseparated)"),
                    stat(&s, "octree splits refused (budget)"),
                );
                let (nodes, refs) = (
                    stat(&s, "octree nodes"),
                    stat(&s, "octree object references"),
                );
                println!(
                    "{sub}/{name} {accel:?}: n {n} nodes {nodes} refs {refs} depth {} cap {} refused {refused_sep}/{refused_budget} run {} tests {}",
                    stat(&s, "octree depth reached"),
                    stat(&s, "octree depth cap"),
                    stat(&s, "octree longest unseparated run"),
                    stat(&s, "octree overlap tests"),
                );
                assert!(
                    stat(&s, "octree depth cap") >= stat(&s, "octree max tree depth"),
                    "{name}: depth cap binds"
                );
                if name == "shells-2" {
                    assert!(refused_budget > 0.0, "{name}: the budget should bind");
                    assert!(nodes <= 4.0 * n + 131072.0 && refs <= 12.0 * n + 524288.0);
                } else {
                    assert_eq!(
                        (refused_sep, refused_budget),
                        (0.0, 0.0),
                        "{name} {accel:?}"
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 2 * 36, "only {checked} scenes");
}
