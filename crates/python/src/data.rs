//! Datasets and results from disk, verified by the same readers the command line uses:
//! a dataset's sizes and CRC-32 checksums, a results file's every field.

use std::path::PathBuf;

use lanekeep_imitation::Dataset;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::error::{BindingError, Result};

fn column<'py, T: IntoPyObject<'py> + Clone>(
    d: &Bound<'py, PyDict>,
    key: &str,
    values: Vec<T>,
) -> PyResult<()> {
    d.set_item(key, values)
}

/// What `read_dataset` hands to Python: frame bytes, frame shape, provenance columns.
type DatasetOut<'py> = (Bound<'py, PyBytes>, (u32, u32, u32), Bound<'py, PyDict>);

/// Reads the dataset in `path` (a folder `lanekeep record` or an experiment wrote),
/// checking every file against its manifest. Returns (frames, (height, width, channels),
/// provenance): the frames as one byte string of N frames of RGB rows, and the labels and
/// provenance as columns (lists), `steering` first.
#[pyfunction]
pub fn read_dataset<'py>(py: Python<'py>, path: PathBuf) -> PyResult<DatasetOut<'py>> {
    let (ds, frames) = py.detach(|| {
        if !path.exists() {
            return Err(BindingError::NotFound(format!(
                "{}: no such dataset folder",
                path.display()
            )));
        }
        let ds = Dataset::open(&path)?;
        let frames = ds.all_frames()?;
        Ok::<_, BindingError>((ds, frames))
    })?;
    let shape = ds.manifest().frame;
    let s = ds.samples();
    let d = PyDict::new(py);
    column(&d, "steering", s.iter().map(|m| m.steering).collect())?;
    column(&d, "iteration", s.iter().map(|m| m.iteration).collect())?;
    column(&d, "track", s.iter().map(|m| m.track.clone()).collect())?;
    column(&d, "run", s.iter().map(|m| m.run).collect())?;
    column(&d, "decision", s.iter().map(|m| m.decision).collect())?;
    column(&d, "s_m", s.iter().map(|m| m.s_m).collect())?;
    column(&d, "lateral_m", s.iter().map(|m| m.lateral_m).collect())?;
    column(
        &d,
        "heading_error_rad",
        s.iter().map(|m| m.heading_error_rad).collect(),
    )?;
    column(&d, "driver", s.iter().map(driver_name).collect())?;
    column(&d, "safe", s.iter().map(|m| m.safe).collect())?;
    column(&d, "seed", s.iter().map(|m| m.seed).collect())?;
    Ok((
        PyBytes::new(py, &frames),
        (shape.height, shape.width, shape.channels),
        d,
    ))
}

fn driver_name(m: &lanekeep_imitation::SampleMeta) -> String {
    // The provenance column as the dataset's labels file spells it.
    serde_json::to_value(m.driver)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// Reads `dir/results.json` (an experiment folder), checking every field, and returns it
/// as JSON text for `json.loads`.
#[pyfunction]
pub fn read_results_json(py: Python<'_>, dir: PathBuf) -> PyResult<String> {
    Ok(py.detach(|| -> Result<String> {
        let file = dir.join("results.json");
        if !file.exists() {
            return Err(BindingError::NotFound(format!(
                "{}: no results.json here (is it an experiment folder?)",
                file.display()
            )));
        }
        let results = lanekeep_report::load_results(&dir)?;
        serde_json::to_string(&results)
            .map_err(|e| BindingError::Runtime(format!("{}: {e}", file.display())))
    })?)
}
