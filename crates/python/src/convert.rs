//! Rust values into Python ones: frames as bytes (numpy views them without a copy), infos
//! as dicts.

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::episode::Info;

/// `info` as gymnasium hands it to the caller.
pub fn info_dict<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("seed", info.seed)?;
    d.set_item("decision", info.decision)?;
    d.set_item("time_s", info.time_s)?;
    d.set_item("progress_m", info.progress_m)?;
    d.set_item("distance_m", info.distance_m)?;
    d.set_item("lateral_m", info.lateral_m)?;
    d.set_item("heading_error_rad", info.heading_error_rad)?;
    d.set_item("end", info.end.map(|e| e.as_str()))?;
    d.set_item("expert_action", info.expert_action)?;
    d.set_item("track_length_m", info.track_length_m)?;
    Ok(d)
}

/// Frame bytes (rows of RGB, top row first).
pub fn bytes<'py>(py: Python<'py>, rgb: &[u8]) -> Bound<'py, PyBytes> {
    PyBytes::new(py, rgb)
}
