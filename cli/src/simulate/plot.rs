//! The EU-against-workers plot of `docs/scaling.md`: one panel per network, one line per
//! policy, log2 worker axis, the thesis' 82 % and the 90 % goal as dashed guides.
//!
//! Owns: drawing. Must not touch: the simulation (it gets finished numbers).

use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;

/// One line: a policy's EU at each worker count.
#[derive(Debug, Clone)]
pub struct Line {
    /// Legend label.
    pub label: String,
    /// (workers, EU in [0, 1]).
    pub points: Vec<(u32, f64)>,
}

/// One panel: a title and its lines.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Panel caption.
    pub title: String,
    /// Lines.
    pub lines: Vec<Line>,
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Draw `panels` side by side under `title` into a PNG at `path`.
pub fn draw(path: &Path, title: &str, panels: &[Panel]) -> Result<(), String> {
    static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    let (w, h) = (700 * panels.len().max(1) as u32, 560u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, ("sans-serif", 24)).map_err(err)?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        let colours = [RED, BLUE, BLACK, GREEN, MAGENTA, CYAN];
        for (area, panel) in areas.iter().zip(panels) {
            let max_w = panel
                .lines
                .iter()
                .flat_map(|l| l.points.iter().map(|p| p.0))
                .max()
                .unwrap_or(2)
                .max(2);
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 18))
                .margin(14)
                .x_label_area_size(40)
                .y_label_area_size(56)
                .build_cartesian_2d((1f64..f64::from(max_w)).log_scale(), 0f64..105f64)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("workers N (log scale)")
                .y_desc("effective utilisation EU (%)")
                .x_label_formatter(&|x| format!("{:.0}", x))
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(err)?;
            for (y, label, colour) in [(82.0, "thesis 82 %", BLACK), (90.0, "goal 90 %", GREEN)] {
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(1.0, y), (f64::from(max_w), y)],
                        6,
                        4,
                        colour.mix(0.5).stroke_width(1),
                    ))
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.mix(0.5))
                    });
            }
            for (i, line) in panel.lines.iter().enumerate() {
                let c = colours[i % colours.len()];
                let pts: Vec<(f64, f64)> = line
                    .points
                    .iter()
                    .map(|&(n, eu)| (f64::from(n), eu * 100.0))
                    .collect();
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(err)?
                    .label(line.label.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                    });
                chart
                    .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, c.filled())))
                    .map_err(err)?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).ok_or("plot buffer size")?;
    img.save(path).map_err(err)
}
