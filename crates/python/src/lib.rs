//! The Python bindings of lanekeep, the native half of the `lanekeep` Python package
//! (`crates/python/python/lanekeep/` is the other half: the gymnasium classes and the
//! numpy views). Built with maturin as an abi3 wheel for CPython >= 3.9.
//!
//! The crates below know nothing of Python: this crate only adapts them. Every call that
//! simulates, renders or reads files releases the GIL.

mod convert;
mod data;
mod env;
mod episode;
mod error;
mod track;
mod vector;

use pyo3::prelude::*;

/// The native module `lanekeep._lanekeep`.
#[pymodule]
fn _lanekeep(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::Env>()?;
    m.add_class::<vector::VecEnv>()?;
    m.add_class::<track::PyTrack>()?;
    m.add_function(wrap_pyfunction!(data::read_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(data::read_results_json, m)?)?;
    m.add_function(wrap_pyfunction!(run_seed, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

/// The seed of run `run` (from 1) on the track with file stem `track` in an evaluation
/// or a `lanekeep drive` with experiment seed `seed`: what its `runs.json` lists.
#[pyfunction]
fn run_seed(seed: u64, track: &str, run: u32) -> u64 {
    lanekeep_seed::run_seed(seed, track, run)
}
