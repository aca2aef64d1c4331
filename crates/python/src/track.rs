//! `lanekeep._lanekeep.Track`: a track file's route, its curves and Frenet projection.

use std::path::PathBuf;

use lanekeep_track::{Direction, Projector};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::error::BindingError;

/// A loaded, validated track.
#[pyclass(module = "lanekeep._lanekeep", name = "Track", frozen)]
pub struct PyTrack {
    track: lanekeep_track::Track,
}

#[pymethods]
impl PyTrack {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let track = py
            .detach(|| lanekeep_track::Track::load(&path))
            .map_err(BindingError::from)?;
        Ok(Self { track })
    }

    /// The track's name.
    #[getter]
    fn name(&self) -> String {
        self.track.name().to_string()
    }

    /// The file it was read from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.track.source().to_path_buf()
    }

    /// Route length, metres.
    #[getter]
    fn length(&self) -> f64 {
        self.track.length()
    }

    /// Smallest turning radius, metres.
    #[getter]
    fn min_radius(&self) -> f64 {
        self.track.min_radius()
    }

    /// Offset of the right-lane centre from the road's centre line, metres (negative).
    #[getter]
    fn right_lane_offset(&self) -> f64 {
        self.track.right_lane_offset()
    }

    /// The route's curves in order: direction, start_s, end_s, min_radius_m, turning_deg.
    #[getter]
    fn curves<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.track
            .curves()
            .iter()
            .map(|c| {
                let d = PyDict::new(py);
                d.set_item(
                    "direction",
                    match c.direction {
                        Direction::Left => "left",
                        Direction::Right => "right",
                    },
                )?;
                d.set_item("start_s", c.start_s)?;
                d.set_item("end_s", c.end_s)?;
                d.set_item("min_radius_m", c.min_radius_m)?;
                d.set_item("turning_deg", c.turning_deg)?;
                Ok(d)
            })
            .collect()
    }

    /// The centre line at arc length `s` (clamped to the route): (x, y, heading, curvature).
    fn point_at(&self, s: f64) -> PyResult<(f64, f64, f64, f64)> {
        finite("s", s)?;
        let p = self.track.point_at(s);
        Ok((p.x, p.y, p.heading, p.curvature))
    }

    /// Frenet coordinates of the point (x, y) with heading `yaw`: s (arc length),
    /// lateral_offset (from the right-lane centre, positive left), lateral_from_centre
    /// (from the road's centre line), heading_error and the route's curvature there.
    /// Every call searches afresh (the simulator's projector walks on from its last
    /// answer), so an answer never depends on the calls before it.
    #[pyo3(signature = (x, y, yaw=0.0))]
    fn project<'py>(
        &self,
        py: Python<'py>,
        x: f64,
        y: f64,
        yaw: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        finite("x", x)?;
        finite("y", y)?;
        finite("yaw", yaw)?;
        let f = Projector::new().project(&self.track, x, y, yaw);
        let d = PyDict::new(py);
        d.set_item("s", f.s)?;
        d.set_item("lateral_offset", f.lateral_offset)?;
        d.set_item("lateral_from_centre", f.lateral_from_centre)?;
        d.set_item("heading_error", f.heading_error)?;
        d.set_item("curvature", f.curvature)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Track({:?}, name={:?}, length={:.1} m, curves={})",
            self.track.source().display().to_string(),
            self.track.name(),
            self.track.length(),
            self.track.curves().len()
        )
    }
}

fn finite(name: &str, v: f64) -> PyResult<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(BindingError::Input(format!("{name}: {v} is not a finite number")).into())
    }
}
