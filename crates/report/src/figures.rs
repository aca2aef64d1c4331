//! Line charts: figure 4.1 (mean test-track completion per iteration per algorithm) and
//! the cost of each algorithm (training time and data kept per iteration). PNG or SVG by
//! the output's extension, with labelled axes and a legend.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::Result;

/// One line of a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points, x ascending.
    pub points: Vec<(f64, f64)>,
    /// An interval around the line: (x, low, high), x ascending; empty for none.
    pub band: Vec<(f64, f64, f64)>,
}

/// A chart panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Caption above the plot.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Fixed y range, or `None` to fit the data (from 0).
    pub y_range: Option<(f64, f64)>,
    /// The lines.
    pub series: Vec<Series>,
    /// Legend in the upper left corner (else the lower right).
    pub legend_upper_left: bool,
}

const COLOURS: [RGBColor; 8] = [
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
    RGBColor(152, 78, 163),
    RGBColor(255, 127, 0),
    RGBColor(166, 86, 40),
    RGBColor(247, 129, 191),
    RGBColor(90, 90, 90),
];

/// Writes `panels` side by side into `out` (`.png` or `.svg`), each `panel_w` x `h` px.
pub fn write_chart(panels: &[Panel], panel_w: u32, h: u32, out: &Path) -> Result<()> {
    crate::map::ensure_font();
    let size = (panel_w * panels.len().max(1) as u32, h);
    write_canvas!(out, size, |root| draw(&root, panels))
}

type DrawResult<DB> =
    std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, panels: &[Panel]) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, p) in areas.iter().zip(panels) {
        let xs = p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0));
        let x_max = xs.fold(1.0f64, f64::max);
        let (y0, y1) = p.y_range.unwrap_or_else(|| {
            let m = p
                .series
                .iter()
                .flat_map(|s| {
                    s.points
                        .iter()
                        .map(|q| q.1)
                        .chain(s.band.iter().map(|b| b.2))
                })
                .filter(|v| v.is_finite())
                .fold(0.0f64, f64::max);
            (0.0, if m > 0.0 { m * 1.1 } else { 1.0 })
        });
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, (crate::map::FONT, 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.2f64..x_max + 0.2, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(&p.x_label)
            .y_desc(&p.y_label)
            .x_labels((x_max as usize + 1).min(12))
            .x_label_formatter(&|v| {
                if (v - v.round()).abs() < 1e-6 {
                    format!("{v:.0}")
                } else {
                    String::new()
                }
            })
            .label_style((crate::map::FONT, 14))
            .draw()?;
        for (k, s) in p.series.iter().enumerate() {
            let c = COLOURS[k % COLOURS.len()];
            // Offset overlapping markers slightly so every algorithm stays visible.
            let dx = (k as f64 - p.series.len() as f64 / 2.0) * 0.03;
            let pts: Vec<(f64, f64)> = s.points.iter().map(|&(x, y)| (x + dx, y)).collect();
            if s.band.len() > 1 {
                let mut outline: Vec<(f64, f64)> =
                    s.band.iter().map(|&(x, lo, _)| (x + dx, lo)).collect();
                outline.extend(s.band.iter().rev().map(|&(x, _, hi)| (x + dx, hi)));
                chart.draw_series(std::iter::once(Polygon::new(outline, c.mix(0.15).filled())))?;
            }
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
                });
            chart.draw_series(pts.iter().map(|&q| Circle::new(q, 4, c.filled())))?;
        }
        chart
            .configure_series_labels()
            .position(if p.legend_upper_left {
                SeriesLabelPosition::UpperLeft
            } else {
                SeriesLabelPosition::LowerRight
            })
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((crate::map::FONT, 14))
            .draw()?;
    }
    Ok(())
}
