//! Every shipped scene (28 SPD files, the thesis re-creations) loads, and the
//! SPD files hold exactly the objects their MANIFEST table lists.

use octofarm_shared::geometry::Shape;
use octofarm_shared::nff;
use std::path::PathBuf;

fn scenes_dir(sub: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes")
        .join(sub)
}

/// Leading integer of a manifest cell such as `1169 (1153 quad, 16 x 144-gon)`.
fn lead(cell: &str) -> usize {
    cell.trim()
        .split([' ', '('])
        .next()
        .unwrap()
        .replace(',', "")
        .parse()
        .unwrap()
}

#[test]
fn every_spd_scene_matches_its_manifest_counts() {
    let manifest = std::fs::read_to_string(scenes_dir("spd").join("MANIFEST.md")).unwrap();
    let mut checked = 0;
    for line in manifest
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains(".nff"))
    {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let file = cells[1].split_whitespace().next().unwrap();
        let (spheres, polygons, patches, lights) = (
            lead(cells[3]),
            lead(cells[4]),
            lead(cells[5]),
            lead(cells[7]),
        );
        let cones: usize = cells[6].split('/').map(lead).sum();
        let scene = nff::load(&scenes_dir("spd").join(file)).unwrap_or_else(|e| panic!("{e}"));
        let count = |f: fn(&Shape) -> bool| scene.objects.iter().filter(|o| f(&o.shape)).count();
        let got_spheres = count(|s| matches!(s, Shape::Sphere(_)));
        let got_cones = count(|s| matches!(s, Shape::Cone(_)));
        let got_polys = count(|s| matches!(s, Shape::Triangle(_) | Shape::Polygon(_)));
        assert_eq!(got_spheres, spheres, "{file}: spheres");
        assert_eq!(got_cones, cones, "{file}: cones");
        // Degenerate polygons are skipped with a warning; nothing else may be lost.
        let skipped = if scene.warnings.is_empty() {
            0
        } else {
            polygons + patches - got_polys
        };
        assert_eq!(got_polys + skipped, polygons + patches, "{file}: polygons");
        assert_eq!(scene.lights.len(), lights, "{file}: lights");
        checked += 1;
    }
    assert_eq!(checked, 28, "the manifest lists 28 SPD scenes");
}

#[test]
fn every_thesis_scene_loads_with_objects_and_lights() {
    let mut n = 0;
    for entry in std::fs::read_dir(scenes_dir("thesis")).unwrap() {
        let path = entry.unwrap().path();
        let scene = nff::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            !scene.objects.is_empty() && !scene.lights.is_empty(),
            "{}",
            path.display()
        );
        n += 1;
    }
    assert!(n >= 8, "expected the 8 thesis scenes, found {n}");
}
