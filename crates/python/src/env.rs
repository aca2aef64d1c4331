//! `lanekeep._lanekeep.Env`: one episode at a time, the engine of `lanekeep.LaneKeepEnv`
//! (the gymnasium class, in Python, adds the spaces and the seeding rules).

use std::path::PathBuf;
use std::sync::Mutex;

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::convert::{bytes, info_dict};
use crate::episode::{Episode, Setup};
use crate::error::BindingError;

/// One environment: a track, its settings and the episode being driven.
#[pyclass(module = "lanekeep._lanekeep")]
pub struct Env {
    setup: Setup,
    episode: Mutex<Option<Episode>>,
}

type StepOut<'py> = (Bound<'py, PyBytes>, f64, bool, bool, Bound<'py, PyDict>);

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (track, camera=None, sim=None, backend="auto"))]
    fn new(
        py: Python<'_>,
        track: PathBuf,
        camera: Option<PathBuf>,
        sim: Option<PathBuf>,
        backend: &str,
    ) -> PyResult<Self> {
        let backend = backend.to_string();
        let setup =
            py.detach(|| Setup::load(&track, camera.as_deref(), sim.as_deref(), &backend))?;
        Ok(Self {
            setup,
            episode: Mutex::new(None),
        })
    }

    /// Starts an episode with `seed`; returns the first frame and info.
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyBytes>, Bound<'py, PyDict>)> {
        let (frame, info) = py.detach(|| {
            let (ep, frame, info) = Episode::start(&self.setup, seed)?;
            *self.lock() = Some(ep);
            Ok::<_, BindingError>((frame, info))
        })?;
        Ok((bytes(py, &frame.rgb), info_dict(py, &info)?))
    }

    /// One decision with steering `action`.
    fn step<'py>(&self, py: Python<'py>, action: f64) -> PyResult<StepOut<'py>> {
        let s = py.detach(|| match self.lock().as_mut() {
            Some(ep) => ep.step(action),
            None => Err(not_reset()),
        })?;
        Ok((
            bytes(py, &s.frame.rgb),
            s.reward,
            s.terminated,
            s.truncated,
            info_dict(py, &s.info)?,
        ))
    }

    /// The full camera frame (800x600 RGB by default) of the current state.
    fn render_frame<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyBytes>, u32, u32)> {
        let img = py.detach(|| match self.lock().as_ref() {
            Some(ep) => ep.render_frame(),
            None => Err(not_reset()),
        })?;
        Ok((bytes(py, &img.rgb), img.height, img.width))
    }

    /// The track file.
    #[getter]
    fn track_path(&self) -> PathBuf {
        self.setup.source()
    }

    /// The track's name.
    #[getter]
    fn track_name(&self) -> String {
        self.setup.track.name().to_string()
    }

    /// Simulator decisions per second.
    #[getter]
    fn decision_hz(&self) -> f64 {
        f64::from(self.setup.sim.decision_hz)
    }

    /// The fixed speed, km/h.
    #[getter]
    fn speed_kmh(&self) -> f64 {
        self.setup.sim.speed_kmh
    }

    /// (height, width) of the full frame.
    #[getter]
    fn frame_shape(&self) -> (u32, u32) {
        (self.setup.camera.height, self.setup.camera.width)
    }
}

impl Env {
    fn lock(&self) -> std::sync::MutexGuard<'_, Option<Episode>> {
        // A panic inside a step leaves the episode as it was; keep using it.
        self.episode.lock().unwrap_or_else(|e| e.into_inner())
    }
}

pub(crate) fn not_reset() -> BindingError {
    BindingError::Runtime("the environment has no episode yet: call reset() first".into())
}
