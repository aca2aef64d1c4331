//! The one error type of the track crate.

use std::path::PathBuf;

/// Everything that can go wrong reading, validating or querying a track.
///
/// Every variant names the file (or `<memory>` for tracks built from a string) so a
/// user can find the problem without a debugger.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// The file could not be read.
    #[error("{path}: cannot read track file: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or a top-level table does not match the format.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the TOML reader said, with line and column.
        message: String,
    },
    /// One `[[element]]` entry is malformed or impossible to drive.
    #[error("{path}: element #{number} ({kind}): {reason}")]
    Element {
        /// The file.
        path: PathBuf,
        /// 1-based position of the `[[element]]` in the file.
        number: usize,
        /// The element's `type`, or `?` when it has none.
        kind: String,
        /// What is wrong.
        reason: String,
    },
    /// A value outside the elements (road, markings, start) is invalid.
    #[error("{path}: {field}: {reason}")]
    Field {
        /// The file.
        path: PathBuf,
        /// The dotted key, e.g. `road.lane_width_m`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The route runs over itself: two far-apart stretches of road overlap.
    #[error(
        "{path}: the route crosses or overlaps itself: element #{first_element} at s = {first_s:.1} m \
         comes within {distance_m:.2} m of element #{second_element} at s = {second_s:.1} m \
         (centre lines must stay at least one road width, {road_width_m:.2} m, apart)"
    )]
    SelfIntersection {
        /// The file.
        path: PathBuf,
        /// 1-based element number of the earlier stretch.
        first_element: usize,
        /// Arc length of the earlier stretch.
        first_s: f64,
        /// 1-based element number of the later stretch.
        second_element: usize,
        /// Arc length of the later stretch.
        second_s: f64,
        /// Distance between the two centre-line points.
        distance_m: f64,
        /// The road width.
        road_width_m: f64,
    },
}

/// Result alias of the track crate.
pub type Result<T, E = TrackError> = std::result::Result<T, E>;
