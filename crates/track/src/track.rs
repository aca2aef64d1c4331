//! A built track: the sampled centre line, lane layout, validation and point queries.

use std::path::{Path, PathBuf};

use crate::error::{Result, TrackError};
use crate::format::{ElementSpec, MarkingSpec, RoadSpec, TrackSpec};
use crate::geometry::{CurvePoint, advance, sample};
use crate::index::SampleGrid;

/// Default spacing of centre-line samples in metres.
pub const DEFAULT_SAMPLE_SPACING_M: f64 = 0.5;

/// Limits a track is validated against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Smallest radius, at the centre of the inner lane of a curve, that the car can follow
    /// at 20 km/h. The default car (2.7 m wheelbase, 30 degree wheel lock) turns on 4.7 m;
    /// the default 8 m leaves room for tracking the lane, not just scraping round.
    pub min_turn_radius_m: f64,
    /// Spacing of centre-line samples.
    pub sample_spacing_m: f64,
}

impl Limits {
    /// Finest sample spacing allowed, metres (a 100 km route then has 2 million samples).
    pub const MIN_SAMPLE_SPACING_M: f64 = 0.05;

    fn check(&self, path: &Path) -> Result<()> {
        let spacing = self.sample_spacing_m;
        if !(Self::MIN_SAMPLE_SPACING_M..=10.0).contains(&spacing) {
            return Err(TrackError::Field {
                path: path.to_path_buf(),
                field: "limits.sample_spacing_m".into(),
                reason: format!(
                    "{spacing} is outside the limits {}..=10",
                    Self::MIN_SAMPLE_SPACING_M
                ),
            });
        }
        if !(self.min_turn_radius_m.is_finite() && self.min_turn_radius_m >= 0.0) {
            return Err(TrackError::Field {
                path: path.to_path_buf(),
                field: "limits.min_turn_radius_m".into(),
                reason: format!("must be finite and >= 0, got {}", self.min_turn_radius_m),
            });
        }
        Ok(())
    }
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            min_turn_radius_m: 8.0,
            sample_spacing_m: DEFAULT_SAMPLE_SPACING_M,
        }
    }
}

/// One centre-line sample. Samples sit at every element boundary and evenly inside
/// elements, so the stretch between two samples always lies in a single element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Arc length from the route start, metres.
    pub s: f64,
    /// The centre-line point, tangent and curvature here.
    pub point: CurvePoint,
    /// Curvature rate (1/m^2) of the stretch from this sample to the next.
    pub sigma: f64,
    /// 0-based index of the element the stretch from this sample belongs to.
    pub element: usize,
}

/// Element placed on the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedElement {
    /// The element as specified.
    pub spec: ElementSpec,
    /// Arc length at its start.
    pub start_s: f64,
}

/// A validated, sampled track.
#[derive(Debug, Clone)]
pub struct Track {
    name: String,
    description: String,
    source: PathBuf,
    road: RoadSpec,
    markings: MarkingSpec,
    elements: Vec<PlacedElement>,
    samples: Vec<Sample>,
    grid: SampleGrid,
}

impl Track {
    /// Reads, validates and samples a track file with default limits.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = crate::read_capped(path, crate::format::MAX_FILE_BYTES).map_err(|source| {
            TrackError::Io {
                path: path.to_path_buf(),
                source,
            }
        })?;
        Self::from_toml_str(&text, path, &Limits::default())
    }

    /// Parses, validates and samples TOML text; `path` names it in errors.
    pub fn from_toml_str(text: &str, path: &Path, limits: &Limits) -> Result<Self> {
        let spec = TrackSpec::parse(text, path)?;
        Self::from_spec(spec, path, limits)
    }

    /// Validates and samples a parsed spec.
    pub fn from_spec(spec: TrackSpec, path: &Path, limits: &Limits) -> Result<Self> {
        limits.check(path)?;
        check_radii(&spec, path, limits)?;
        let mut point = CurvePoint {
            x: spec.start.x_m,
            y: spec.start.y_m,
            heading: spec.start.heading_deg.to_radians(),
            curvature: 0.0,
        };
        let mut samples = Vec::new();
        let mut elements = Vec::with_capacity(spec.elements.len());
        let mut s0 = 0.0;
        for (i, e) in spec.elements.iter().enumerate() {
            elements.push(PlacedElement {
                spec: *e,
                start_s: s0,
            });
            let sigma = (e.curvature_end - e.curvature_start) / e.length_m;
            // Curvature may jump between elements (a straight meeting an arc directly).
            point.curvature = e.curvature_start;
            let n = (e.length_m / limits.sample_spacing_m).ceil().max(1.0) as usize;
            let h = e.length_m / n as f64;
            point = sample(point, sigma, e.length_m, n, h, |j, p| {
                samples.push(Sample {
                    s: s0 + h * j as f64,
                    point: p,
                    sigma,
                    element: i,
                });
            });
            s0 += e.length_m;
        }
        let last = spec.elements.len() - 1;
        samples.push(Sample {
            s: s0,
            point,
            sigma: 0.0,
            element: last,
        });
        let grid = SampleGrid::new(&samples, 10.0);
        let track = Self {
            name: spec.name,
            description: spec.description,
            source: path.to_path_buf(),
            road: spec.road,
            markings: spec.markings,
            elements,
            samples,
            grid,
        };
        track.check_self_intersection()?;
        Ok(track)
    }

    /// The track's name (file stem unless the file names it).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The file's description text.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// The file it came from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// Road cross-section.
    pub fn road(&self) -> &RoadSpec {
        &self.road
    }

    /// Markings.
    pub fn markings(&self) -> &MarkingSpec {
        &self.markings
    }

    /// The route's elements with their start arc lengths.
    pub fn elements(&self) -> &[PlacedElement] {
        &self.elements
    }

    /// The centre-line samples, first at s = 0, last at s = length.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    pub(crate) fn grid(&self) -> &SampleGrid {
        &self.grid
    }

    /// Route length (centre line) in metres.
    pub fn length(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.s)
    }

    /// Smallest centre-line radius along the route (infinite for an all-straight route).
    pub fn min_radius(&self) -> f64 {
        self.elements
            .iter()
            .map(|e| {
                let k = e.spec.curvature_start.abs().max(e.spec.curvature_end.abs());
                if k == 0.0 { f64::INFINITY } else { 1.0 / k }
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Signed lateral offset of the right-lane centre from the centre line (negative:
    /// right-hand traffic drives right of the centre line).
    pub fn right_lane_offset(&self) -> f64 {
        -0.5 * self.road.lane_width_m
    }

    /// Distance of the solid edge lines' centres from the centre line: just outside each
    /// lane, inside the pavement.
    pub fn edge_line_offset(&self) -> f64 {
        let w = self.markings.line_width_m;
        (self.road.lane_width_m + 0.5 * w).min(0.5 * self.road.road_width_m - 0.5 * w)
    }

    /// Index of the segment (sample `i` to `i + 1`) that contains arc length `s`, clamped
    /// to the route.
    pub fn segment_at(&self, s: f64) -> usize {
        let n = self.samples.len();
        let i = self.samples.partition_point(|p| p.s <= s);
        i.saturating_sub(1).min(n - 2)
    }

    /// The exact centre-line point at arc length `s`. Beyond either end the route is
    /// extended along its end tangent.
    pub fn point_at(&self, s: f64) -> CurvePoint {
        let first = &self.samples[0];
        let last = &self.samples[self.samples.len() - 1];
        let straight = |anchor: &Sample| CurvePoint {
            curvature: 0.0,
            ..anchor.point
        };
        if s < first.s {
            return advance(straight(first), 0.0, s - first.s);
        }
        if s > last.s {
            return advance(straight(last), 0.0, s - last.s);
        }
        let base = &self.samples[self.segment_at(s)];
        advance(base.point, base.sigma, s - base.s)
    }

    /// The point at arc length `s` and signed lateral offset `lateral` (positive = left of
    /// the centre line).
    pub fn offset_point(&self, s: f64, lateral: f64) -> (f64, f64) {
        let p = self.point_at(s);
        (
            p.x - lateral * p.heading.sin(),
            p.y + lateral * p.heading.cos(),
        )
    }

    /// Axis-aligned bounds of the centre line, `(min_x, min_y, max_x, max_y)`.
    pub fn bounds(&self) -> (f64, f64, f64, f64) {
        self.samples.iter().fold(
            (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ),
            |(a, b, c, d), p| {
                (
                    a.min(p.point.x),
                    b.min(p.point.y),
                    c.max(p.point.x),
                    d.max(p.point.y),
                )
            },
        )
    }

    /// Total absolute heading change of the route in degrees (a measure of how curvy it is).
    pub fn total_turning_deg(&self) -> f64 {
        self.elements
            .iter()
            .map(|e| {
                (0.5 * (e.spec.curvature_start + e.spec.curvature_end) * e.spec.length_m).abs()
            })
            .sum::<f64>()
            .to_degrees()
    }

    fn check_self_intersection(&self) -> Result<()> {
        let w = self.road.road_width_m;
        // Two centre-line points closer than one road width overlap the pavement, unless
        // they are neighbours along the route. With every radius at least the minimum turn
        // radius plus half a road, points more than two road widths apart along the route
        // are always more than a road width apart in the plane on a route that does not
        // fold back, so anything closer is a crossing or an overlap.
        let window = 2.0 * w + 1.0;
        // Cells one road width wide (at least a metre, so that an absurdly narrow road
        // does not put every sample into one saturated cell): nine per query. Each
        // sample's cost is the samples of those cells that are beyond its window along
        // the route (a cell's indices ascend, so a binary search skips the rest); no
        // list is built or sorted per sample. Once that was a sorted list of all 81
        // ten-metre cells' samples: 10 s in the fuzzer's build for a 100 km serpentine
        // of 40 m road.
        let grid = SampleGrid::new(&self.samples, w.max(1.0));
        let samples = &self.samples;
        let clearly_far = (w * (1.0 + 1e-9)).powi(2);
        for a in samples {
            // The first sample (lowest index) beyond the window and closer than w.
            let hit = grid
                .cells_near(a.point.x, a.point.y, w)
                .filter_map(|cell| {
                    let from = cell.partition_point(|&j| samples[j].s - a.s <= window);
                    cell[from..].iter().copied().find(|&j| {
                        let b = &samples[j].point;
                        let (dx, dy) = (a.point.x - b.x, a.point.y - b.y);
                        // The square, a little generous, rules out most samples without
                        // the exact (and slower) hypot that decides.
                        dx * dx + dy * dy < clearly_far && dx.hypot(dy) < w
                    })
                })
                .min();
            if let Some(j) = hit {
                let b = &samples[j];
                return Err(TrackError::SelfIntersection {
                    path: self.source.clone(),
                    first_element: a.element + 1,
                    first_s: a.s,
                    second_element: b.element + 1,
                    second_s: b.s,
                    distance_m: (a.point.x - b.point.x).hypot(a.point.y - b.point.y),
                    road_width_m: w,
                });
            }
        }
        Ok(())
    }
}

fn check_radii(spec: &TrackSpec, path: &Path, limits: &Limits) -> Result<()> {
    let half_lane = 0.5 * spec.road.lane_width_m;
    let half_road = 0.5 * spec.road.road_width_m;
    for (i, e) in spec.elements.iter().enumerate() {
        let k = e.curvature_start.abs().max(e.curvature_end.abs());
        if k == 0.0 {
            continue;
        }
        let r = 1.0 / k;
        // The inner lane's centre is half a lane inside the centre line.
        let inner_lane = r - half_lane;
        if inner_lane < limits.min_turn_radius_m || r <= half_road {
            return Err(TrackError::Element {
                path: path.to_path_buf(),
                number: i + 1,
                kind: e.kind.name().to_string(),
                reason: format!(
                    "radius {r:.2} m is too tight: the inner lane's centre would turn on {inner_lane:.2} m, \
                     below the car's minimum of {:.2} m (use a radius of at least {:.2} m)",
                    limits.min_turn_radius_m,
                    (limits.min_turn_radius_m + half_lane).max(half_road)
                ),
            });
        }
    }
    Ok(())
}
