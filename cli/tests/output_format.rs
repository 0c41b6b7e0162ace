//! `render -o FILE` picks the image format from FILE's extension: `.pfm` writes the linear
//! floats (the same bytes as `--pfm-out`), an unknown or missing extension is refused naming
//! the known ones, and a farm render refuses `.pfm` (it gets the master's PNG) before it
//! renders anything.

use std::path::PathBuf;
use std::process::{Command, Output};

fn octofarm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octofarm"))
        .args(args)
        .output()
        .unwrap()
}

fn scene() -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/test/test-2spheres-quad.nff")
        .display()
        .to_string()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("octofarm-format-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// `-o x.pfm` writes a PFM, byte for byte what `-o x.png --pfm-out y.pfm` writes beside the PNG.
#[test]
fn pfm_extension_writes_the_float_image() {
    let (pfm, png, beside) = (tmp("a.pfm"), tmp("b.png"), tmp("b.pfm"));
    let s = scene();
    let out = octofarm(&["render", "--local", "-q", "-o", pfm.to_str().unwrap(), &s]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = octofarm(&[
        "render",
        "--local",
        "-q",
        "-o",
        png.to_str().unwrap(),
        "--pfm-out",
        beside.to_str().unwrap(),
        &s,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&pfm).unwrap();
    assert!(
        bytes.starts_with(b"PF\n64 48\n-1.0\n"),
        "not an RGB PFM header"
    );
    assert_eq!(bytes, std::fs::read(&beside).unwrap());
    assert!(image::open(&png).is_ok(), "the .png is a PNG");
}

/// An extension the renderer does not write, or none, fails naming the known ones and
/// writes nothing.
#[test]
fn unknown_extension_is_refused() {
    for (name, expect) in [
        ("c.jpg", "unknown image format `.jpg` (known: .png, .pfm)"),
        ("noext", "no file extension"),
    ] {
        let path = tmp(name);
        let out = octofarm(&["render", "--local", "-o", path.to_str().unwrap(), &scene()]);
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expect), "{name}: {err}");
        assert!(!path.exists(), "{name} was written");
    }
}

/// A farm render of `-o x.pfm` is refused, pointing at --local.
#[test]
fn farm_render_refuses_pfm() {
    let path = tmp("d.pfm");
    let out = octofarm(&[
        "render",
        "--workers",
        "1",
        "-o",
        path.to_str().unwrap(),
        &scene(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("render with --local for PFM"), "{err}");
    assert!(!path.exists());
}
