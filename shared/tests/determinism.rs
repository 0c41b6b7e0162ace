//! Rendering is deterministic: the same pixels, bit for bit, for any thread
//! count and any split of the image into row runs (what the farm relies on).

use octofarm_shared::{RenderSettings, Renderer, nff};
use std::path::PathBuf;

fn render(scene: &str, threads: usize, band: u32) -> Vec<[f32; 3]> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes")
        .join(scene);
    let settings = RenderSettings {
        width: Some(48),
        height: Some(40),
        ..RenderSettings::default()
    };
    let r = Renderer::new(nff::load(&path).unwrap(), &settings).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut out = Vec::new();
        let mut y = 0;
        while y < r.height() {
            out.extend(r.render_rows(y..y + band).pixels);
            y += band;
        }
        out
    })
}

#[test]
fn same_bits_for_any_thread_count_and_row_split() {
    for scene in ["thesis/glass.nff", "spd/mount-1.nff", "spd/tree-1.nff"] {
        let reference = render(scene, 1, 40);
        assert_eq!(reference.len(), 48 * 40);
        for (threads, band) in [(2, 1), (3, 7), (4, 40)] {
            let other = render(scene, threads, band);
            let same = reference
                .iter()
                .zip(&other)
                .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
            assert!(
                same,
                "{scene}: {threads} threads, bands of {band} rows differ"
            );
        }
        // Not a blank image: several distinct colours.
        let mut distinct: Vec<[u32; 3]> = reference.iter().map(|p| p.map(f32::to_bits)).collect();
        distinct.sort();
        distinct.dedup();
        assert!(
            distinct.len() > 50,
            "{scene}: only {} colours",
            distinct.len()
        );
    }
}
