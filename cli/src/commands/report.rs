//! `octofarm report SCENE.nff`: error against run time. Renders a reference
//! and a sweep of settings (library: `octofarm_shared::report`), shows a
//! progress bar, and writes `report.csv`, `report.md` and the log-log plot
//! `error-vs-time.png` (Pareto front marked) into `--out`. Owns flags, the
//! files and the plot; must not render or measure (the library does).
//!
//! The plot is drawn with plotters' bitmap backend; its text uses DejaVu Sans
//! shipped in `cli/assets/` (through plotters' `ab_glyph` feature), so it
//! needs no system fonts.

use crate::commands::render::load_scene;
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
    static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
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
            decades(tmin / 1.5, tmax * 1.5).log_scale(),
            (emin / 2.0..emax * 2.0).log_scale(),
        )
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("render time (s)")
        .x_label_formatter(&|v| tick_label(*v))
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
    // 2. Every case: filled on the front, hollow off it, with its name
    //    placed where it covers no name placed before it.
    let mut placed: Vec<[i32; 4]> = Vec::new();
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
        let at = chart.backend_coord(&(t(r), e(r)));
        let right = chart.plotting_area().get_pixel_range().0.end;
        let offset = label_offset(at, &r.name, right, &mut placed);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((t(r), e(r)))
                    + Text::new(
                        r.name.clone(),
                        offset,
                        ("sans-serif", 13).into_font().color(&colour),
                    ),
            ))
            .map_err(plot_err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// Width and height in pixels a label of `text` takes in the 13-pixel font
/// (an upper bound on DejaVu Sans' advance, 0.6 em a character).
fn label_size(text: &str) -> (i32, i32) {
    (text.chars().count() as i32 * 8, 15)
}

/// Where to draw the label `text` of a point drawn at pixel `at`, as an
/// offset from it: the first of a few spots around the point (right, then
/// below, above, further below and above, then the same on the left) whose
/// box ends left of pixel column `right` (the plot's edge) and overlaps no
/// box in `placed`; when none does, the first spot left of the point, or
/// right of it when that is within `right`. The chosen box is added to
/// `placed`.
fn label_offset(at: (i32, i32), text: &str, right: i32, placed: &mut Vec<[i32; 4]>) -> (i32, i32) {
    let (w, h) = label_size(text);
    let rows = [-7, 7, -21, 21, -35, 35];
    let spots = rows
        .iter()
        .map(|&dy| (8, dy))
        .chain(rows.iter().map(|&dy| (-8 - w, dy)));
    let boxed = |(dx, dy): (i32, i32)| [at.0 + dx, at.1 + dy, at.0 + dx + w, at.1 + dy + h];
    let overlaps =
        |a: &[i32; 4], b: &[i32; 4]| a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3];
    let fallback = if at.0 + 8 + w <= right {
        (8, -7)
    } else {
        (-8 - w, -7)
    };
    let chosen = spots
        .clone()
        .filter(|&o| boxed(o)[2] <= right)
        .find(|&o| placed.iter().all(|p| !overlaps(&boxed(o), p)))
        .unwrap_or(fallback);
    placed.push(boxed(chosen));
    chosen
}

/// `lo..hi` widened down to the power of ten at or below `lo`: plotters'
/// log axis places its ticks from the first power of ten inside the range
/// upwards, so without it the part below that power (or a whole range
/// within one decade, 0.013 to 0.08 s, say) would have no tick.
fn decades(lo: f64, hi: f64) -> std::ops::Range<f64> {
    // A hair under the power, so that rounding in plotters' logarithm keeps it in.
    10f64.powf(lo.log10().floor()) * (1.0 - 1e-9)..hi
}

/// A tick label of a log-scale time axis: the value where its leading digit
/// is 1, 2 or 5 (so labels never run into each other), else nothing.
fn tick_label(v: f64) -> String {
    if !(v.is_finite() && v > 0.0) {
        return String::new();
    }
    let mut exp = v.log10().floor();
    let mut lead = v / 10f64.powf(exp);
    if lead.round() >= 10.0 {
        // log10 rounded down a power of ten (0.1 as 9.999... e-2).
        exp += 1.0;
        lead /= 10.0;
    }
    if [1.0, 2.0, 5.0].contains(&lead.round()) && (lead - lead.round()).abs() < 0.05 {
        let digits = (-exp).max(0.0) as usize;
        format!("{v:.digits$}")
    } else {
        String::new()
    }
}

/// A plotting error as a message.
fn plot_err<E: std::fmt::Debug>(e: E) -> String {
    format!("plot: {e:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_of_points_drawn_at_one_spot_do_not_cover_each_other() {
        // Proves: names of cases that land on the same point (as `adaptive
        // d2 0.1` and `adaptive d3 0.1` do) get boxes apart, and a lone
        // label keeps the first spot, right of its point.
        let mut placed = Vec::new();
        let names = [
            "adaptive d2 0.1",
            "adaptive d3 0.1",
            "spp 4",
            "max-depth 10",
        ];
        let offsets: Vec<(i32, i32)> = names
            .iter()
            .map(|n| label_offset((300, 200), n, 1000, &mut placed))
            .collect();
        assert_eq!(offsets[0], (8, -7));
        for (i, a) in placed.iter().enumerate() {
            for b in &placed[i + 1..] {
                let apart = a[2] <= b[0] || b[2] <= a[0] || a[3] <= b[1] || b[3] <= a[1];
                assert!(apart, "{a:?} {b:?} ({offsets:?})");
            }
        }
        let mut alone = Vec::new();
        assert_eq!(label_offset((40, 40), "spp 1", 1000, &mut alone), (8, -7));
        // Proves: a label that would run past the plot's right edge goes left.
        let mut edge = Vec::new();
        let (dx, _) = label_offset((990, 40), "oracle -30 %", 1000, &mut edge);
        assert!(dx < 0 && edge[0][2] <= 1000, "{dx} {edge:?}");
    }

    #[test]
    fn axes_hold_a_power_of_ten() {
        // Proves: a range is widened down to the power of ten below it
        // (plotters ticks nothing under the first power in the range).
        for (lo, hi, power) in [(0.013, 0.08, 0.01), (0.063, 2.7, 0.01), (0.2, 3.0, 0.1)] {
            let r = decades(lo, hi);
            assert!(r.start < power && r.start > power * (1.0 - 1e-6), "{r:?}");
            assert_eq!(r.end, hi);
        }
    }

    #[test]
    fn time_ticks_are_labelled_at_1_2_and_5_only() {
        // Proves: the log axis shows 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2
        // and leaves 0.03, 0.07, 0.3, 0.9, 3 blank (they ran together).
        for (v, want) in [
            (0.01, "0.01"),
            (0.02, "0.02"),
            (0.05, "0.05"),
            (0.1, "0.1"),
            (0.2, "0.2"),
            (0.5, "0.5"),
            (1.0, "1"),
            (2.0, "2"),
            (20.0, "20"),
        ] {
            assert_eq!(tick_label(v), want, "{v}");
        }
        for v in [0.03, 0.07, 0.3, 0.9, 3.0, 0.0, f64::NAN] {
            assert_eq!(tick_label(v), "", "{v}");
        }
    }
}
