//! `octofarm report SCENE.nff`: error against run time. Renders a reference
//! and a sweep of settings (library: `octofarm_shared::report`), shows a
//! progress bar, and writes `report.csv`, `report.md` and the log-log plot
//! `error-vs-time.png` (Pareto front marked) into `--out`. Owns flags, the
//! files and the plot; must not render or measure (the library does).
//!
//! The plot is drawn with plotters' bitmap backend; its text uses DejaVu Sans
//! shipped in `master/assets/` (through plotters' `ab_glyph` feature), so it
//! needs no system fonts.

use crate::cmd_local::load_scene;
use crate::render_opts::RenderOpts;
use indicatif::{ProgressBar, ProgressStyle};
use octofarm_shared::report::{self, Group, Report, Row};
use octofarm_shared::{Error, Result, image_out};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `octofarm report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// The NFF scene file to measure.
    pub scene: PathBuf,
    /// Directory for report.csv, report.md and error-vs-time.png
    /// (default: report-<scene name>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// The base settings every case starts from (its --size defaults to 256x256).
    #[command(flatten)]
    pub opts: RenderOpts,
    /// Render threads for every timing (fixed so times compare).
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub threads: usize,
    /// Stratified samples per pixel of the reference render.
    #[arg(long, default_value_t = 64, value_name = "N")]
    pub reference_spp: u32,
    /// Render the cases in N rounds, every case once a round, and keep each case's fastest time (a slow spell of the machine then falls on every case alike; pixels never change).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub repeat: u32,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Run the sweep and write the report files.
pub fn run(args: &ReportArgs) -> Result<()> {
    let scene = load_scene(&args.scene)?;
    let mut base = args.opts.to_settings();
    if args.opts.size.is_none() {
        (base.width, base.height) = (Some(256), Some(256));
    }
    base.threads = args.threads;
    let reference = report::reference_settings(&base, args.reference_spp);
    reference.validate()?;
    let cases = report::standard_cases(&base);
    let stem = args
        .scene
        .file_stem()
        .map_or("scene".into(), |s| s.to_string_lossy().into_owned());
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("report-{stem}")));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;

    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(report::progress_steps(&cases, args.repeat))
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} report [{bar:30}] {pos}/{len} {msg}  {elapsed}")
            .expect("template")
            .progress_chars("=> "),
    );
    let mut started = false;
    let result = report::run(
        &scene,
        &reference,
        &cases,
        args.threads,
        args.repeat,
        |label| {
            if started {
                bar.inc(1);
            }
            started = true;
            bar.set_message(label.to_string());
        },
    )?;
    bar.finish_and_clear();

    let md = markdown(&stem, &result);
    image_out::write_atomic(
        &dir.join("report.csv"),
        report::to_csv(&result.rows).as_bytes(),
    )?;
    image_out::write_atomic(&dir.join("report.md"), md.as_bytes())?;
    let png = dir.join("error-vs-time.png");
    plot(&png, &stem, &result).map_err(|m| Error::io(&png, std::io::Error::other(m)))?;
    print!("{md}");
    if !args.quiet {
        eprintln!(
            "wrote {}/report.csv, report.md, error-vs-time.png",
            dir.display()
        );
    }
    Ok(())
}

/// The Markdown report: what was measured, then the table.
fn markdown(stem: &str, r: &Report) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "### {stem}\n");
    let _ = writeln!(
        out,
        "{}x{}, {} threads. Reference: {} ({:.2} s). Errors on the linear image clamped to [0, 1]; \
         `aa` rows against the reference, `tree` rows against the 1-spp full-tree render (`cutoff 0`). \
         `*` = on the Pareto front of its group.\n",
        r.size.0,
        r.size.1,
        r.threads,
        report::describe(&r.reference),
        r.reference_seconds
    );
    out.push_str(&report::to_markdown(&r.rows));
    out
}

/// Smallest RMSE drawn: an exact match (RMSE 0) is drawn here on the log axis.
const RMSE_FLOOR: f64 = 1e-5;

/// Draw error against time, one panel per group, log-log, Pareto front joined.
fn plot(path: &std::path::Path, stem: &str, r: &Report) -> std::result::Result<(), String> {
    static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
    // Registering twice just replaces the entry.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    let (w, h) = (1400u32, 620u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let root = root
            .titled(
                &format!("{stem}: RMSE against render time (log-log)"),
                ("sans-serif", 26),
            )
            .map_err(plot_err)?;
        let panels = root.split_evenly((1, 2));
        for (area, group) in panels.iter().zip([Group::Antialiasing, Group::RayTree]) {
            // The oracle rows (a bound, not a setting) join the tree panel.
            let rows: Vec<&Row> = r
                .rows
                .iter()
                .filter(|x| x.group == group || (group, x.group) == (Group::RayTree, Group::Oracle))
                .collect();
            panel(area, group, &rows)?;
        }
        root.present().map_err(plot_err)?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).expect("buffer size");
    img.save(path).map_err(|e| e.to_string())?;
    Ok(())
}

/// One panel of the plot.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    group: Group,
    rows: &[&Row],
) -> std::result::Result<(), String> {
    let t = |r: &Row| r.seconds.max(1e-4);
    let e = |r: &Row| r.error.rmse.max(RMSE_FLOOR);
    let (tmin, tmax) = rows
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(t(r)), b.max(t(r))));
    let (emin, emax) = rows
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(e(r)), b.max(e(r))));
    let caption = match group {
        Group::Antialiasing => "antialiasing, against the reference",
        Group::RayTree | Group::Oracle => {
            "ray tree (cutoff, max depth, oracle), against 1 spp full tree"
        }
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(
            (tmin / 1.5..tmax * 1.5).log_scale(),
            (emin / 2.0..emax * 2.0).log_scale(),
        )
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("render time (s)")
        .x_label_formatter(&|v| format!("{v:.2}"))
        .y_desc(format!("RMSE (exact match drawn at {RMSE_FLOOR:.0e})"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(plot_err)?;
    // 1. The Pareto front, fastest first.
    let mut front: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.pareto)
        .map(|r| (t(r), e(r)))
        .collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    chart
        .draw_series(LineSeries::new(front, RED.stroke_width(2)))
        .map_err(plot_err)?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED.stroke_width(2)));
    // 2. Every case: filled on the front, hollow off it, with its name.
    for r in rows {
        let colour = if r.group == Group::Oracle {
            GREEN
        } else if r.name.starts_with("adaptive") || r.name.starts_with("max-depth") {
            BLUE
        } else {
            BLACK
        };
        let style = if r.pareto {
            colour.filled()
        } else {
            colour.stroke_width(2)
        };
        chart
            .draw_series(std::iter::once(Circle::new((t(r), e(r)), 5, style)))
            .map_err(plot_err)?;
        chart
            .draw_series(std::iter::once(Text::new(
                r.name.clone(),
                (t(r), e(r)),
                ("sans-serif", 13).into_font().color(&colour),
            )))
            .map_err(plot_err)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// A plotting error as a message.
fn plot_err<E: std::fmt::Debug>(e: E) -> String {
    format!("plot: {e:?}")
}
