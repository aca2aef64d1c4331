//! Road geometry for lanekeep.
//!
//! A track is an open route from a start to a target, written as a TOML file of road
//! geometry elements (straights, circular arcs and clothoid transitions, the elements road
//! design and OpenDRIVE use) plus the road's cross-section and markings; see [`format`] for
//! the file format. [`Track`] validates it (unknown keys, non-finite or non-positive numbers,
//! radii the car cannot turn, self-crossing routes, each with the file and element named),
//! samples the centre line by arc length, and answers point queries. [`Projector`] turns a
//! car pose into Frenet coordinates: arc length, lateral offset from the right-lane centre,
//! heading error and curvature, exact on arcs and clothoids and cheap enough to run every
//! physics step.
//!
//! Conventions: metres and radians; x east, y north; headings counter-clockwise from +x;
//! lateral offsets and curvatures positive to the left. Traffic is right-hand: the car
//! drives in the lane right of the centre line, whose centre is at lateral offset
//! `-lane_width / 2` from the centre line.
//!
//! ```
//! use std::path::Path;
//! use lanekeep_track::{Limits, Projector, Track};
//!
//! let text = r#"
//! [[element]]
//! type = "straight"
//! length_m = 50.0
//!
//! [[element]]
//! type = "arc"
//! radius_m = 40.0
//! direction = "left"
//! angle_deg = 90.0
//! "#;
//! let track = Track::from_toml_str(text, Path::new("example.toml"), &Limits::default())?;
//! assert!((track.length() - (50.0 + 40.0 * std::f64::consts::FRAC_PI_2)).abs() < 1e-9);
//!
//! // A car 20 m along, 0.3 m left of the right-lane centre, pointing 2 degrees left.
//! let (x, y) = track.offset_point(20.0, track.right_lane_offset() + 0.3);
//! let f = Projector::new().project(&track, x, y, 2f64.to_radians());
//! assert!((f.s - 20.0).abs() < 1e-9);
//! assert!((f.lateral_offset - 0.3).abs() < 1e-9);
//! assert!((f.heading_error - 2f64.to_radians()).abs() < 1e-9);
//! # Ok::<(), lanekeep_track::TrackError>(())
//! ```

pub mod curves;
pub mod error;
pub mod format;
pub mod frenet;
pub mod geometry;
mod index;
mod read;
mod track;

pub use curves::{Curve, sequences};
pub use error::{Result, TrackError};
pub use format::{
    Direction, ElementKind, ElementSpec, MarkingSpec, RoadSpec, StartSpec, TrackSpec,
};
pub use frenet::{Frenet, Projector};
pub use geometry::{CurvePoint, wrap_angle};
pub use read::{read_capped, read_toml};
pub use track::{DEFAULT_SAMPLE_SPACING_M, Limits, PlacedElement, Sample, Track};
