//! What `octofarm render --local` and `octofarm bench` write: the bench JSON
//! against an independent brute-force reference (Embree's harness and a
//! Python ray caster agree on 1456 hits, checksum 7481.4466 for the test
//! scene), the depth PFM, the stats JSON, and the PNG itself.

use std::path::PathBuf;
use std::process::Command;

fn octofarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_octofarm"))
}

fn scene(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes")
        .join(rel)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("octofarm-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// `octofarm bench --json ARGS SCENE`, which must succeed, as JSON.
fn bench_json(args: &[&str], scene_file: &str) -> serde_json::Value {
    let out = octofarm()
        .args(["bench", "--json"])
        .args(args)
        .arg(scene(scene_file))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn bench_json_matches_the_reference_hits_and_checksum_for_every_accelerator() {
    let accels = String::from_utf8(
        octofarm()
            .args(["render", "--help"])
            .output()
            .unwrap()
            .stdout,
    )
    .unwrap();
    for accel in ["brute", "auto", "glassner", "threaded"] {
        if !accels.contains(accel) {
            continue; // an accelerator this build does not offer
        }
        let v = bench_json(
            &["--repeat", "2", "--accel", accel],
            "test/test-2spheres-quad.nff",
        );
        for key in [
            "scene",
            "accel",
            "width",
            "height",
            "rays",
            "hits",
            "checksum",
            "best_s",
            "median_s",
            "mrays_per_s",
        ] {
            assert!(v.get(key).is_some(), "{accel}: missing `{key}` in {v}");
        }
        assert_eq!(
            (
                v["width"].as_u64(),
                v["height"].as_u64(),
                v["rays"].as_u64()
            ),
            (Some(64), Some(48), Some(3072))
        );
        assert_eq!(v["hits"].as_u64(), Some(1456), "{accel}");
        let checksum = v["checksum"].as_f64().unwrap();
        assert!(
            (checksum - 7481.4466).abs() < 1e-3,
            "{accel}: checksum {checksum}"
        );
        assert!(v["best_s"].as_f64().unwrap() <= v["median_s"].as_f64().unwrap());
    }
}

/// `bench --single` casts every ray alone (the renderer's walk) instead of
/// 2x2 packets: the same hits and hit distances, bit for bit, on two scenes
/// whose packets' rays part early (a fractal of triangles, a sphere
/// cluster).
#[test]
fn bench_single_rays_find_exactly_the_packet_hits() {
    for scene_file in ["spd/tetra-3.nff", "spd/balls-2.nff"] {
        let args = [
            "--repeat", "1", "--accel", "threaded", "--size", "96x80", "--walk",
        ];
        let packets = bench_json(&args, scene_file);
        let single = bench_json(&[&args[..], &["--single"]].concat(), scene_file);
        assert_eq!(packets["single"], false);
        assert_eq!(single["single"], true);
        assert!(
            packets["hits"].as_u64().unwrap() > 0,
            "{scene_file}: no hits"
        );
        assert_eq!(single["hits"], packets["hits"], "{scene_file}");
        assert_eq!(single["checksum"], packets["checksum"], "{scene_file}");
    }
}

/// `bench --walk-all` walks every ray, also those the outline of the
/// scene's bounds leaves out or starts later: the same hits and hit
/// distances, bit for bit, and it left out none, where `--walk` (the
/// octree walk with the outline) left many out (a fractal with most rays
/// beside it, a floor kept apart from the tree beside a sphere cluster, a
/// teapot on a floor).
#[test]
fn bench_walk_all_finds_exactly_the_outlined_hits() {
    for scene_file in ["spd/tetra-3.nff", "spd/balls-2.nff", "spd/teapot-6.nff"] {
        let args = [
            "--repeat", "1", "--accel", "threaded", "--size", "96x80", "--walk",
        ];
        let outlined = bench_json(&args, scene_file);
        let all = bench_json(&[&args[..], &["--walk-all"]].concat(), scene_file);
        assert_eq!(
            (outlined["walk_all"].as_bool(), all["walk_all"].as_bool()),
            (Some(false), Some(true))
        );
        let left_out =
            |v: &serde_json::Value| v["counters"]["rays_outside_outline"].as_u64().unwrap();
        assert!(
            left_out(&outlined) > 96 * 80 / 10,
            "{scene_file}: {}",
            left_out(&outlined)
        );
        assert_eq!(left_out(&all), 0, "{scene_file}");
        assert!(
            outlined["hits"].as_u64().unwrap() > 0,
            "{scene_file}: no hits"
        );
        assert_eq!(all["hits"], outlined["hits"], "{scene_file}");
        assert_eq!(all["checksum"], outlined["checksum"], "{scene_file}");
    }
}

/// By default the benchmark's eye rays test only what their pixel lists in
/// the item buffer, with no walk; `bench --walk` walks the octree instead.
/// Both find the same hits, bit for bit, on the same three scenes.
#[test]
fn bench_walk_finds_exactly_the_item_buffer_hits() {
    for scene_file in ["spd/tetra-3.nff", "spd/balls-2.nff", "spd/teapot-6.nff"] {
        let args = ["--repeat", "1", "--accel", "threaded", "--size", "96x80"];
        let listed = bench_json(&args, scene_file);
        let walked = bench_json(&[&args[..], &["--walk"]].concat(), scene_file);
        assert_eq!(
            (listed["walked"].as_bool(), walked["walked"].as_bool()),
            (Some(false), Some(true))
        );
        let count = |v: &serde_json::Value, k: &str| v["counters"][k].as_u64().unwrap();
        assert_eq!(count(&listed, "rays_listed"), 96 * 80, "{scene_file}");
        assert_eq!(count(&listed, "voxel_visits"), 0, "{scene_file}");
        assert_eq!(count(&walked, "rays_listed"), 0, "{scene_file}");
        assert!(count(&walked, "voxel_visits") > 0, "{scene_file}");
        assert!(
            listed["hits"].as_u64().unwrap() > 0,
            "{scene_file}: no hits"
        );
        assert_eq!(walked["hits"], listed["hits"], "{scene_file}");
        assert_eq!(walked["checksum"], listed["checksum"], "{scene_file}");
    }
}

/// `bench --max-objects/--max-tree-depth` build a different octree (other
/// walk counters) that finds exactly the same hits; bad values are refused.
#[test]
fn bench_octree_flags_change_the_tree_not_the_hits() {
    let bench = |extra: &[&str]| {
        let args = [
            &[
                "--repeat", "1", "--accel", "threaded", "--size", "64x64", "--walk",
            ],
            extra,
        ]
        .concat();
        bench_json(&args, "spd/balls-2.nff")
    };
    let default = bench(&[]);
    let fine = bench(&["--max-objects", "1", "--max-tree-depth", "12"]);
    let coarse = bench(&["--max-objects", "64", "--max-tree-depth", "3"]);
    for other in [&fine, &coarse] {
        assert_eq!(other["hits"], default["hits"]);
        // The same hit distances, bit for bit (JSON keeps every f64 digit).
        assert_eq!(other["checksum"], default["checksum"]);
        assert_ne!(
            other["counters"]["voxel_visits"], default["counters"]["voxel_visits"],
            "the flags did not change the tree"
        );
    }
    assert!(
        fine["counters"]["tests_sphere"].as_u64() < coarse["counters"]["tests_sphere"].as_u64(),
        "finer voxels should test fewer spheres: {} vs {}",
        fine["counters"]["tests_sphere"],
        coarse["counters"]["tests_sphere"]
    );
    let out = octofarm()
        .args(["bench", "--max-objects", "0"])
        .arg(scene("spd/balls-2.nff"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("max objects"), "{err}");
}

#[test]
fn depth_pfm_holds_primary_hit_distances_bottom_row_first() {
    let (png, depth, stats) = (tmp("d.png"), tmp("d.pfm"), tmp("d.json"));
    let out = octofarm()
        .args(["render", "--local", "-q", "-o"])
        .arg(&png)
        .arg("--depth-out")
        .arg(&depth)
        .arg("--stats-json")
        .arg(&stats)
        .arg(scene("test/test-2spheres-quad.nff"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&depth).unwrap();
    let header = b"Pf\n64 48\n-1.0\n";
    assert_eq!(&bytes[..header.len()], header);
    let vals: Vec<f32> = bytes[header.len()..]
        .chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(vals.len(), 64 * 48);
    let hits = vals.iter().filter(|&&v| v > 0.0).count();
    assert_eq!(hits, 1456);
    let sum: f64 = vals.iter().map(|&v| v as f64).sum();
    assert!((sum - 7481.4466).abs() < 0.01, "depth sum {sum}");
    // Rows run bottom to top: the file's first row is the image's bottom
    // row; the floor fills the image's lower rows (the bottom 3 rows fall in
    // front of the quad's near edge), the top rows see only background.
    assert!(vals[..3 * 64].iter().all(|&v| v == 0.0));
    assert!(vals[3 * 64..20 * 64].iter().all(|&v| v > 0.0));
    assert!(vals[vals.len() - 64..].iter().all(|&v| v == 0.0));

    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(s["counters"]["rays_primary"].as_u64(), Some(3072));
    assert_eq!(s["width"].as_u64(), Some(64));
    assert!(s["counters"]["rays_shadow"].as_u64().unwrap() > 0);
    assert!(s["object_tests"].as_u64().unwrap() >= 3072);

    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (64, 48));
    // The top-left corner sees the background `b 0.1 0.1 0.1` -> 26.
    assert_eq!(img.get_pixel(0, 0).0, [26, 26, 26]);
}

#[test]
fn size_flag_overrides_the_scene_resolution() {
    let png = tmp("s.png");
    let out = octofarm()
        .args(["render", "--local", "-q", "--size", "20x10", "-o"])
        .arg(&png)
        .arg(scene("thesis/image1.nff"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(image::open(&png).unwrap().to_rgb8().dimensions(), (20, 10));
    let bad = octofarm()
        .args(["render", "--local", "--size", "0x10", "-o"])
        .arg(&png)
        .arg(scene("thesis/image1.nff"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("outside 1..=32768"));
}

/// `render --local` of `scene_file` at 64x64 with `extra` flags: the PNG's
/// bytes and the stats JSON's counters.
fn render_png_and_counters(
    scene_file: &str,
    extra: &[&str],
    tag: &str,
) -> (Vec<u8>, serde_json::Value) {
    let (png, json) = (tmp(&format!("{tag}.png")), tmp(&format!("{tag}.json")));
    let out = octofarm()
        .args([
            "render",
            "--local",
            "-q",
            "--threads",
            "1",
            "--size",
            "64x64",
        ])
        .args(extra)
        .arg(scene(scene_file))
        .arg("-o")
        .arg(&png)
        .arg("--stats-json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stats: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    (std::fs::read(&png).unwrap(), stats["counters"].clone())
}

// Proves: `render --walk` (eye and shadow rays walk the octree instead of
// using the item and light buffers) gives the same image, and really walks:
// no ray uses either buffer, while without the flag both are used.
#[test]
fn render_walk_gives_the_same_image_without_the_buffers() {
    let (png, buffered) = render_png_and_counters("spd/balls-3.nff", &[], "buffered");
    let (walked_png, walked) = render_png_and_counters("spd/balls-3.nff", &["--walk"], "walked");
    assert_eq!(png, walked_png, "--walk changed the image");
    assert!(buffered["rays_listed"].as_u64().unwrap() > 0);
    assert!(buffered["shadow_rays_listed"].as_u64().unwrap() > 0);
    assert_eq!(walked["rays_listed"].as_u64(), Some(0));
    assert_eq!(walked["shadow_rays_listed"].as_u64(), Some(0));
    assert!(
        walked["voxel_visits"].as_u64().unwrap() > buffered["voxel_visits"].as_u64().unwrap(),
        "--walk visited no more voxels"
    );
}
