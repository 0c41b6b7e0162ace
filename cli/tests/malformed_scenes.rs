//! Malformed scene files: `octofarm render` reports file, line, column and
//! what was expected, exits with code 1, and never panics.

use std::path::PathBuf;
use std::process::Command;

const VIEW: &str = "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution 16 16\n";

/// A case: name, file text, expected line:column (None = no position),
/// expected message part.
type Case = (&'static str, String, Option<(u32, u32)>, &'static str);

fn cases() -> Vec<Case> {
    let v = |rest: &str| format!("{VIEW}{rest}");
    vec![
        (
            "unknown keyword",
            v("l 1 1 1\nq 1 2 3\n"),
            Some((9, 1)),
            "unknown keyword `q`",
        ),
        (
            "stray number",
            v("s 0 0 0 1 7\n"),
            Some((8, 11)),
            "unexpected number `7`",
        ),
        (
            "non-numeric field",
            v("s 0 0 x 1\n"),
            Some((8, 7)),
            "expected a number for sphere centre z, found `x`",
        ),
        (
            "NaN",
            v("s 0 0 nan 1\n"),
            Some((8, 7)),
            "expected a finite number",
        ),
        (
            "infinity",
            v("l inf 0 0\n"),
            Some((8, 3)),
            "expected a finite number for light position x",
        ),
        (
            "polygon with 2 vertices",
            v("p 2\n0 0 0\n1 0 0\n"),
            Some((8, 3)),
            "at least 3 vertices, found 2",
        ),
        (
            "fractional vertex count",
            v("p 3.5\n"),
            Some((8, 3)),
            "expected a whole number for vertex count",
        ),
        (
            "huge vertex count",
            v("p 99999999\n"),
            Some((8, 3)),
            "over the limit of 1000000",
        ),
        (
            "truncated polygon",
            v("p 3\n0 0 0\n1 0"),
            Some((10, 4)),
            "unexpected end of file: expected vertex 2 z",
        ),
        (
            "truncated sphere",
            v("s 0 0 0"),
            Some((8, 8)),
            "expected sphere radius for `s` started at line 8, column 1",
        ),
        (
            "truncated material",
            v("f 1 0 0 1 0"),
            Some((8, 12)),
            "expected Shine",
        ),
        (
            "missing view",
            "l 1 1 1\ns 0 0 0 1\n".into(),
            None,
            "no `v` view",
        ),
        (
            "view without at",
            "v\nfrom 0 0 5\nup 0 1 0\nangle 45\nresolution 8 8\n".into(),
            Some((1, 1)),
            "missing `at`",
        ),
        (
            "resolution 0",
            "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\nresolution 0 16\n".into(),
            Some((6, 12)),
            "at least 1 pixel",
        ),
        (
            "absurd resolution",
            "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\nresolution 16 100000\n".into(),
            Some((6, 15)),
            "over the limit of 32768",
        ),
        (
            "zero angle",
            "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 0\nresolution 8 8\n".into(),
            Some((5, 1)),
            "between 0 and 180",
        ),
        (
            "from equals at",
            "v\nfrom 1 1 1\nat 1 1 1\nup 0 1 0\nangle 45\nresolution 8 8\n".into(),
            Some((1, 1)),
            "`from` equal to `at`",
        ),
        (
            "up along view",
            "v\nfrom 0 0 5\nat 0 0 0\nup 0 0 1\nangle 45\nresolution 8 8\n".into(),
            Some((1, 1)),
            "`up` parallel",
        ),
        ("second view", v(VIEW), Some((8, 1)), "a second `v` view"),
        (
            "glass without ior",
            v("f 1 1 1 0 0 1 0.5 0\n"),
            Some((8, 1)),
            "needs an index of refraction",
        ),
    ]
}

fn octofarm() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_octofarm"))
}

#[test]
fn malformed_scenes_name_line_column_and_exit_1() {
    let dir = std::env::temp_dir().join(format!("octofarm-malformed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = cases();
    assert!(cases.len() >= 15);
    for (name, text, at, message) in cases {
        let file = dir.join("bad.nff");
        std::fs::write(&file, &text).unwrap();
        let out = Command::new(octofarm())
            .args(["render", "--local", "-q", "--size", "4x4", "-o"])
            .arg(dir.join("out.png"))
            .arg(&file)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{name}: exit code; stderr: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{name}: panicked: {stderr}");
        let prefix = match at {
            Some((l, c)) => format!("error: {}:{l}:{c}: ", file.display()),
            None => format!("error: {}: ", file.display()),
        };
        assert!(
            stderr.starts_with(&prefix),
            "{name}: expected `{prefix}...`, got: {stderr}"
        );
        assert!(
            stderr.contains(message),
            "{name}: expected `{message}` in: {stderr}"
        );
        assert!(
            !dir.join("out.png").exists(),
            "{name}: an image was written"
        );
    }
}

#[test]
fn invalid_utf8_and_missing_files_are_errors_not_panics() {
    let dir = std::env::temp_dir().join(format!("octofarm-malformed-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("binary.nff");
    std::fs::write(&file, b"v\nfrom \xff\xfe 0 0\n").unwrap();
    for (path, message) in [
        (file.clone(), ":2:6: invalid UTF-8"),
        (dir.join("absent.nff"), "No such file"),
    ] {
        let out = Command::new(octofarm())
            .args(["render", "--local", "-q", "-o"])
            .arg(dir.join("never-written.png"))
            .arg(&path)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(
            stderr.contains(message),
            "expected `{message}` in: {stderr}"
        );
    }
}

#[test]
fn degenerate_geometry_is_skipped_with_one_warning_line() {
    let dir = std::env::temp_dir().join(format!("octofarm-degenerate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("degenerate.nff");
    let text = format!(
        "{VIEW}l 5 5 5\nf 1 1 1 1 0 1 0 1\ns 0 0 0 0\np 3 0 0 0 1 0 0 2 0 0\np 4 0 0 0 1 1 1 2 2 2 3 3 3\ns 0 0 0 1\n"
    );
    std::fs::write(&file, text).unwrap();
    let png = dir.join("d.png");
    let out = Command::new(octofarm())
        .args(["render", "--local", "-q", "-o"])
        .arg(&png)
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("warning:"))
        .collect();
    assert_eq!(warnings.len(), 2, "one line per kind: {stderr}");
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("skipped 2 degenerate polygons")),
        "{stderr}"
    );
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("skipped 1 degenerate spheres")),
        "{stderr}"
    );
    assert!(png.exists());
}
