//! A farm render with adaptive antialiasing is byte-identical to the local
//! render: the local render shares lattice points down 32-row tiles, the
//! farm's one-row tasks only along their row, and the pixels must not care.

mod common;
use common::*;
use octofarm_shared::AaMode;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn adaptive_farm_render_matches_local_render() {
    // Proves: adaptive AA over two workers (one-row tasks) gives exactly the local PNG.
    let path = scene("spd/balls-2.nff");
    let settings = octofarm_shared::RenderSettings {
        aa: AaMode::Adaptive,
        aa_threshold: 0.02,
        aa_max_depth: 3,
        ..sized(64, 48)
    };
    let expected = local_png(&path, &settings);
    let (done, png) = farm_job(&path, &settings, 2).await;
    let summary = done.summary.clone().unwrap();
    let split = summary
        .counters
        .iter()
        .find(|c| c.name == "aa_squares_split")
        .map_or(0, |c| c.value);
    assert!(split > 0, "adaptive AA split no square");
    assert!(
        png == expected,
        "adaptive farm PNG differs from the local render"
    );
}
