//! Bird's-eye maps of a track with driven paths (the thesis's figure 3.2, plus where each
//! run went and ended). PNG or SVG by the output's extension.

use std::path::Path;

use lanekeep_track::Track;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::Result;

/// One driven path to draw over the track.
#[derive(Debug, Clone, PartialEq)]
pub struct MapPath {
    /// Legend text, e.g. `run 1: finished, 1925 m`.
    pub label: String,
    /// Car-centre positions (x, y), metres.
    pub points: Vec<(f64, f64)>,
    /// Whether the run ended in a failure (drawn with a cross at its end).
    pub failed: bool,
    /// Where the expert took over (x, y), drawn as diamonds on the path.
    pub takeovers: Vec<(f64, f64)>,
}

/// Drawing options.
#[derive(Debug, Clone, PartialEq)]
pub struct MapOptions {
    /// Width of the image in pixels; the height follows the track's aspect ratio.
    pub width_px: u32,
    /// Title; defaults to the track's name, length and tightest radius.
    pub title: Option<String>,
    /// Distance between arc-length marks along the route, metres (0: none).
    pub tick_every_m: f64,
}

impl Default for MapOptions {
    fn default() -> Self {
        Self {
            width_px: 1400,
            title: None,
            tick_every_m: 200.0,
        }
    }
}

const GRASS: RGBColor = RGBColor(122, 170, 96);
const ASPHALT: RGBColor = RGBColor(88, 88, 92);
const PATH_COLOURS: [RGBColor; 6] = [
    RGBColor(255, 214, 0),
    RGBColor(0, 160, 255),
    RGBColor(255, 80, 200),
    RGBColor(255, 140, 0),
    RGBColor(0, 230, 200),
    RGBColor(170, 90, 255),
];
/// The font family every chart uses (DejaVu Sans, compiled in).
pub(crate) const FONT: &str = "sans-serif";

pub(crate) fn ensure_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is compiled in, so maps need no system fonts.
        let bytes: &'static [u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, bytes);
    });
}

struct View {
    x0: f64,
    y1: f64,
    scale: f64,
    pad: f64,
    top: f64,
}

impl View {
    fn px(&self, x: f64, y: f64) -> (i32, i32) {
        (
            ((x - self.x0) * self.scale + self.pad).round() as i32,
            ((self.y1 - y) * self.scale + self.top).round() as i32,
        )
    }
}

/// Largest map side, pixels.
pub const MAX_SIDE_PX: u32 = 8192;

fn layout(track: &Track, width: u32, legend_rows: usize) -> (View, u32) {
    let (bx0, by0, bx1, by1) = track.bounds();
    let margin = 30.0 + track.road().road_width_m;
    let (x0, y0, x1, y1) = (bx0 - margin, by0 - margin, bx1 + margin, by1 + margin);
    let pad = 10.0;
    // Header: title line, then one legend row per path.
    let top = 44.0 + 20.0 * legend_rows as f64;
    // A route that runs far north and little east would otherwise ask for an image
    // taller than memory: the scale also fits the height into MAX_SIDE_PX.
    let scale = ((f64::from(width) - 2.0 * pad) / (x1 - x0))
        .min((f64::from(MAX_SIDE_PX) - top - pad) / (y1 - y0));
    let height = ((y1 - y0) * scale + top + pad).ceil() as u32;
    (
        View {
            x0,
            y1,
            scale,
            pad,
            top,
        },
        height.max(200),
    )
}

/// Draws `track` with `paths` and writes it to `out` (`.png` or `.svg`), atomically.
pub fn write_map(track: &Track, paths: &[MapPath], opts: &MapOptions, out: &Path) -> Result<()> {
    if opts.width_px > MAX_SIDE_PX {
        return Err(crate::error::ReportError::Draw {
            path: out.to_path_buf(),
            message: format!(
                "width {} px is above the limit of {MAX_SIDE_PX}",
                opts.width_px
            ),
        });
    }
    ensure_font();
    let (view, height) = layout(track, opts.width_px.max(200), paths.len());
    let size = (opts.width_px.max(200), height);
    write_canvas!(out, size, |root| draw(&root, track, paths, opts, &view))
}

type DrawResult<DB> =
    std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    track: &Track,
    paths: &[MapPath],
    opts: &MapOptions,
    view: &View,
) -> DrawResult<DB> {
    root.fill(&GRASS)?;
    let road = track.road();
    let half = 0.5 * road.road_width_m;
    let samples = track.samples();
    let edge = |s: f64, lat: f64| {
        let (x, y) = track.offset_point(s, lat);
        view.px(x, y)
    };
    // Road surface: quads in chunks (every polygon stays convex-ish and small).
    let chunk = 8;
    let mut i = 0;
    while i + 1 < samples.len() {
        let j = (i + chunk).min(samples.len() - 1);
        let mut poly: Vec<(i32, i32)> = (i..=j).map(|k| edge(samples[k].s, half)).collect();
        poly.extend((i..=j).rev().map(|k| edge(samples[k].s, -half)));
        root.draw(&Polygon::new(poly, ASPHALT.filled()))?;
        i = j;
    }
    // Solid white edge lines.
    let line_in = track.edge_line_offset();
    for side in [line_in, -line_in] {
        let pts: Vec<_> = samples.iter().map(|p| edge(p.s, side)).collect();
        root.draw(&PathElement::new(pts, WHITE.stroke_width(1)))?;
    }
    // Dashed centre line.
    let m = track.markings();
    let period = m.dash_m + m.gap_m;
    let mut s = 0.0;
    while s < track.length() {
        let e = (s + m.dash_m).min(track.length());
        let pts: Vec<_> = [s, 0.5 * (s + e), e]
            .iter()
            .map(|&u| edge(u, 0.0))
            .collect();
        root.draw(&PathElement::new(pts, WHITE.stroke_width(1)))?;
        s += period;
    }
    // Arc-length marks on the left of the road.
    let small = (FONT, 13).into_font().color(&WHITE);
    if opts.tick_every_m > 0.0 {
        let mut s = opts.tick_every_m;
        while s < track.length() {
            let (x, y) = edge(s, half + 10.0);
            let (a, b) = (edge(s, half), edge(s, half + 5.0));
            root.draw(&PathElement::new(vec![a, b], WHITE.stroke_width(1)))?;
            root.draw(&Text::new(
                format!("{s:.0}"),
                (x - 10, y - 6),
                small.clone(),
            ))?;
            s += opts.tick_every_m;
        }
    }
    // Driven paths.
    for (k, p) in paths.iter().enumerate() {
        let colour = PATH_COLOURS[k % PATH_COLOURS.len()];
        let pts: Vec<_> = p.points.iter().map(|&(x, y)| view.px(x, y)).collect();
        if pts.len() >= 2 {
            root.draw(&PathElement::new(pts.clone(), colour.stroke_width(2)))?;
        }
        for &(x, y) in &p.takeovers {
            let (cx, cy) = view.px(x, y);
            let d = 6;
            let diamond = vec![(cx, cy - d), (cx + d, cy), (cx, cy + d), (cx - d, cy)];
            root.draw(&Polygon::new(diamond.clone(), colour.filled()))?;
            let mut outline = diamond;
            outline.push((cx, cy - d));
            root.draw(&PathElement::new(outline, BLACK.stroke_width(1)))?;
        }
        if let Some(&end) = pts.last() {
            if p.failed {
                let d = 7;
                let st = RED.stroke_width(3);
                root.draw(&PathElement::new(
                    vec![(end.0 - d, end.1 - d), (end.0 + d, end.1 + d)],
                    st,
                ))?;
                root.draw(&PathElement::new(
                    vec![(end.0 - d, end.1 + d), (end.0 + d, end.1 - d)],
                    st,
                ))?;
            } else {
                root.draw(&Circle::new(end, 5, colour.filled()))?;
            }
        }
    }
    // Start and target.
    let (sx, sy) = track.offset_point(0.0, 0.0);
    let (tx, ty) = track.offset_point(track.length(), 0.0);
    let label = (FONT, 16).into_font().color(&BLACK);
    let (w, _) = root.dim_in_pixel();
    for ((x, y), colour, text) in [((sx, sy), GREEN, "start"), ((tx, ty), RED, "target")] {
        let c = view.px(x, y);
        root.draw(&Circle::new(c, 7, colour.filled()))?;
        root.draw(&Circle::new(c, 7, BLACK.stroke_width(1)))?;
        // Label on whichever side has room.
        let lx = if c.0 + 70 > w as i32 {
            c.0 - 60
        } else {
            c.0 + 10
        };
        root.draw(&Text::new(text, (lx, c.1 - 24), label.clone()))?;
    }
    // Header: title, scale bar, legend.
    root.draw(&Rectangle::new(
        [(0, 0), (w as i32, view.top as i32 - 4)],
        WHITE.filled(),
    ))?;
    let title = opts.title.clone().unwrap_or_else(|| {
        let r = track.min_radius();
        let r = if r.is_finite() {
            format!("{r:.0} m")
        } else {
            "none".into()
        };
        format!(
            "{}: {:.0} m, tightest radius {r}, marks every {:.0} m",
            track.name(),
            track.length(),
            opts.tick_every_m
        )
    });
    root.draw(&Text::new(
        title,
        (10, 10),
        (FONT, 20).into_font().color(&BLACK),
    ))?;
    let bar_m = if view.scale * 100.0 > 60.0 {
        100.0
    } else {
        500.0
    };
    let bar_px = (bar_m * view.scale).round() as i32;
    let bx = w as i32 - bar_px - 80;
    root.draw(&Rectangle::new(
        [(bx, 22), (bx + bar_px, 28)],
        BLACK.filled(),
    ))?;
    root.draw(&Text::new(
        format!("{bar_m:.0} m"),
        (bx + bar_px + 6, 16),
        (FONT, 14).into_font().color(&BLACK),
    ))?;
    let legend = (FONT, 14).into_font().color(&BLACK);
    let mut y = 40;
    for (k, p) in paths.iter().enumerate() {
        let colour = PATH_COLOURS[k % PATH_COLOURS.len()];
        root.draw(&Rectangle::new(
            [(12, y + 4), (32, y + 10)],
            colour.filled(),
        ))?;
        root.draw(&Text::new(p.label.clone(), (38, y), legend.clone()))?;
        y += 20;
    }
    Ok(())
}
