//! `octofarm render --local --max-memory`: a scene whose accelerators may need
//! more than the budget is refused before anything is built, with exit code 1,
//! a message naming both figures, and no image written; a budget it fits in
//! renders.

use std::path::PathBuf;
use std::process::Command;

fn scene(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes")
        .join(rel)
}

#[test]
fn a_big_scene_over_the_budget_exits_1_with_the_figures_and_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("octofarm-maxmem-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out_png = dir.join("teapot.png");
    let _ = std::fs::remove_file(&out_png);
    let out = Command::new(env!("CARGO_BIN_EXE_octofarm"))
        .args(["render", "--local", "--quiet", "--max-memory", "1M", "-o"])
        .arg(&out_png)
        .arg(scene("spd/teapot-12.nff"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("need up to"), "{stderr}");
    assert!(stderr.contains("over --max-memory 1.0 MB"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        !out_png.exists(),
        "a refused render wrote {}",
        out_png.display()
    );
}

#[test]
fn a_scene_within_the_budget_renders() {
    let dir = std::env::temp_dir().join(format!("octofarm-maxmem-ok-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out_png = dir.join("balls.png");
    let out = Command::new(env!("CARGO_BIN_EXE_octofarm"))
        .args(["render", "--local", "--quiet", "--max-memory", "1G", "-o"])
        .arg(&out_png)
        .arg(scene("spd/balls-2.nff"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out_png.exists());
}
