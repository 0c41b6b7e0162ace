//! `octofarm bench`: the primary-ray benchmark, one JSON object per run
//! (comparable with `../shared/tools/embree-bench`). Owns its flags; must not shade.

use crate::commands::render::{load_scene, pool};
use octofarm_shared::accel::{OctreeParams, octree::params};
use octofarm_shared::{AccelKind, RenderSettings, Renderer, Result, bench};
use std::path::PathBuf;

/// Arguments of `octofarm bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// The NFF scene file.
    pub scene: PathBuf,
    /// Acceleration structure to measure.
    #[arg(long, default_value_t = AccelKind::Auto, value_name = "A")]
    pub accel: AccelKind,
    /// Threads casting rays.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub threads: usize,
    /// Repetitions; best and median are reported.
    #[arg(long, default_value_t = 5, value_name = "N")]
    pub repeat: usize,
    /// Image size as WIDTHxHEIGHT (default: the scene's `resolution`).
    #[arg(long, value_name = "WxH", value_parser = crate::render_opts::parse_size)]
    pub size: Option<(u32, u32)>,
    /// Octree: a voxel listing more objects than N splits (the thesis used 8).
    #[arg(long, default_value_t = params::DEFAULT_MAX_OBJECTS, value_name = "N")]
    pub max_objects: usize,
    /// Octree: deepest level a voxel may split to (root = 0).
    #[arg(long, default_value_t = params::DEFAULT_MAX_DEPTH, value_name = "N")]
    pub max_tree_depth: u32,
    /// With --walk (or where there is no item buffer): cast every ray alone,
    /// as renders walk them, instead of 2x2 packets (the hits are the same;
    /// compares the packet walk with the single-ray walk).
    #[arg(long)]
    pub single: bool,
    /// Walk every ray, also those through pixels outside the outline of
    /// the scene's bounds, which otherwise miss it without a walk (the hits
    /// are the same; measures what the outline saves).
    #[arg(long)]
    pub walk_all: bool,
    /// Walk the octree for every ray the outline keeps, instead of testing
    /// only the objects its pixel lists in the item buffer, nearest first
    /// (the hits are the same; measures what the item buffer saves, and
    /// the octree walk itself).
    #[arg(long)]
    pub walk: bool,
    /// Print one JSON object (else a readable line).
    #[arg(long)]
    pub json: bool,
}

/// Run the benchmark and print its result.
pub fn run(args: &BenchArgs) -> Result<()> {
    let scene = load_scene(&args.scene)?;
    let settings = RenderSettings {
        width: args.size.map(|s| s.0),
        height: args.size.map(|s| s.1),
        accel: args.accel,
        threads: args.threads,
        octree: OctreeParams {
            max_objects: args.max_objects,
            max_depth: args.max_tree_depth,
            ..OctreeParams::default()
        },
        ..RenderSettings::default()
    };
    let pool = pool(Some(args.threads));
    let r = pool.install(|| Renderer::new(scene, &settings))?;
    let res = pool.install(|| {
        bench::bench_primary(
            &r,
            args.repeat,
            bench::BenchMode {
                single: args.single,
                walk_all: args.walk_all,
                walk: args.walk,
            },
        )
    });
    if args.json {
        println!("{}", serde_json::to_string(&res).expect("json"));
    } else {
        println!(
            "{}: {} {}x{} {} thread(s): {:.3} Mrays/s (best {:.4} s, median {:.4} s), {} hits, checksum {:.4}, build {:.3} s",
            res.scene,
            res.accel,
            res.width,
            res.height,
            res.threads,
            res.mrays_per_s,
            res.best_s,
            res.median_s,
            res.hits,
            res.checksum,
            res.build_s
        );
    }
    Ok(())
}
