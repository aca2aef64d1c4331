//! The TOML track format (what is on disk) and its parsing into checked elements.
//!
//! ```toml
//! name = "train1"                 # optional; defaults to the file stem
//! description = "gentle curves"   # optional
//!
//! [road]                          # optional table; these are the defaults
//! lane_width_m = 3.5              # each of the two lanes (right-hand traffic)
//! road_width_m = 7.6              # paved width, edge to edge; >= 2 * lane_width_m
//!
//! [markings]                      # optional table; these are the defaults
//! line_width_m = 0.15             # solid edge lines and the dashed centre line
//! dash_m = 3.0                    # centre-line dash length
//! gap_m = 6.0                     # gap between dashes
//!
//! [start]                         # optional table; pose of the centre line at s = 0
//! x_m = 0.0
//! y_m = 0.0
//! heading_deg = 0.0               # 0 = +x (east), counter-clockwise positive
//!
//! [[element]]                     # the route, in driving order
//! type = "straight"
//! length_m = 120.0
//!
//! [[element]]                     # a transition from straight to a 60 m left curve
//! type = "clothoid"
//! length_m = 25.0
//! direction = "left"              # "left" or "right"
//! to_radius_m = 60.0              # from_radius_m / to_radius_m: omit for a straight end
//!
//! [[element]]
//! type = "arc"
//! radius_m = 60.0
//! direction = "left"
//! angle_deg = 45.0                # or length_m; exactly one of the two
//! ```
//!
//! Coordinates are metres on a flat ground plane, x east and y north. Unknown keys are an
//! error everywhere, so a typo never silently falls back to a default.
//!
//! Every size is bounded before anything is sampled, meshed or allocated from it (the
//! `MAX_*` and `MIN_*` constants below): a finite but absurd value (a 1e12 m straight, a
//! million elements, 1 mm dashes over 100 km) is an error naming the field and the limit,
//! never an out-of-memory abort.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Result, TrackError};

/// Largest track file read, bytes (the thesis's tracks are ~3 KiB).
pub const MAX_FILE_BYTES: u64 = 1 << 20;
/// Most `[[element]]` entries in one route.
pub const MAX_ELEMENTS: usize = 10_000;
/// Longest route, metres (the thesis's longest is 1,939 m).
pub const MAX_ROUTE_M: f64 = 100_000.0;
/// Largest |start coordinate|, metres: the renderer works in float32, whose resolution
/// at 100 km is still under a centimetre.
pub const MAX_COORDINATE_M: f64 = 100_000.0;
/// Widest lane, metres.
pub const MAX_LANE_WIDTH_M: f64 = 10.0;
/// Widest road, metres.
pub const MAX_ROAD_WIDTH_M: f64 = 40.0;
/// Shortest centre-line dash or gap, metres (bounds the marking meshes).
pub const MIN_DASH_M: f64 = 0.1;
/// Longest name or description, characters.
pub const MAX_TEXT_CHARS: usize = 1_000;

/// Cross-section of the road.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadSpec {
    /// Width of each lane in metres.
    pub lane_width_m: f64,
    /// Paved width from edge to edge in metres; at least two lanes.
    pub road_width_m: f64,
}

impl Default for RoadSpec {
    fn default() -> Self {
        Self {
            lane_width_m: 3.5,
            road_width_m: 7.6,
        }
    }
}

/// White road markings: solid edge lines, dashed centre line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarkingSpec {
    /// Width of every painted line in metres.
    pub line_width_m: f64,
    /// Length of one centre-line dash in metres.
    pub dash_m: f64,
    /// Gap between centre-line dashes in metres.
    pub gap_m: f64,
}

impl Default for MarkingSpec {
    fn default() -> Self {
        Self {
            line_width_m: 0.15,
            dash_m: 3.0,
            gap_m: 6.0,
        }
    }
}

/// Pose of the centre line at the start of the route.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartSpec {
    /// x of the centre line at s = 0, metres.
    pub x_m: f64,
    /// y of the centre line at s = 0, metres.
    pub y_m: f64,
    /// Heading at s = 0 in degrees, counter-clockwise from +x.
    pub heading_deg: f64,
}

/// Which way a curve turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Counter-clockwise (positive curvature).
    Left,
    /// Clockwise (negative curvature).
    Right,
}

impl Direction {
    fn sign(self) -> f64 {
        match self {
            Direction::Left => 1.0,
            Direction::Right => -1.0,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StraightSpec {
    #[serde(rename = "type")]
    _kind: String,
    length_m: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArcSpec {
    #[serde(rename = "type")]
    _kind: String,
    radius_m: f64,
    direction: Direction,
    length_m: Option<f64>,
    angle_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ClothoidSpec {
    #[serde(rename = "type")]
    _kind: String,
    length_m: f64,
    direction: Direction,
    from_radius_m: Option<f64>,
    to_radius_m: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    name: Option<String>,
    description: Option<String>,
    #[serde(default)]
    road: RoadSpec,
    #[serde(default)]
    markings: MarkingSpec,
    #[serde(default)]
    start: StartSpec,
    #[serde(default)]
    element: Vec<toml::Table>,
}

/// The kind of a road geometry element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ElementKind {
    /// Zero curvature.
    Straight,
    /// Constant curvature.
    Arc,
    /// Curvature linear in arc length (Euler spiral), the road designer's transition curve.
    Clothoid,
}

impl ElementKind {
    /// The name used in track files.
    pub fn name(self) -> &'static str {
        match self {
            ElementKind::Straight => "straight",
            ElementKind::Arc => "arc",
            ElementKind::Clothoid => "clothoid",
        }
    }
}

/// One checked geometry element: curvature goes linearly from `curvature_start` to
/// `curvature_end` over `length_m` (signed, 1/m, positive = left).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ElementSpec {
    /// What the file called it.
    pub kind: ElementKind,
    /// Arc length in metres (> 0).
    pub length_m: f64,
    /// Signed curvature at the element's start, 1/m.
    pub curvature_start: f64,
    /// Signed curvature at the element's end, 1/m.
    pub curvature_end: f64,
}

/// A parsed, field-checked track file (geometry not yet sampled).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSpec {
    /// Track name (file stem unless the file says otherwise).
    pub name: String,
    /// Free text.
    pub description: String,
    /// Cross-section.
    pub road: RoadSpec,
    /// Markings.
    pub markings: MarkingSpec,
    /// Start pose.
    pub start: StartSpec,
    /// The route.
    pub elements: Vec<ElementSpec>,
}

fn field_err(path: &Path, field: &str, reason: impl Into<String>) -> TrackError {
    TrackError::Field {
        path: path.to_path_buf(),
        field: field.to_string(),
        reason: reason.into(),
    }
}

fn at_most(path: &Path, field: &str, v: f64, max: f64) -> Result<()> {
    if v > max {
        return Err(field_err(
            path,
            field,
            format!("{v} is above the limit of {max}"),
        ));
    }
    Ok(())
}

fn positive(path: &Path, field: &str, v: f64) -> Result<()> {
    if !v.is_finite() {
        return Err(field_err(
            path,
            field,
            format!("must be a finite number, got {v}"),
        ));
    }
    if v <= 0.0 {
        return Err(field_err(path, field, format!("must be positive, got {v}")));
    }
    Ok(())
}

impl TrackSpec {
    /// Parses TOML text. `path` is used in error messages and for the default name.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let file: FileSpec = toml::from_str(text).map_err(|e| TrackError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let road = file.road;
        positive(path, "road.lane_width_m", road.lane_width_m)?;
        positive(path, "road.road_width_m", road.road_width_m)?;
        at_most(
            path,
            "road.lane_width_m",
            road.lane_width_m,
            MAX_LANE_WIDTH_M,
        )?;
        at_most(
            path,
            "road.road_width_m",
            road.road_width_m,
            MAX_ROAD_WIDTH_M,
        )?;
        if road.road_width_m < 2.0 * road.lane_width_m {
            return Err(field_err(
                path,
                "road.road_width_m",
                format!(
                    "{} m is narrower than the two lanes ({} m each)",
                    road.road_width_m, road.lane_width_m
                ),
            ));
        }
        let m = file.markings;
        positive(path, "markings.line_width_m", m.line_width_m)?;
        positive(path, "markings.dash_m", m.dash_m)?;
        positive(path, "markings.gap_m", m.gap_m)?;
        for (field, v) in [("markings.dash_m", m.dash_m), ("markings.gap_m", m.gap_m)] {
            if v < MIN_DASH_M {
                return Err(field_err(
                    path,
                    field,
                    format!("{v} is below the limit of {MIN_DASH_M}"),
                ));
            }
            at_most(path, field, v, MAX_ROUTE_M)?;
        }
        if m.line_width_m >= road.lane_width_m {
            return Err(field_err(
                path,
                "markings.line_width_m",
                "must be narrower than a lane",
            ));
        }
        for (field, v) in [
            ("start.x_m", file.start.x_m),
            ("start.y_m", file.start.y_m),
            ("start.heading_deg", file.start.heading_deg),
        ] {
            if !v.is_finite() {
                return Err(field_err(path, field, format!("must be finite, got {v}")));
            }
            if field != "start.heading_deg" {
                at_most(path, field, v.abs(), MAX_COORDINATE_M)?;
            }
        }
        at_most(
            path,
            "start.heading_deg",
            file.start.heading_deg.abs(),
            360.0,
        )?;
        if file.element.is_empty() {
            return Err(field_err(
                path,
                "element",
                "the route has no [[element]] entries",
            ));
        }
        if file.element.len() > MAX_ELEMENTS {
            return Err(field_err(
                path,
                "element",
                format!(
                    "{} entries are above the limit of {MAX_ELEMENTS}",
                    file.element.len()
                ),
            ));
        }
        let elements = file
            .element
            .into_iter()
            .enumerate()
            .map(|(i, table)| parse_element(path, i + 1, table))
            .collect::<Result<Vec<_>>>()?;
        let route: f64 = elements.iter().map(|e| e.length_m).sum();
        if route > MAX_ROUTE_M {
            return Err(field_err(
                path,
                "element",
                format!("the route is {route} m long, above the limit of {MAX_ROUTE_M} m"),
            ));
        }
        let name = file.name.unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "track".to_string())
        });
        if name.trim().is_empty() {
            return Err(field_err(path, "name", "must not be empty"));
        }
        let description = file.description.unwrap_or_default();
        for (field, text) in [("name", &name), ("description", &description)] {
            let n = text.chars().count();
            if n > MAX_TEXT_CHARS {
                return Err(field_err(
                    path,
                    field,
                    format!("{n} characters are above the limit of {MAX_TEXT_CHARS}"),
                ));
            }
        }
        Ok(Self {
            name,
            description,
            road,
            markings: m,
            start: file.start,
            elements,
        })
    }
}

fn parse_element(path: &Path, number: usize, table: toml::Table) -> Result<ElementSpec> {
    let kind_name = table
        .get("type")
        .and_then(|v| v.as_str())
        .unwrap_or("?")
        .to_string();
    let err = |reason: String| TrackError::Element {
        path: path.to_path_buf(),
        number,
        kind: kind_name.clone(),
        reason,
    };
    let value = toml::Value::Table(table);
    let de = |e: toml::de::Error| err(e.message().to_string());
    // Lengths, angles and radii alike must be finite and positive.
    let check_positive = |v: f64, what: &str| -> Result<()> {
        if !v.is_finite() {
            return Err(err(format!("{what} must be finite, got {v}")));
        }
        if v <= 0.0 {
            return Err(err(format!("{what} must be positive, got {v}")));
        }
        if v > MAX_ROUTE_M {
            return Err(err(format!(
                "{what} {v} is above the limit of {MAX_ROUTE_M}"
            )));
        }
        Ok(())
    };
    match kind_name.as_str() {
        "straight" => {
            let s: StraightSpec = value.try_into().map_err(de)?;
            check_positive(s.length_m, "length_m")?;
            Ok(ElementSpec {
                kind: ElementKind::Straight,
                length_m: s.length_m,
                curvature_start: 0.0,
                curvature_end: 0.0,
            })
        }
        "arc" => {
            let a: ArcSpec = value.try_into().map_err(de)?;
            check_positive(a.radius_m, "radius_m")?;
            let length = match (a.length_m, a.angle_deg) {
                (Some(l), None) => {
                    check_positive(l, "length_m")?;
                    l
                }
                (None, Some(deg)) => {
                    check_positive(deg, "angle_deg")?;
                    if deg >= 360.0 {
                        return Err(err(format!(
                            "angle_deg {deg} makes a full circle or more: the route would cross itself"
                        )));
                    }
                    deg.to_radians() * a.radius_m
                }
                (Some(_), Some(_)) => {
                    return Err(err("give either length_m or angle_deg, not both".into()));
                }
                (None, None) => return Err(err("needs length_m or angle_deg".into())),
            };
            let k = a.direction.sign() / a.radius_m;
            Ok(ElementSpec {
                kind: ElementKind::Arc,
                length_m: length,
                curvature_start: k,
                curvature_end: k,
            })
        }
        "clothoid" => {
            let c: ClothoidSpec = value.try_into().map_err(de)?;
            check_positive(c.length_m, "length_m")?;
            let curv = |r: Option<f64>, what: &str| -> Result<f64> {
                match r {
                    None => Ok(0.0),
                    Some(r) => {
                        check_positive(r, what)?;
                        Ok(c.direction.sign() / r)
                    }
                }
            };
            let k0 = curv(c.from_radius_m, "from_radius_m")?;
            let k1 = curv(c.to_radius_m, "to_radius_m")?;
            if k0 == k1 {
                return Err(err(
                    "from_radius_m and to_radius_m are equal (or both absent): use an arc or a straight"
                        .into(),
                ));
            }
            Ok(ElementSpec {
                kind: ElementKind::Clothoid,
                length_m: c.length_m,
                curvature_start: k0,
                curvature_end: k1,
            })
        }
        "?" => Err(err(
            "missing `type` (one of \"straight\", \"arc\", \"clothoid\")".into(),
        )),
        other => Err(err(format!(
            "unknown type \"{other}\" (expected \"straight\", \"arc\" or \"clothoid\")"
        ))),
    }
}
