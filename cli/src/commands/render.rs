//! `octofarm render --local`: load a scene, render it in this process with
//! rayon, write PNG / PFM / depth, print stats. Owns the local path only;
//! must not talk to a master (see `commands::farm`).

use crate::error::CliError;
use crate::image_format::ImageFormat;
use crate::render_opts::RenderOpts;
use crate::stats::RenderReport;
use indicatif::{ProgressBar, ProgressStyle};
use octofarm_shared::{Renderer, Result, image_out, nff};
use octofarm_worker::memory::format_bytes;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `octofarm render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// The NFF scene file to render.
    pub scene: PathBuf,
    /// Where to write the image; its extension picks the format: .png (8-bit, clamped) or,
    /// with --local, .pfm (the linear floats). Any other extension is refused.
    #[arg(short, long, value_name = "OUT.png")]
    pub out: PathBuf,
    /// Render in this process, without a master or workers (default: start a
    /// master and local workers talking gRPC on loopback, as a farm would).
    #[arg(long)]
    pub local: bool,
    /// Render threads for --local (default: every core). Never changes a pixel.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Local workers to start for a farm render (default: one per core).
    #[arg(long, value_name = "N", conflicts_with = "local")]
    pub workers: Option<usize>,
    /// Scanlines per task for a farm render (default 1, the thesis'; 32 = one tile row,
    /// which removes most of the per-task overhead on one machine: docs/scaling.md).
    #[arg(long, value_name = "N", conflicts_with = "local", value_parser = clap::value_parser!(u32).range(1..))]
    pub rows_per_task: Option<u32>,
    /// Most rows a farm worker leases and renders together as one run of consecutive tasks
    /// (tasks stay one scanline each, leased and requeued on their own; fewer when rows are
    /// slow, so that a run renders in about 20 ms, and near the end of a job); 1 = one task
    /// a round trip, as the thesis.
    #[arg(long, value_name = "N", conflicts_with = "local", default_value_t = octofarm_worker::DEFAULT_RUN_ROWS, value_parser = clap::value_parser!(u32).range(1..))]
    pub run_rows: u32,
    /// Refuse a scene whose accelerators may take more than this to build (e.g. 512M, 2G,
    /// 1GiB), with both figures, instead of building it; a farm render gives its workers the
    /// same budget. Default: half of the machine's memory, or of the cgroup's limit when one
    /// is set.
    #[arg(long, env = "OCTOFARM_MAX_MEMORY", value_name = "BYTES", value_parser = octofarm_worker::memory::parse_bytes, default_value_t = octofarm_worker::memory::default_max_memory())]
    pub max_memory: u64,
    /// The render settings.
    #[command(flatten)]
    pub opts: RenderOpts,
    /// Also write the linear float image as PFM.
    #[arg(long, value_name = "FILE.pfm")]
    pub pfm_out: Option<PathBuf>,
    /// Write the primary-hit distance per pixel (greyscale PFM, 0 = miss).
    #[arg(long, value_name = "FILE.pfm")]
    pub depth_out: Option<PathBuf>,
    /// Print counters and timings in the thesis' terms.
    #[arg(long)]
    pub stats: bool,
    /// Write counters and timings as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub stats_json: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Measurement: eye and shadow rays walk the octree instead of using the
    /// item and light buffers (the same image; shows what the buffers save and
    /// times the walk itself, as `bench --walk` does for primary rays).
    #[arg(long, requires = "local")]
    pub walk: bool,
}

/// Load a scene file, printing its warnings to stderr.
pub fn load_scene(path: &Path) -> Result<octofarm_shared::Scene> {
    let scene = nff::load(path)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    Ok(scene)
}

/// A rayon pool of `threads` threads (0 or None = every core).
pub fn pool(threads: Option<usize>) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .expect("thread pool")
}

/// Render in-process and write the outputs.
pub fn run(args: &RenderArgs) -> std::result::Result<(), CliError> {
    let format = ImageFormat::from_path(&args.out)?;
    let started = Instant::now();
    let scene = load_scene(&args.scene)?;
    let parse = started.elapsed();
    let mut settings = args.opts.to_settings();
    settings.threads = args.threads.unwrap_or(0);
    let pool = pool(args.threads);
    let mut renderer = pool
        .install(|| Renderer::new_within(scene, &settings, args.max_memory))
        .map_err(|e| match e {
            octofarm_shared::Error::Memory {
                objects,
                needed,
                budget,
            } => CliError::Usage(format!(
                "the scene's accelerators ({objects} objects) need up to {}, over --max-memory {}",
                format_bytes(needed),
                format_bytes(budget)
            )),
            e => e.into(),
        })?;
    if args.walk {
        renderer.without_items();
    }
    let (w, h) = (renderer.width(), renderer.height());

    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(h as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} rendering [{bar:40}] {pos}/{len} rows  {elapsed} elapsed, ETA {eta}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    let render_start = Instant::now();
    // Whole tiles' rows at a time: adaptive AA shares lattice points down a tile, and a
    // band cut through tiles would trace some points twice (6.6 % more rays on balls-3).
    let band = octofarm_shared::render::TILE_ROWS;
    let mut pixels = Vec::with_capacity((w * h) as usize);
    let mut counters = octofarm_shared::Counters::default();
    pool.install(|| {
        let mut y = 0;
        while y < h {
            let block = renderer.render_rows(y..(y + band).min(h));
            pixels.extend_from_slice(&block.pixels);
            counters.merge(&block.counters);
            y += band;
            bar.set_position(y.min(h) as u64);
        }
    });
    let render = render_start.elapsed();
    bar.finish_and_clear();

    match format {
        ImageFormat::Png => image_out::write_png(&args.out, w, h, &pixels)?,
        ImageFormat::Pfm => image_out::write_pfm_rgb(&args.out, w, h, &pixels)?,
    }
    if let Some(p) = &args.pfm_out {
        image_out::write_pfm_rgb(p, w, h, &pixels)?;
    }
    if let Some(p) = &args.depth_out {
        let depth = pool.install(|| renderer.depth_rows(0..h));
        image_out::write_pfm_depth(p, w, h, &depth)?;
    }
    let report = RenderReport {
        scene: &renderer.scene().name,
        accel: renderer.accel().name(),
        size: (w, h),
        threads: pool.current_num_threads(),
        parse,
        build: renderer.build_time(),
        render,
        counters: &counters,
        build_stats: renderer.build_stats(),
        left_out: renderer.left_out(),
    };
    if args.stats {
        eprint!("{}", report.table());
    }
    if let Some(p) = &args.stats_json {
        let text = serde_json::to_string_pretty(&report.json()).expect("json");
        image_out::write_atomic(p, text.as_bytes())?;
    }
    if !args.quiet {
        eprintln!(
            "wrote {} ({w}x{h}) in {:.2} s",
            args.out.display(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// `octofarm render` without `--local`: a master and local workers over
/// real gRPC on loopback (the one-command farm).
pub fn run_on_farm(a: &RenderArgs) -> std::result::Result<(), CliError> {
    for (set, flag) in [
        (a.threads.is_some(), "--threads"),
        (a.pfm_out.is_some(), "--pfm-out"),
        (a.depth_out.is_some(), "--depth-out"),
        (a.stats_json.is_some(), "--stats-json"),
    ] {
        if set {
            return Err(CliError::Usage(format!(
                "{flag} needs --local (a farm render takes --workers N; its summary has the counters)"
            )));
        }
    }
    ImageFormat::require_png(&a.out, "a farm render")?;
    let settings = a.opts.to_settings();
    settings.validate()?;
    let farm = crate::local_farm::LocalFarm {
        workers: a.workers.unwrap_or(0),
        threads_per_worker: 1,
        rows_per_task: a.rows_per_task.unwrap_or(0),
        run_rows: a.run_rows,
        max_memory: a.max_memory,
    };
    crate::commands::farm::render_on_local_farm(&a.scene, &settings, farm, &a.out, a.quiet)?;
    Ok(())
}
